"""Small rclpy helpers shared by the system tests."""

import time

import rclpy


def spin_until(node, cond, timeout=10.0):
    """Spin ``node`` until ``cond()`` holds or ``timeout`` [s] passes; returns cond()."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end and not cond():
        rclpy.spin_once(node, timeout_sec=0.01)
    return bool(cond())


def call(node, srv_type, name, req, timeout=20.0):
    """One service call from ``node``, waiting up to ``timeout`` [s] for the service and for
    the answer; returns the response."""
    cli = node.create_client(srv_type, name)
    try:
        assert cli.wait_for_service(timeout_sec=timeout), name
        fut = cli.call_async(req)
        rclpy.spin_until_future_complete(node, fut, timeout_sec=timeout)
        assert fut.done(), name
        return fut.result()
    finally:
        node.destroy_client(cli)

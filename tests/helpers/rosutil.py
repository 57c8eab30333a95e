"""Small rclpy helpers shared by the system tests."""

import time

import rclpy


def spin_until(node, cond, timeout=10.0):
    """Spin ``node`` until ``cond()`` holds or ``timeout`` [s] passes; returns cond()."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end and not cond():
        rclpy.spin_once(node, timeout_sec=0.01)
    return bool(cond())

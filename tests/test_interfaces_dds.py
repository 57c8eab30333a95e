"""Every hopper_msgs type crosses DDS between two separate processes with its values intact."""

import subprocess
import sys
import time

import interface_samples
import numpy as np
import rclpy
from conftest import HELPERS
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Empty

from hopper_msgs import srv


def assert_msg_equal(a, b, path=""):
    assert type(a) is type(b), path
    for field in a.get_fields_and_field_types():
        va, vb = getattr(a, field), getattr(b, field)
        if hasattr(va, "get_fields_and_field_types"):
            assert_msg_equal(va, vb, f"{path}.{field}")
        elif isinstance(va, (np.ndarray, list)) or hasattr(va, "tolist"):
            assert list(va) == list(vb), f"{path}.{field}: {va} != {vb}"
        else:
            assert va == vb, f"{path}.{field}: {va!r} != {vb!r}"


def test_every_interface_between_processes(ros_env):
    peer = subprocess.Popen([sys.executable, str(HELPERS / "interface_peer.py")], env=ros_env)
    rclpy.init()
    try:
        node = rclpy.create_node("interface_probe")
        qos = QoSProfile(
            depth=1,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        )
        expected = interface_samples.samples()
        got = {}
        for name, m in expected.items():
            node.create_subscription(
                type(m), f"probe/{name}", lambda msg, n=name: got.setdefault(n, msg), qos
            )
        t_end = time.monotonic() + 30.0
        while len(got) < len(expected) and time.monotonic() < t_end:
            rclpy.spin_once(node, timeout_sec=0.1)
        assert set(got) == set(expected), f"missing: {set(expected) - set(got)}"
        for name in expected:
            assert_msg_equal(got[name], expected[name], name)

        for name, req in interface_samples.requests().items():
            client = node.create_client(getattr(srv, name), f"probe/{name}")
            assert client.wait_for_service(timeout_sec=20.0), name
            future = client.call_async(req)
            rclpy.spin_until_future_complete(node, future, timeout_sec=10.0)
            assert future.done(), name
            assert_msg_equal(future.result(), interface_samples.answer(name, req), name)

        done = node.create_publisher(Empty, "probe/done", qos)
        done.publish(Empty())
        assert peer.wait(timeout=20) == 0
    finally:
        if peer.poll() is None:
            peer.kill()
        rclpy.shutdown()

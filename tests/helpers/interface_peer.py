"""Peer process of the interface test: publishes every hopper_msgs message and serves every
service, until told to stop on probe/done (or 60 s pass)."""

import time

import interface_samples
import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Empty

from hopper_msgs import srv


def main():
    rclpy.init()
    node = rclpy.create_node("interface_peer")
    qos = QoSProfile(
        depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
    )
    msgs = interface_samples.samples()
    pubs = {n: node.create_publisher(type(m), f"probe/{n}", qos) for n, m in msgs.items()}
    done = []
    node.create_subscription(Empty, "probe/done", lambda _m: done.append(1), 10)
    for name in interface_samples.requests():
        node.create_service(
            getattr(srv, name),
            f"probe/{name}",
            lambda req, resp, n=name: interface_samples.answer(n, req),
        )
    for n, m in msgs.items():
        pubs[n].publish(m)
    t_end = time.monotonic() + 60.0
    while not done and time.monotonic() < t_end:
        rclpy.spin_once(node, timeout_sec=0.1)
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()

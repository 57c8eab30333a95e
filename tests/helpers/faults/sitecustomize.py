"""Faults injected into the suite's own processes by the system tests, from outside the
product: this directory on PYTHONPATH makes every Python process of a graph import this module
at start-up, and ``HOPPER_TEST_FAULT`` says what to break.

  chain_raises_after:S        the control chain raises RuntimeError S seconds after its first
                              call (a dying control loop or receive loop)
  publish_refused:TOPIC:N     every N-th publish on TOPIC (a name ending so) raises the
                              middleware's RCLError "cannot publish data" (a recorder behind
                              under load)
  teardown_stall:NODE         destroying the node named NODE never returns (the middleware
                              deadlocked in a DataWriter's destruction)

Several faults: separated by commas.
"""

import os
import time

_FAULT = os.environ.get("HOPPER_TEST_FAULT", "")


def _chain_raises_after(seconds: float):
    from hopper_control.loop import ControlChain

    update = ControlChain.update
    first: list[float] = []

    def failing_update(self, *args, **kwargs):
        now = time.monotonic()
        if not first:
            first.append(now)
        if now - first[0] > seconds:
            raise RuntimeError("injected fault: the control chain failed")
        return update(self, *args, **kwargs)

    ControlChain.update = failing_update


def _publish_refused(topic: str, every: int):
    from rclpy._rclpy_pybind11 import RCLError
    from rclpy.publisher import Publisher

    publish = Publisher.publish
    count = [0]

    def refusing_publish(self, msg):
        if self.topic_name.endswith(topic):
            count[0] += 1
            if count[0] % every == 0:
                raise RCLError("Failed to publish: cannot publish data (injected)")
        return publish(self, msg)

    Publisher.publish = refusing_publish


def _teardown_stall(name: str):
    from rclpy.node import Node

    destroy = Node.destroy_node

    def stalling_destroy(self):
        if self.get_name() == name:
            while True:
                time.sleep(1.0)
        return destroy(self)

    Node.destroy_node = stalling_destroy


for fault in filter(None, _FAULT.split(",")):
    kind, _, arg = fault.partition(":")
    try:
        if kind == "chain_raises_after":
            _chain_raises_after(float(arg))
        elif kind == "publish_refused":
            name, _, n = arg.rpartition(":")
            _publish_refused(name, int(n))
        elif kind == "teardown_stall":
            _teardown_stall(arg)
    except ImportError:  # a process without the suite's packages (ruff, colcon): no fault
        pass

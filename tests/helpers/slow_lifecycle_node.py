"""A lifecycle node that joins the graph only after ``argv[1]`` seconds (a robot process still
importing on a loaded machine), under the name ``argv[2]``; every transition succeeds."""

import sys
import time

time.sleep(float(sys.argv[1]))

import rclpy  # noqa: E402
from rclpy.lifecycle import LifecycleNode  # noqa: E402

rclpy.init()
node = LifecycleNode(sys.argv[2])
try:
    rclpy.spin(node)
except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
    pass

"""Shared fixtures of the system tests: one isolated DDS domain per test."""

import itertools
import os
import sys
from pathlib import Path

import pytest
import rclpy

HELPERS = Path(__file__).parent / "helpers"
sys.path.insert(0, str(HELPERS))

_domain_counter = itertools.count()


@pytest.fixture
def ros_env():
    """Environment for child processes with a ROS_DOMAIN_ID of their own, discovery on localhost.

    Domain ids are spread by the pid so that two test runs on one machine do not meet.
    """
    domain = 1 + (os.getpid() * 7 + next(_domain_counter)) % 200
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    old = os.environ.get("ROS_DOMAIN_ID")
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    yield env
    if old is None:
        os.environ.pop("ROS_DOMAIN_ID", None)
    else:
        os.environ["ROS_DOMAIN_ID"] = old


@pytest.fixture
def ros(ros_env):
    """An rclpy node of the test itself, in the test's DDS domain."""
    rclpy.init()
    node = rclpy.create_node("system_test")
    yield node
    node.destroy_node()
    rclpy.shutdown()

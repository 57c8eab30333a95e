"""``record``: record the hopper suite's topics into a rosbag2 bag with the rosbags library.

    record --out runs/bag1 [--storage mcap|sqlite3] [--topics joint_states,hop_events]

MCAP by default (sqlite3 as an option); the custom hopper_msgs types are registered from their
.msg definitions, so the bag carries them and other tools (ros2 bag, Foxglove, PlotJuggler, the
mcap Python reader) decode it. Subscriptions are raw: the serialized CDR bytes are stored as
received, with no decode/encode on the hot path. Transient-local topics (robot_parameters,
poincare) are subscribed transient-local so the latched messages are kept. SIGINT or SIGTERM
finalize a readable bag; counts per topic are printed (and written as JSON with --counts).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from hopper_ros.node_util import (
    check_command_line,
    init_ros,
    make_executor,
    spin_until_shutdown,
)

# topic: (ROS type, latched)
SUITE_TOPICS = {
    "joint_states": ("sensor_msgs/msg/JointState", False),
    "ground_truth": ("hopper_msgs/msg/HopState", False),
    "ground_truth/events": ("hopper_msgs/msg/HopEvent", False),
    "actuator/command": ("hopper_msgs/msg/ActuatorCommand", False),
    "hop_state": ("hopper_msgs/msg/HopState", False),
    "hop_events": ("hopper_msgs/msg/HopEvent", False),
    "robot_parameters": ("hopper_msgs/msg/HopperParameters", True),
    "poincare": ("hopper_msgs/msg/PoincareReport", True),
    "/diagnostics": ("diagnostic_msgs/msg/DiagnosticArray", False),
    "/clock": ("rosgraph_msgs/msg/Clock", False),
}


def hopper_typestore():
    """The kilted typestore plus hopper_msgs from their .msg files (installed share/)."""
    from ament_index_python.packages import get_package_share_directory

    ts = get_typestore(Stores.ROS2_KILTED)
    share = Path(get_package_share_directory("hopper_msgs")) / "msg"
    types = {}
    for f in sorted(share.glob("*.msg")):
        types.update(get_types_from_msg(f.read_text(), f"hopper_msgs/msg/{f.stem}"))
    ts.register(types)
    return ts


def python_type(ros_type: str):
    pkg, _, name = ros_type.split("/")
    module = __import__(f"{pkg}.msg", fromlist=[name])
    return getattr(module, name)


class Recorder:
    """Raw subscriptions straight into a rosbags writer."""

    def __init__(self, node, out: Path, topics=None, storage: str = "mcap"):
        out = Path(out)
        if out.exists():
            raise FileExistsError(f"{out} exists: rosbag2 writers need a new directory")
        self.node = node
        self.typestore = hopper_typestore()
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        self.writer = Writer(out, version=9, storage_plugin=plugin)
        self.writer.open()
        self.counts: dict[str, int] = {}
        self._subs = []
        for topic in topics or SUITE_TOPICS:
            if topic not in SUITE_TOPICS:
                raise ValueError(f"unknown topic {topic!r}; known: {sorted(SUITE_TOPICS)}")
            ros_type, latched = SUITE_TOPICS[topic]
            name = node.resolve_topic_name(topic)
            conn = self.writer.add_connection(name, ros_type, typestore=self.typestore)
            qos = QoSProfile(
                depth=1 if latched else 5000,
                history=HistoryPolicy.KEEP_LAST,
                reliability=ReliabilityPolicy.RELIABLE,  # the streams offer reliable (qos_stream)
                durability=DurabilityPolicy.TRANSIENT_LOCAL
                if latched
                else DurabilityPolicy.VOLATILE,
            )
            self.counts[name] = 0
            self._subs.append(
                node.create_subscription(
                    python_type(ros_type), topic, self._writer_for(conn, name), qos, raw=True
                )
            )

    def _writer_for(self, conn, name):
        write = self.writer.write
        counts = self.counts

        def on_raw(data: bytes):
            write(conn, time.time_ns(), data)
            counts[name] += 1

        return on_raw

    def close(self):
        self.writer.close()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="record", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True, help="bag directory (must not exist)")
    ap.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    ap.add_argument("--topics", help="comma-separated subset of the suite's topics")
    ap.add_argument("--counts", type=Path, help="write the counts per topic as JSON")
    a, rest = ap.parse_known_args(argv)
    check_command_line(rest, ap.format_help())
    topics = [t.strip() for t in a.topics.split(",")] if a.topics else None
    init_ros(rest)
    node = rclpy.create_node("hopper_recorder")
    try:
        rec = Recorder(node, a.out, topics, a.storage)
    except (OSError, ValueError) as e:  # FileExistsError, a path under a file, /proc, ...
        print(f"record: cannot record into {a.out}: {e}", file=sys.stderr)
        node.destroy_node()
        rclpy.try_shutdown()
        return 2
    print(f"record: writing {a.out} ({a.storage}), {len(rec.counts)} topics", flush=True)
    ex = make_executor()
    ex.add_node(node)
    try:
        spin_until_shutdown(ex)
    finally:
        rec.close()  # a finalized, readable bag even on SIGINT/SIGTERM
        node.destroy_node()
        rclpy.try_shutdown()
    for t, n in sorted(rec.counts.items()):
        print(f"record: {t}: {n}")
    if a.counts:
        a.counts.write_text(json.dumps(rec.counts, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

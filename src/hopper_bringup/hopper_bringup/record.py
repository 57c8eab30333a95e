"""``record``: record the hopper suite's topics into a rosbag2 bag with the rosbags library.

    record --out runs/bag1 [--storage mcap|sqlite3] [--topics joint_states,hop_events]

MCAP by default (sqlite3 as an option); the custom hopper_msgs types are registered from their
.msg definitions, so the bag carries them and other tools (ros2 bag, Foxglove, PlotJuggler, the
mcap Python reader) decode it. Subscriptions are raw: the serialized CDR bytes are stored as
received, with no decode/encode on the hot path. Transient-local topics (robot_parameters,
poincare) are subscribed transient-local so the latched messages are kept. SIGINT or SIGTERM
finalize a readable bag; counts per topic are printed (and written as JSON with --counts).
What came is put on disk every ``--flush-period`` (0.5 s): a recorder killed without warning
leaves a bag that ``record --reindex --out BAG`` (or ``analyze_bag``) finishes.
"""

from __future__ import annotations

import argparse
import json
import shutil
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

# topic: (ROS type, how its publishers offer it: stream | events | latched | default)
SUITE_TOPICS = {
    "joint_states": ("sensor_msgs/msg/JointState", "stream"),
    "ground_truth": ("hopper_msgs/msg/HopState", "stream"),
    "ground_truth/events": ("hopper_msgs/msg/HopEvent", "events"),
    "actuator/command": ("hopper_msgs/msg/ActuatorCommand", "stream"),
    "hop_state": ("hopper_msgs/msg/HopState", "stream"),
    "hop_events": ("hopper_msgs/msg/HopEvent", "events"),
    "hops": ("hopper_msgs/msg/Hop", "events"),
    "robot_parameters": ("hopper_msgs/msg/HopperParameters", "latched"),
    "robot_description": ("std_msgs/msg/String", "latched"),
    "poincare": ("hopper_msgs/msg/PoincareReport", "latched"),
    "/diagnostics": ("diagnostic_msgs/msg/DiagnosticArray", "default"),
    "/clock": ("rosgraph_msgs/msg/Clock", "default"),
}
# The publishers' profiles (hopper_ros.node_util: qos_stream, qos_events, qos_latched; depth 10
# for the rest): what the recorder subscribes with (deeper for streams, to ride out a hiccup)
# and what the bag's metadata says was offered, so that a player latches what was latched.
OFFERED = {  # kind: (depth, transient local)
    "stream": (1000, False),
    "events": (200, True),
    "latched": (1, True),
    "default": (10, False),
}


def offered_qos(kind: str):
    """The rosbags QoS record of a publisher profile (for offered_qos_profiles)."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    depth, latched = OFFERED[kind]
    infinite = QosTime(9223372036, 854775807)  # rosbag2's "not set"
    return Qos(
        QosHistory.KEEP_LAST,
        depth,
        QosReliability.RELIABLE,
        QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE,
        infinite,
        infinite,
        QosLiveliness.AUTOMATIC,
        infinite,
        False,
    )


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
        self.repeats: dict[str, int] = {}  # samples sent again (lockstep resends), kept once
        self._subs = []
        for topic in topics or SUITE_TOPICS:
            if topic not in SUITE_TOPICS:
                raise ValueError(f"unknown topic {topic!r}; known: {sorted(SUITE_TOPICS)}")
            ros_type, kind = SUITE_TOPICS[topic]
            name = node.resolve_topic_name(topic)
            conn = self.writer.add_connection(
                name, ros_type, typestore=self.typestore, offered_qos_profiles=[offered_qos(kind)]
            )
            depth, latched = OFFERED[kind]
            qos = QoSProfile(
                depth=5000 if kind == "stream" else depth,
                history=HistoryPolicy.KEEP_LAST,
                reliability=ReliabilityPolicy.RELIABLE,  # every publisher offers reliable
                # Transient local where offered: events and latched messages published before
                # the recorder joined are kept too.
                durability=DurabilityPolicy.TRANSIENT_LOCAL
                if latched
                else DurabilityPolicy.VOLATILE,
            )
            self.counts[name] = 0
            per_sample = kind == "stream" or topic == "/clock"
            self._subs.append(
                node.create_subscription(
                    python_type(ros_type),
                    topic,
                    self._writer_for(conn, name, per_sample),
                    qos,
                    raw=True,
                )
            )

    def _writer_for(self, conn, name, per_sample: bool):
        """The callback of one topic. On a per-sample topic (a stream, /clock) a message equal
        to the one before, byte for byte, is the same sample sent again (a lockstep resend):
        the bag keeps it once and counts the repeat. A new message for the same sample (a
        second answer, a safe stop stamped at that sample) is kept."""
        write = self.writer.write
        counts, repeats = self.counts, self.repeats
        last = [b""]

        def on_raw(data: bytes):
            if per_sample:
                if data == last[0]:
                    repeats[name] = repeats.get(name, 0) + 1
                    return
                last[0] = data
            write(conn, time.time_ns(), data)
            counts[name] += 1

        return on_raw

    def flush(self):
        """Put what came so far on disk (MCAP): the pending chunk is closed and the file
        flushed, so a recorder killed without warning (SIGKILL, power) loses at most one
        flush period; :func:`reindex` then rebuilds the summary and metadata.yaml.
        (The rosbags MCAP writer otherwise closes a chunk per MiB: tens of seconds here.)"""
        st = self.writer.storage
        chunk = getattr(st, "chunk", None)
        if chunk is None:  # sqlite3 commits by itself
            return
        if chunk.bio.tell():
            st.close_chunk()
        st.bio.flush()

    def close(self):
        self.writer.close()
        _set_distro(self.writer.path / "metadata.yaml")


def _set_distro(metadata: Path):
    """The ROS distribution the bag was recorded with (rosbags writes its own name there)."""
    import os

    from hopper_description.bounded_io import MAX_SIDE_FILE, read_text_bounded

    if metadata.exists():
        text = read_text_bounded(metadata, MAX_SIDE_FILE, "bag metadata")
        distro = os.environ.get("ROS_DISTRO", "kilted")
        metadata.write_text(text.replace("ros_distro: rosbags", f"ros_distro: {distro}"))


def reindex(bag: Path) -> dict[str, int]:
    """Rebuild an MCAP bag whose recorder died before closing it (no summary, no
    metadata.yaml), in the manner of ``ros2 bag reindex``: every complete record is read in
    order, up to the first incomplete one, and written again as a finished bag in place.
    Returns the messages recovered per topic. Raises ValueError if ``bag`` is not such a bag."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    bag = Path(bag)
    if (bag / "metadata.yaml").exists():
        raise ValueError(f"{bag} has its metadata.yaml: nothing to reindex")
    files = sorted(bag.glob("*.mcap"))
    if len(files) != 1:
        raise ValueError(f"{bag}: expected one .mcap file, found {len(files)}")
    src = files[0]
    tmp = bag.parent / f".{bag.name}.reindex"
    if tmp.exists():  # an interrupted reindex before
        shutil.rmtree(tmp)
    tmp.mkdir()
    out = tmp / bag.name
    ts = hopper_typestore()
    writer = Writer(out, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    schemas, channels, conns, counts = {}, {}, {}, {}
    try:
        with open(src, "rb") as f:
            try:
                for rec in StreamReader(f).records:
                    if isinstance(rec, Schema):
                        schemas[rec.id] = rec
                    elif isinstance(rec, Channel):
                        channels[rec.id] = rec
                    elif isinstance(rec, Message) and rec.channel_id in channels:
                        ch = channels[rec.channel_id]
                        if ch.id not in conns:
                            msgtype = schemas[ch.schema_id].name
                            if msgtype not in ts.fielddefs:
                                text = schemas[ch.schema_id].data.decode()
                                ts.register(get_types_from_msg(text, msgtype))
                            kind = SUITE_TOPICS.get(
                                ch.topic.lstrip("/"), SUITE_TOPICS.get(ch.topic, ("", "default"))
                            )[1]
                            conns[ch.id] = writer.add_connection(
                                ch.topic,
                                msgtype,
                                typestore=ts,
                                offered_qos_profiles=[offered_qos(kind)],
                            )
                            counts[ch.topic] = 0
                        writer.write(conns[ch.id], rec.log_time, rec.data)
                        counts[ch.topic] += 1
            except (McapError, EOFError, ValueError, KeyError, OSError):
                pass  # the first incomplete record: the end of what was on disk
    finally:
        writer.close()
    _set_distro(out / "metadata.yaml")
    src.unlink()
    (out / f"{bag.name}.mcap").rename(bag / f"{bag.name}.mcap")
    (out / "metadata.yaml").rename(bag / "metadata.yaml")
    out.rmdir()
    tmp.rmdir()
    return counts


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="record", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True, help="bag directory (must not exist)")
    ap.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    ap.add_argument("--topics", help="comma-separated subset of the suite's topics")
    ap.add_argument("--counts", type=Path, help="write the counts per topic as JSON")
    ap.add_argument(
        "--reindex",
        action="store_true",
        help="rebuild the bag --out whose recorder was killed (no metadata.yaml), then exit",
    )
    ap.add_argument("--flush-period", type=float, default=0.5, help="MCAP flush period [s]")
    a, rest = ap.parse_known_args(argv)
    check_command_line(rest, ap.format_help())
    if a.reindex:
        try:
            counts = reindex(a.out)
        except (OSError, ValueError) as e:
            print(f"record: cannot reindex {a.out}: {e}", file=sys.stderr)
            return 2
        for t, n in sorted(counts.items()):
            print(f"record: {t}: {n} recovered")
        return 0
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
    node.create_timer(max(0.05, a.flush_period), rec.flush)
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
        repeated = rec.repeats.get(t, 0)
        print(
            f"record: {t}: {n}" + (f" ({repeated} repeated samples not kept)" if repeated else "")
        )
    if a.counts:
        a.counts.write_text(json.dumps(rec.counts, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

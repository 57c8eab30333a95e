"""Recording: the bag holds exactly what was published and other readers decode it."""

import json
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader

from hopper_bringup.record import hopper_typestore

ROOT = Path(__file__).resolve().parents[1]
ANALYZE = ROOT / "install/hopper_bringup/lib/hopper_bringup/analyze_bag"
BRINGUP = ROOT / "install/hopper_bringup/lib/hopper_bringup/bringup"
RECORD = ROOT / "install/hopper_bringup/lib/hopper_bringup/record"
SIM_SECONDS = 60.0  # of simulated time at 1 kHz


def start_recorder(env, *args):
    """A recorder process, once its subscriptions are up."""
    p = subprocess.Popen([str(RECORD), *args], env=env, stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().startswith("record: writing")
    return p


def test_lockstep_run_is_recorded_completely(ros_env, tmp_path):
    bag = tmp_path / "run"
    hops = int(SIM_SECONDS / 0.57) + 1
    summary = tmp_path / "s.json"
    r = subprocess.run(
        [
            str(BRINGUP),
            "--hops",
            str(hops),
            "--composed",
            "--no-evaluate",
            "--record",
            str(bag),
            "--trajectory-dir",
            str(tmp_path / "traj"),
            "--json",
            str(summary),
            "--timeout",
            "600",
        ],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=660,
    )
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    s = json.loads(summary.read_text())
    counts = json.loads(Path(str(bag) + ".counts.json").read_text())

    # Independent reader: mcap + mcap-ros2-support decode every message, custom types too.
    stamps, gt_stamps, apex_hops, per_topic, first = [], set(), [], {}, {}
    last_command = None
    with open(bag / "run.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, _message, msg in reader.iter_decoded_messages():
            per_topic[channel.topic] = per_topic.get(channel.topic, 0) + 1
            stamp = getattr(getattr(msg, "header", None), "stamp", getattr(msg, "clock", None))
            if stamp is not None and channel.topic not in first:
                first[channel.topic] = stamp.sec + 1e-9 * stamp.nanosec
            if channel.topic == "/actuator/command":
                last_command = msg
            if channel.topic == "/joint_states":
                stamps.append(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec)
            elif channel.topic == "/ground_truth":
                gt_stamps.add(round(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec, 6))
            elif channel.topic == "/hop_events" and msg.event == 5:
                apex_hops.append(msg.hop_index)
    assert per_topic == counts  # the bag holds what the recorder received, nothing lost on disk
    k = np.round(np.array(stamps) / 1e-3).astype(int)
    unique = np.unique(k)
    # Every control period of the run, none missing, in order, each once (a lockstep resend
    # is the same sample again: the recorder keeps one).
    assert unique[0] == 0 and np.array_equal(unique, np.arange(unique[-1] + 1)), "gap"
    assert np.all(np.diff(k) == 1), "out of order or repeated"
    # From the first sample on: every per-sample topic starts at t = 0.
    for topic in ("/joint_states", "/ground_truth", "/hop_state", "/actuator/command", "/clock"):
        assert first[topic] == 0.0, (topic, first[topic])
    assert per_topic["/robot_description"] == 1
    # The last command is the controller's safe stop, in sequence, at the last sample.
    from hopper_msgs.msg import ActuatorCommand

    assert last_command.mode == ActuatorCommand.MODE_DISABLED
    assert last_command.source == ActuatorCommand.SOURCE_SAFE
    assert last_command.sequence == per_topic["/actuator/command"] - 1
    stop_stamp = last_command.header.stamp.sec + 1e-9 * last_command.header.stamp.nanosec
    assert abs(stop_stamp - unique[-1] * 1e-3) < 2e-3
    assert unique[-1] * 1e-3 >= SIM_SECONDS
    assert {round(v * 1e-3, 6) for v in unique} <= gt_stamps | {round(unique[-1] * 1e-3, 6)}
    # The apexes in the bag are the bringup's (hop 0, the starting apex, may or may not be seen
    # by the bringup, which joins the graph a moment later).
    bag_hops = sorted(h for h in set(apex_hops) if h > 0)
    run_hops = [h["hop"] for h in s["hops"] if h["hop"] > 0]
    assert bag_hops == list(range(1, len(bag_hops) + 1)) and len(bag_hops) >= hops
    first = bag_hops.index(run_hops[0])
    assert run_hops == bag_hops[first : first + len(run_hops)]
    assert per_topic["/robot_parameters"] == 1 and per_topic["/poincare"] >= hops - 2

    # The metadata says what was offered (a player latches what was latched) and the distro.
    import yaml

    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["ros_distro"] == "kilted"
    offered = {}
    for t in meta["topics_with_message_count"]:
        q = t["topic_metadata"]["offered_qos_profiles"]
        q = yaml.safe_load(q) if isinstance(q, str) else q
        assert q, t
        offered[t["topic_metadata"]["name"]] = q[0]["durability"]
    for topic in ("/robot_parameters", "/hop_events", "/ground_truth/events", "/poincare"):
        assert offered[topic] in (1, "transient_local"), (topic, offered[topic])
    assert offered["/joint_states"] in (2, "volatile")

    # rosbags reads it back with the registered custom types.
    ts = hopper_typestore()
    with Reader(bag) as rd:
        conns = [c for c in rd.connections if c.topic == "/hop_state"]
        _c, _t, raw = next(rd.messages(connections=conns))
        m = ts.deserialize_cdr(raw, "hopper_msgs/msg/HopState")
        assert m.domain in (1, 2, 3, 4, 5, 6) and len(m.q) == 3

    # Bag analysis: per-hop table and plots; a truncated bag fails clearly.
    rep = tmp_path / "report"
    r = subprocess.run(
        [str(ANALYZE), "--bag", str(bag), "--out", str(rep)],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    lines = (rep / "hops.csv").read_text().splitlines()
    assert lines[0].startswith("hop,apex_time_s,apex_height_m,apex_clearance_m")
    rows = [dict(zip(lines[0].split(","), ln.split(","), strict=True)) for ln in lines[1:]]
    assert len(rows) >= hops - 2
    assert all(abs(float(r_["apex_clearance_m"]) - 0.3) < 0.01 for r_ in rows[5:])
    assert all(float(r_["peak_force_N"]) > 50 for r_ in rows)
    # The efficiency of what the robot did (flight pull included) beside the paper's
    # definition (stance force only): the pull costs, but the least pull keeps it small.
    for r_ in rows[5:]:
        e_all, e_stance = float(r_["E_elec_J"]), float(r_["E_elec_stance_J"])
        assert 0 < e_stance < e_all < 1.5 * e_stance, r_
        assert 0.3 < float(r_["eta_elec"]) < float(r_["eta_elec_stance"]) < 0.8, r_
    for f in ("hops.md", "phase_portrait.png", "force_deflection.png"):
        assert (rep / f).stat().st_size > 500
    broken = tmp_path / "broken"
    broken.mkdir()
    data = (bag / "run.mcap").read_bytes()
    (broken / "broken.mcap").write_bytes(data[: len(data) // 3])
    (broken / "metadata.yaml").write_text(
        (bag / "metadata.yaml").read_text().replace("run.mcap", "broken.mcap")
    )
    r = subprocess.run(
        [str(ANALYZE), "--bag", str(broken), "--out", str(tmp_path / "x")],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2 and "analyze_bag:" in r.stderr, r.stderr


def test_sigterm_leaves_a_readable_bag(ros_env, tmp_path):
    bag = tmp_path / "b"
    p = start_recorder(ros_env, "--out", str(bag), "--storage", "sqlite3")
    time.sleep(1.0)
    p.send_signal(signal.SIGTERM)
    assert p.wait(20) == 0
    with Reader(bag) as rd:
        assert {c.topic for c in rd.connections} >= {"/joint_states", "/hop_events"}
        assert rd.message_count == 0


def test_existing_bag_directory_is_refused(ros_env, tmp_path):
    r = subprocess.run(
        [str(RECORD), "--out", str(tmp_path)],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "exists" in r.stderr


def test_a_killed_recorder_leaves_a_bag_that_is_reindexed_and_analyzed(ros_env, ros, tmp_path):
    """SIGKILL: no chance to finish the file. What came more than a flush period (0.5 s)
    before the kill is on disk; ``record --reindex`` finishes the bag, and ``analyze_bag``
    does it by itself."""
    from sensor_msgs.msg import JointState

    from hopper_ros.node_util import qos_stream

    bag = tmp_path / "killed"
    rec = start_recorder(ros_env, "--out", str(bag), "--topics", "joint_states,hop_state")
    pub = ros.create_publisher(JointState, "joint_states", qos_stream())
    deadline = time.monotonic() + 20
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.05)
    rate, seconds = 500, 6.0
    t0 = time.monotonic()
    sent = 0
    while time.monotonic() - t0 < seconds:
        m = JointState()
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(sent * 2_000_000, 1_000_000_000)
        m.name = ["z_b", "y", "delta"]
        m.position = [float(sent), 0.0, 0.0]
        pub.publish(m)
        sent += 1
        time.sleep(max(0.0, t0 + sent / rate - time.monotonic()))
    rec.send_signal(signal.SIGKILL)  # while the stream still runs
    rec.wait(timeout=10)
    assert not (bag / "metadata.yaml").exists()
    r = subprocess.run(
        [str(RECORD), "--reindex", "--out", str(bag)],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    with Reader(bag) as rd:
        got = sum(c.msgcount for c in rd.connections if c.topic == "/joint_states")
        ts = hopper_typestore()
        conns = [c for c in rd.connections if c.topic == "/joint_states"]
        first = [
            ts.deserialize_cdr(raw, c.msgtype).position[0] for c, _t, raw in rd.messages(conns)
        ]
    # At most about one second lost (the flush period and the time to the kill).
    assert got >= sent - rate * 1.0, (got, sent)
    assert first == sorted(first) and first[0] < rate  # in order, from the start
    # analyze_bag finishes such a bag by itself.
    bag2 = tmp_path / "killed2"
    rec2 = start_recorder(ros_env, "--out", str(bag2), "--topics", "joint_states,hop_state")
    time.sleep(1.5)
    rec2.send_signal(signal.SIGKILL)
    rec2.wait(timeout=10)
    r = subprocess.run(
        [str(ANALYZE), "--bag", str(bag2), "--out", str(tmp_path / "rep")],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert "reindexed" in r.stdout, r.stdout + r.stderr
    assert (bag2 / "metadata.yaml").exists()
    assert "Traceback" not in r.stderr  # no hop_state in it: a clear error, not a crash


def test_real_time_and_hardware_bags_are_analyzed(ros_env, tmp_path):
    """Bags of the real-time graph (the chained simulator) and of the hardware backend (the
    board emulator: positions only, no ground truth) analyse to a row per hop."""
    from test_graph import bringup
    from test_hardware import hardware_backend

    traj = tmp_path / "traj"
    for name, args in (("realtime", ["--mode", "realtime"]), ("hardware", hardware_backend())):
        bag = tmp_path / name
        s = bringup(ros_env, traj, tmp_path, "--hops", "8", "--record", str(bag), *args)
        assert s["exit_codes"].get("recorder") == 0, s["exit_codes"]
        out = tmp_path / f"{name}_analysis"
        r = subprocess.run(
            [str(ANALYZE), "--bag", str(bag), "--out", str(out)],
            env=ros_env, capture_output=True, text=True, timeout=180,
        )  # fmt: skip
        assert r.returncode == 0 and "Traceback" not in r.stderr, r.stdout + r.stderr[-2000:]
        rows = (out / "hops.csv").read_text().splitlines()
        assert len(rows) - 1 >= 6, (name, rows[:3])

"""Benchmark of the node graph.

1. Raw rclpy round trip of a JointState between two processes (EventsExecutor echo), 1 kHz.
2. Closed-loop latency in real-time mode: simulator (1 kHz, wall clock), estimator and
   controller as separate processes; latency = arrival of the actuator command minus arrival of
   the joint_states sample it answers, both seen by this process (two DDS hops and two nodes,
   like the round trip); missed periods = samples without an answer before the next sample,
   overall and in stance.
3. Lockstep speed: simulated seconds per wall second of the bringup, separate processes,
   composed (one process, one executor) and the chained control-loop host; separate and
   composed also pipelined (``--actuation-periods 2``: three samples in flight), with the
   difference of their mean apex (hops 5..) to the unpipelined run's.

Prints a table, then one JSON line.

    python bench/bench_graph.py [--seconds 5]
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import rclpy
from sensor_msgs.msg import JointState

from hopper_description.model import JOINT_NAMES, HopperModel
from hopper_description.parameters import default_params
from hopper_msgs.msg import ActuatorCommand, HopState
from hopper_planning.optimize import ensure_trajectory
from hopper_ros.node_util import make_executor, qos_best_effort, stamp_to_float

ROOT = Path(__file__).resolve().parents[1]
LIB = ROOT / "install"

ECHO = """
import rclpy
from sensor_msgs.msg import JointState
from hopper_ros.node_util import make_executor, qos_best_effort, spin_until_shutdown, init_ros
init_ros()
n = rclpy.create_node("echo")
pub = n.create_publisher(JointState, "pong", qos_best_effort())
n.create_subscription(JointState, "ping", pub.publish, qos_best_effort())
ex = make_executor(); ex.add_node(n); spin_until_shutdown(ex)
"""


def pct(a, q):
    return float(np.percentile(a, q)) if len(a) else float("nan")


def raw_round_trip(env, seconds):
    p = subprocess.Popen([sys.executable, "-c", ECHO], env=env)
    node = rclpy.create_node("bench_rtt")
    sent, rtt = {}, []
    pub = node.create_publisher(JointState, "ping", qos_best_effort())

    def on_pong(m):
        k = m.header.stamp.nanosec
        if k in sent:
            rtt.append(time.perf_counter() - sent.pop(k))

    node.create_subscription(JointState, "pong", on_pong, qos_best_effort())
    ex = make_executor()
    ex.add_node(node)
    time.sleep(2.0)
    t_end = time.perf_counter() + seconds
    k = 0
    next_t = time.perf_counter()
    while time.perf_counter() < t_end:
        now = time.perf_counter()
        if now >= next_t:
            m = JointState(
                name=list(JOINT_NAMES),
                position=[0.1, 0.0, 0.0],
                velocity=[0.0] * 3,
                effort=[0.0] * 3,
            )
            k += 1
            m.header.stamp.nanosec = k
            sent[k] = time.perf_counter()
            pub.publish(m)
            next_t += 1e-3
        ex.spin_once(timeout_sec=max(0.0, next_t - time.perf_counter()))
    p.terminate()
    p.wait(5)
    node.destroy_node()
    return np.array(rtt[200:]), k


def closed_loop(env, seconds, traj_dir):
    exe = {
        "sim": LIB / "hopper_sim/lib/hopper_sim/sim_node",
        "est": LIB / "hopper_control/lib/hopper_control/estimator_node",
        "ctl": LIB / "hopper_control/lib/hopper_control/controller_node",
    }
    procs = [
        subprocess.Popen([str(exe["sim"]), "--ros-args", "-p", "mode:=realtime"], env=env),
        subprocess.Popen([str(exe["est"])], env=env),
        subprocess.Popen(
            [str(exe["ctl"]), "--ros-args", "-p", f"trajectory_dir:={traj_dir}"], env=env
        ),
    ]
    node = rclpy.create_node("bench_loop")
    seen, lat, stance = {}, [], {}
    answered = set()

    def on_js(m):
        seen[round(stamp_to_float(m.header.stamp), 6)] = time.perf_counter()

    def on_cmd(m):
        k = round(stamp_to_float(m.header.stamp), 6)
        if k in seen and k not in answered:
            answered.add(k)
            lat.append(time.perf_counter() - seen[k])

    def on_truth(m):
        stance[round(stamp_to_float(m.header.stamp), 6)] = m.domain in (3, 4)

    node.create_subscription(JointState, "joint_states", on_js, qos_best_effort(50))
    node.create_subscription(ActuatorCommand, "actuator/command", on_cmd, qos_best_effort(50))
    node.create_subscription(HopState, "ground_truth", on_truth, qos_best_effort(50))
    ex = make_executor()
    ex.add_node(node)
    t_start = time.perf_counter()
    while time.perf_counter() - t_start < 4.0:  # start-up: parameters, trajectory
        ex.spin_once(timeout_sec=0.05)
    seen.clear()
    lat.clear()
    answered.clear()
    t_end = time.perf_counter() + seconds
    while time.perf_counter() < t_end:
        ex.spin_once(timeout_sec=0.05)
    for p in procs:
        p.terminate()
    for p in procs:
        p.wait(10)
    keys = sorted(seen)
    missed = [k for k in keys[:-1] if k not in answered]
    st = [k for k in keys[:-1] if stance.get(k)]
    missed_st = [k for k in st if k not in answered]
    node.destroy_node()
    return np.array(lat), len(keys), len(missed), len(st), len(missed_st)


def lockstep_speed(env, traj_dir, shape: str, pipeline: int = 0, hops=30):
    """(simulated s, wall s, mean true apex of hops 5.. [m]) of a lockstep bringup; ``shape``:
    separate | composed | chained."""
    out = Path(tempfile.mkdtemp()) / "s.json"
    cmd = [
        str(LIB / "hopper_bringup/lib/hopper_bringup/bringup"),
        "--hops",
        str(hops),
        "--no-evaluate",
        "--trajectory-dir",
        str(traj_dir),
        "--json",
        str(out),
        "--actuation-periods",
        str(pipeline),
    ]
    cmd += {"separate": [], "composed": ["--composed"], "chained": ["--loop", "chained"]}[shape]
    subprocess.run(cmd, env=env, capture_output=True, timeout=600)
    s = json.loads(out.read_text())
    sim_t = max(h["t_s"] for h in s["hops"])
    apex = [h["apex_clearance_true_m"] for h in s["hops"] if h["hop"] >= 5]
    return sim_t, s["wall_s"], statistics.fmean(apex)


LOCKSTEP = (("separate", 0), ("separate", 2), ("composed", 0), ("composed", 2), ("chained", 0))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=5.0)
    a = ap.parse_args()
    env = dict(
        os.environ,
        ROS_DOMAIN_ID=str(150 + os.getpid() % 50),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
    )
    os.environ.update(env)
    traj_dir = ROOT / "out/trajectories"
    model = HopperModel(default_params("double"))
    ensure_trajectory(traj_dir, model, 0.3)  # before the graph starts, as the bringup does
    rclpy.init()
    rtt, n_sent = raw_round_trip(env, a.seconds)
    lat, n, missed, n_st, missed_st = closed_loop(env, a.seconds, traj_dir)
    rclpy.shutdown()
    speed = {(shape, n): lockstep_speed(env, traj_dir, shape, n) for shape, n in LOCKSTEP}
    fig = {
        "raw_rtt_ms_median": 1e3 * statistics.median(rtt),
        "raw_rtt_ms_p99": 1e3 * pct(rtt, 99),
        "raw_lost_fraction": 1 - (len(rtt) + 200) / n_sent,
        "loop_latency_ms_median": 1e3 * statistics.median(lat),
        "loop_latency_ms_p99": 1e3 * pct(lat, 99),
        "loop_over_raw_median": statistics.median(lat) / statistics.median(rtt),
        "missed_periods_fraction": missed / max(n - 1, 1),
        "missed_periods_stance_fraction": missed_st / max(n_st, 1),
    }
    for (shape, n), (sim_t, wall, apex) in speed.items():
        name = f"lockstep_{shape}" + (f"_pipelined_{n}" if n else "")
        fig[f"{name}_x_realtime"] = sim_t / wall
        if n:
            fig[f"{name}_apex_minus_unpipelined_mm"] = 1e3 * (apex - speed[(shape, 0)][2])
    print(f"{'measure':<44}{'value':>10}")
    print(
        f"{'raw rclpy round trip, median / p99 [ms]':<44}"
        f"{fig['raw_rtt_ms_median']:>5.3f} / {fig['raw_rtt_ms_p99']:.3f}"
    )
    print(
        f"{'closed loop sensor->command, median / p99 [ms]':<44}"
        f"{fig['loop_latency_ms_median']:>5.3f} / {fig['loop_latency_ms_p99']:.3f}"
    )
    print(f"{'closed loop / raw round trip (median)':<44}{fig['loop_over_raw_median']:>10.2f}")
    print(
        f"{'missed periods, all / stance':<44}{fig['missed_periods_fraction']:>8.2%} / "
        f"{fig['missed_periods_stance_fraction']:.2%}"
    )
    for (shape, n), (sim_t, wall, apex) in speed.items():
        label = f"lockstep, {shape}" + (f", pipelined {n}" if n else "") + " [x real time]"
        extra = ""
        if n:
            extra = f"  (apex {1e3 * (apex - speed[(shape, 0)][2]):+.3f} mm)"
        print(f"{label:<44}{sim_t / wall:>10.2f}{extra}")
    print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in fig.items()}))


if __name__ == "__main__":
    main()

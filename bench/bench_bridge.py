"""Benchmark of the hardware path: command latency through the bridge and the emulator.

Latency = from the board sampling its sensors to the board applying the command that answers
that sample (measured by the emulator on its own clock):

1. baseline: raw UDP round trip board -> echo process -> board over loopback, 1 kHz;
2. bridge: emulator (real time, 1 kHz) -> bridge node -> joint_states -> an answering node in
   this process -> actuator/command -> bridge -> emulator (two UDP and two DDS hops);
3. graph: the bringup with ``--backend hardware`` (estimator and controller answer), 1 kHz.

Each is run ``--repeat`` times; medians are printed with their ratio to the baseline, then one
JSON line.

    python bench/bench_bridge.py [--seconds 4] [--repeat 3]
"""

import argparse
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import rclpy
from sensor_msgs.msg import JointState

from hopper_hardware.wire import write_key
from hopper_msgs.msg import ActuatorCommand
from hopper_ros.node_util import make_executor, qos_best_effort

ROOT = Path(__file__).resolve().parents[1]
EMULATOR = ROOT / "install/hopper_hardware/lib/hopper_hardware/hardware_emulator"
BRIDGE = ROOT / "install/hopper_hardware/lib/hopper_hardware/bridge_node"
BRINGUP = ROOT / "install/hopper_bringup/lib/hopper_bringup/bringup"

UDP_ECHO = """
import socket, sys
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.bind(("127.0.0.1", int(sys.argv[1])))
while True:
    d, a = s.recvfrom(2048); s.sendto(d, a)
"""


def udp_baseline(seconds: float) -> dict:
    port = 46000 + os.getpid() % 1000
    echo = subprocess.Popen([sys.executable, "-c", UDP_ECHO, str(port)])
    time.sleep(0.3)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.settimeout(0.05)
    rtt = []
    t_next = time.monotonic()
    t_end = t_next + seconds
    while time.monotonic() < t_end:
        t0 = time.monotonic()
        s.sendto(b"x" * 44, ("127.0.0.1", port))
        try:
            s.recvfrom(2048)
            rtt.append(time.monotonic() - t0)
        except TimeoutError:
            pass
        t_next += 1e-3
        time.sleep(max(0.0, t_next - time.monotonic()))
    echo.kill()
    return {"latency_p50_ms": 1e3 * float(np.median(rtt)), "samples": len(rtt)}


def bridge_path(seconds: float, env) -> dict:
    ports = 47000 + os.getpid() % 500 * 2
    with tempfile.TemporaryDirectory() as d:
        summary = Path(d) / "emu.json"
        key = Path(d) / "link.key"
        write_key(key)  # the authenticated link, as a robot runs it
        emu = subprocess.Popen(
            [
                str(EMULATOR),
                *("--port", str(ports), "--bridge-port", str(ports + 1)),
                *("--duration", str(seconds + 3), "--summary", str(summary)),
                *("--key-file", str(key)),
            ],
            env=env,
            stdout=subprocess.DEVNULL,
        )
        br = subprocess.Popen(
            [
                str(BRIDGE),
                *("--ros-args", "-p", f"peer_port:={ports}"),
                *("-p", f"local_port:={ports + 1}", "-p", "autostart:=true"),
                *("-p", f"key_file:={key}"),
            ],
            env=env,
            stderr=subprocess.DEVNULL,
        )
        rclpy.init()
        node = rclpy.create_node("bench_answer")
        pub = node.create_publisher(ActuatorCommand, "actuator/command", qos_best_effort())

        def answer(m: JointState):
            pub.publish(ActuatorCommand(header=m.header, mode=1, force=0.0))

        node.create_subscription(JointState, "joint_states", answer, qos_best_effort())
        ex = make_executor()
        ex.add_node(node)
        t_end = time.monotonic() + seconds + 4
        while time.monotonic() < t_end and emu.poll() is None:
            ex.spin_once(timeout_sec=0.01)
        emu.wait(10)
        br.send_signal(signal.SIGINT)
        br.wait(10)
        node.destroy_node()
        rclpy.shutdown()
        return json.loads(summary.read_text())


def graph_path(env) -> dict:
    ports = 48000 + os.getpid() % 500 * 2
    with tempfile.TemporaryDirectory() as d:
        summary = Path(d) / "emu.json"
        subprocess.run(
            [
                str(BRINGUP),
                *("--backend", "hardware", "--hops", "8", "--no-evaluate"),
                *("--board-port", str(ports), "--bridge-port", str(ports + 1)),
                *("--trajectory-dir", str(ROOT / "out/trajectories"), "--json", f"{d}/b.json"),
                f"--emulator-args=--summary {summary}",
            ],
            env=env,
            capture_output=True,
            timeout=600,
        )
        return json.loads(summary.read_text())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    env = dict(os.environ, ROS_DOMAIN_ID=str(150 + os.getpid() % 50))
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.update(env)
    rows = {"udp": [], "bridge": [], "graph": []}
    answered = {"bridge": [], "graph": []}
    for _ in range(a.repeat):
        rows["udp"].append(udp_baseline(a.seconds)["latency_p50_ms"])
        b = bridge_path(a.seconds, env)
        rows["bridge"].append(b["latency_p50_ms"])
        answered["bridge"].append(b.get("latency_p90_ms"))
        g = graph_path(env)
        rows["graph"].append(g["latency_p50_ms"])
        answered["graph"].append(g.get("latency_p90_ms"))
    base = statistics.median(rows["udp"])
    out = {}
    print(f"{'path':<8} {'median p50 [ms]':>16} {'median p90 [ms]':>16} {'x UDP RTT':>10}")
    for k, v in rows.items():
        p50 = statistics.median(v)
        p90 = statistics.median(answered[k]) if k in answered else float("nan")
        print(f"{k:<8} {p50:>16.3f} {p90:>16.3f} {p50 / base:>10.2f}")
        out[f"{k}_latency_p50_ms"] = round(p50, 3)
        if k in answered:
            out[f"{k}_latency_p90_ms"] = round(p90, 3)
        out[f"{k}_ratio_to_udp"] = round(p50 / base, 2)
    print(json.dumps(out))


if __name__ == "__main__":
    main()

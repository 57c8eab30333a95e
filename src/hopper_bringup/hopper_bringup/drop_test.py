"""``drop_test``: zero-current drop tests over the node graph, one recorded bag per height.

    drop_test --heights 0.1,0.2,0.3 --seconds 1.5 --out runs/drops [--model double]

For each height the simulator (lockstep) starts at rest at that apex, the controller holds zero
current, and the recorder writes ``<out>/drop_<height>`` (MCAP) until the simulated time reaches
``--seconds``. The bags feed ``identify``.
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import time
from pathlib import Path

import rclpy
from rosgraph_msgs.msg import Clock

from .bringup import NODES, executable, ros_args


def run_drop(height: float, seconds: float, bag: Path, model: str, params, env) -> int:
    rec = subprocess.Popen(
        [
            *executable("hopper_bringup", "record"),
            "--out",
            str(bag),
            "--topics",
            "joint_states,robot_parameters,ground_truth",
        ],
        env=env,
        stdout=subprocess.PIPE,
        text=True,
    )
    if not rec.stdout.readline().startswith("record: writing"):
        return 1
    sim = {
        "model": model,
        "mode": "lockstep",
        "initial_clearance": height,
        "min_subscribers": 2,
        "min_truth_subscribers": 1,
    }
    if params:
        sim["parameter_file"] = str(params)
    cfg = {"sim": sim, "estimator": {}, "controller": {"mode": "zero"}}
    procs = [
        subprocess.Popen([*executable(*NODES[n]), *ros_args(cfg[n])], env=env)
        for n in ("sim", "estimator", "controller")
    ]
    node = rclpy.create_node("drop_test")
    t_sim = [0.0]
    node.create_subscription(
        Clock, "/clock", lambda m: t_sim.__setitem__(0, m.clock.sec + 1e-9 * m.clock.nanosec), 10
    )
    t0 = time.monotonic()
    while t_sim[0] < seconds and time.monotonic() - t0 < 60 + 10 * seconds:
        rclpy.spin_once(node, timeout_sec=0.1)
    node.destroy_node()
    for p in procs:
        p.send_signal(signal.SIGINT)
    codes = [p.wait(10) for p in procs]
    time.sleep(0.3)
    rec.send_signal(signal.SIGINT)
    codes.append(rec.wait(20))
    print(f"drop_test: {height:.3f} m -> {bag} ({t_sim[0]:.2f} s simulated)", flush=True)
    return 0 if all(c in (0, -2) for c in codes) and t_sim[0] >= seconds else 1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="drop_test", description=__doc__.split("\n\n")[0])
    ap.add_argument("--heights", default="0.1,0.2,0.3", help="drop heights (foot clearance) [m]")
    ap.add_argument("--seconds", type=float, default=1.5, help="simulated time per drop [s]")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--model", choices=("double", "single"), default="double")
    ap.add_argument("--params", type=Path, help="YAML parameters of the simulated robot")
    a = ap.parse_args(argv)
    heights = [float(h) for h in a.heights.split(",")]
    a.out.mkdir(parents=True, exist_ok=True)
    import os

    env = dict(os.environ, PYTHONUNBUFFERED="1")
    rclpy.init()
    try:
        rc = 0
        for h in heights:
            rc |= run_drop(h, a.seconds, a.out / f"drop_{h:.3f}", a.model, a.params, env)
    finally:
        rclpy.try_shutdown()
    return rc


if __name__ == "__main__":
    sys.exit(main())

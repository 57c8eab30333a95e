"""``drop_test``: zero-current drop tests over the node graph, one recorded bag per height.

    drop_test --heights 0.1,0.2,0.3 --seconds 1.5 --out runs/drops [--model double]

For each height the simulator (lockstep) starts at rest at that apex, the controller holds zero
current, and the recorder writes ``<out>/drop_<height>`` (MCAP) until the simulated time reaches
``--seconds``. The bags feed ``identify``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import rclpy
from rosgraph_msgs.msg import Clock

from .graph import GraphOptions, build_graph
from .supervisor import StartError, Supervisor


def run_drop(height: float, seconds: float, bag: Path, model: str, params, env) -> int:
    """One drop: the graph of the bringup with the controller at zero current, recorded."""
    o = GraphOptions(
        model=model,
        params=params,
        initial_clearance=height,
        mode="lockstep",
        controller_mode="zero",
        record=bag,
        record_topics="joint_states,robot_parameters,ground_truth",
        monitor=False,
    )
    node = rclpy.create_node("drop_test")
    t_sim = [0.0]
    node.create_subscription(
        Clock, "/clock", lambda m: t_sim.__setitem__(0, m.clock.sec + 1e-9 * m.clock.nanosec), 10
    )
    sup = Supervisor(build_graph(o), env, node)
    try:
        sup.start()
        t0 = time.monotonic()
        while t_sim[0] < seconds and time.monotonic() - t0 < 60 + 10 * seconds:
            rclpy.spin_once(node, timeout_sec=0.1)
            dead = sup.dead()
            if dead:
                print(f"drop_test: process(es) ended early: {dead}", file=sys.stderr)
                break
    except StartError as e:
        print(f"drop_test: {e}", file=sys.stderr)
    finally:
        sup.stop()
        node.destroy_node()
    print(f"drop_test: {height:.3f} m -> {bag} ({t_sim[0]:.2f} s simulated)", flush=True)
    failed = sup.failed()
    if failed:
        print(f"drop_test: processes ended badly: {failed}", file=sys.stderr)
    return 0 if not failed and t_sim[0] >= seconds else 1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="drop_test", description=__doc__.split("\n\n")[0])
    ap.add_argument("--heights", default="0.1,0.2,0.3", help="drop heights (foot clearance) [m]")
    ap.add_argument("--seconds", type=float, default=1.5, help="simulated time per drop [s]")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--model", choices=("double", "single"), default="double")
    ap.add_argument("--params", type=Path, help="YAML parameters of the simulated robot")
    a = ap.parse_args(argv)
    heights = [float(h) for h in a.heights.split(",")]
    if a.params is not None:  # the simulator would refuse it: say so before anything starts
        from hopper_description.parameters import ParameterError, load_params

        try:
            load_params(a.params)
        except ParameterError as e:
            print(f"drop_test: {e}", file=sys.stderr)
            return 2
    a.out.mkdir(parents=True, exist_ok=True)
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

"""``composed``: the simulator (or, with ``--backend hardware``, the hardware bridge), estimator,
controller and monitor nodes in one process with one EventsExecutor (lower latency and CPU than
separate processes). ``--config`` takes the JSON the bringup builds:
{"sim": {...}, "estimator": {...}, "controller": {...}, "monitor": {...}}."""

from __future__ import annotations

import argparse
import json
import sys

import rclpy

from hopper_control.controller_node import ControllerNode
from hopper_control.estimator_node import EstimatorNode
from hopper_control.monitor_node import MonitorNode
from hopper_hardware.bridge_node import BridgeNode
from hopper_ros.node_util import init_ros, make_executor, spin_until_shutdown
from hopper_sim.sim_node import SimulatorNode

CLASSES = {
    "sim": SimulatorNode,
    "estimator": EstimatorNode,
    "controller": ControllerNode,
    "monitor": MonitorNode,
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="composed")
    ap.add_argument("--config", default="{}")
    ap.add_argument("--backend", choices=("sim", "hardware"), default="sim")
    a, rest = ap.parse_known_args(argv)
    cfg = json.loads(a.config)
    init_ros(rest)
    classes = dict(CLASSES, sim=BridgeNode) if a.backend == "hardware" else CLASSES
    nodes = [cls(**cfg.get(name, {})) for name, cls in classes.items()]
    ex = make_executor()
    for n in nodes:
        ex.add_node(n)
    try:
        spin_until_shutdown(ex)
    finally:
        for n in nodes:
            if isinstance(n, BridgeNode):
                if n.core is not None:
                    n._close()  # zero current, disabled, link closed
            elif hasattr(n, "on_shutdown"):
                n.on_shutdown()
            n.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""``composed``: the simulator (or, with ``--backend hardware``, the hardware bridge), estimator,
controller and monitor nodes in one process with one EventsExecutor (lower latency and CPU than
separate processes). ``--config`` takes the JSON the bringup builds:
{"robot": {...}, "estimator": {...}, "controller": {...}, "monitor": {...}}."""

from __future__ import annotations

import argparse
import json
import sys
from functools import partial

from hopper_control.controller_node import ControllerNode
from hopper_control.estimator_node import EstimatorNode
from hopper_control.monitor_node import MonitorNode
from hopper_hardware.bridge_node import BridgeNode
from hopper_ros.node_util import run_nodes
from hopper_sim.sim_node import SimulatorNode

CLASSES = {
    "robot": SimulatorNode,
    "estimator": EstimatorNode,
    "controller": ControllerNode,
    "monitor": MonitorNode,
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="composed", description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default="{}", help="JSON: node name -> parameter overrides")
    ap.add_argument("--backend", choices=("sim", "hardware"), default="sim")
    a, rest = ap.parse_known_args(argv)
    cfg = json.loads(a.config)
    classes = dict(CLASSES, robot=BridgeNode) if a.backend == "hardware" else CLASSES
    run_nodes([partial(cls, **cfg.get(name, {})) for name, cls in classes.items()], rest)
    return 0


if __name__ == "__main__":
    sys.exit(main())

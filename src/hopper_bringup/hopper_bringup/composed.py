"""``composed``: the robot interface (the simulator node, or with ``--backend hardware`` the
hardware bridge), estimator, controller and monitor nodes in one process with one executor.

With ``--chain`` the process is the robot's control-loop host: the estimator and controller
nodes do not subscribe to the 1 kHz topics; the robot interface's loop (its period thread, or
the bridge's receive thread) calls the estimator core, then the controller core, and applies
the command in the same period, with no DDS hop inside it. The nodes keep their parameters,
services and diagnostics and still publish hop_state, hop_events and actuator/command for
introspection; the monitor then runs in a process of its own.

``--config`` takes the JSON the bringup builds:
{"robot": {...}, "estimator": {...}, "controller": {...}, "monitor": {...}}.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from functools import partial

from hopper_control.controller_node import ControllerNode
from hopper_control.estimator_node import EstimatorNode
from hopper_control.loop import ControlChain
from hopper_control.monitor_node import MonitorNode
from hopper_hardware.bridge_node import BridgeNode
from hopper_ros.node_util import run_nodes
from hopper_sim.sim_node import SimulatorNode

ROBOT = {"sim": SimulatorNode, "hardware": BridgeNode}


class ChainStep:
    """The per-sample call the robot interface makes, ``(stamp, t, q, q', u) -> Command``
    (None until both nodes have their parameters and trajectory), and ``publish()``: the
    period's hop_state, hop_events and actuator/command, which the interface calls once the
    command is on its way (introspection never delays the answer)."""

    def __init__(self, estimator: EstimatorNode, controller: ControllerNode):
        self.estimator, self.controller = estimator, controller
        self._chain: ControlChain | None = None
        self._pending = None  # (estimate, repeated, stamp, u, command) not yet published

    def __call__(self, stamp, t, pos, vel, u):
        est, ctl = self.estimator.core, self.controller.ctl
        if est is None or ctl is None:
            return None
        chain = self._chain
        if chain is None or chain.estimator is not est or chain.controller is not ctl:
            chain = self._chain = ControlChain(est, ctl)  # new parameters: new cores
        out, cmd, repeated = chain.update(t, pos, vel, u, time.monotonic())
        self._pending = (out, repeated, stamp, u, cmd)
        return cmd

    def publish(self):
        """Publish what the last call answered (once)."""
        pending, self._pending = self._pending, None
        if pending is not None:
            out, repeated, stamp, u, cmd = pending
            self.estimator.publish_estimate(out, repeated, stamp, u)
            self.controller.publish_command(cmd, stamp)
            if not repeated and any(kind == "apex" for kind, _a, _b in out.events):
                self.controller.publish_regulation(stamp, out.hop_index)


def make_robot(cls, made: dict, params: dict):
    """The robot interface with the chain of the estimator and controller made before it;
    the estimator builds its filter for the robot's measured subset ahead."""
    robot = cls(chain=ChainStep(made["estimator"], made["controller"]), **params)
    made["estimator"].warm_subsets.append(robot.measured_subset)
    return robot


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="composed", description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default="{}", help="JSON: node role -> parameter overrides")
    ap.add_argument("--backend", choices=("sim", "hardware"), default="sim")
    ap.add_argument("--chain", action="store_true", help="the control-loop host (no monitor)")
    a, rest = ap.parse_known_args(argv)
    try:
        cfg = json.loads(a.config)
    except json.JSONDecodeError as e:
        ap.error(f"--config is not JSON: {e}")
    if not isinstance(cfg, dict):
        ap.error("--config must be a JSON object: role -> parameter overrides")
    robot = ROBOT[a.backend]
    if not a.chain:
        factories = [
            partial(robot, **cfg.get("robot", {})),
            partial(EstimatorNode, **cfg.get("estimator", {})),
            partial(ControllerNode, **cfg.get("controller", {})),
            partial(MonitorNode, **cfg.get("monitor", {})),
        ]
        run_nodes(factories, rest)
        return 0
    made = {}

    def make(role, cls, **kw):
        made[role] = cls(**kw, **cfg.get(role, {}))
        return made[role]

    factories = [  # the robot last: its loop starts at once and calls the other two
        partial(make, "estimator", EstimatorNode, chained=True),
        partial(make, "controller", ControllerNode, chained=True),
        partial(make_robot, robot, made, cfg.get("robot", {})),
    ]
    run_nodes(factories, rest)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""One source for every default: each installed parameter file of a node holds every parameter
the node declares, with the node's own default, and the node's defaults are its core's."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import rclpy
import yaml

from hopper_description.parameters import SPEC

ROOT = Path(__file__).resolve().parents[1]
INSTALL = ROOT / "install"
# Declared by every node (rclpy's own), or the robot's table (its own YAML files, checked by
# hopper_description's tests).
NOT_IN_FILES = {"use_sim_time", "start_type_description_service", *SPEC}


def nodes():
    from hopper_control.controller_node import ControllerNode
    from hopper_control.estimator_node import EstimatorNode
    from hopper_control.monitor_node import MonitorNode
    from hopper_hardware.bridge_node import BridgeNode
    from hopper_sim.sim_node import SimulatorNode

    return {
        "estimator": (EstimatorNode, "hopper_control/config/control.yaml"),
        "controller": (ControllerNode, "hopper_control/config/control.yaml"),
        "monitor": (MonitorNode, "hopper_control/config/control.yaml"),
        "simulator": (SimulatorNode, "hopper_sim/config/sim_node.yaml"),
        "bridge": (BridgeNode, "hopper_hardware/config/bridge.yaml"),
    }


def core_defaults(role: str) -> dict:
    """The defaults of the core configuration a node builds (its dataclass)."""
    from dataclasses import MISSING, fields

    from hopper_control.controller import ControllerConfig
    from hopper_control.estimator import EstimatorConfig
    from hopper_hardware.bridge_core import BridgeConfig
    from hopper_sim.sim_core import SimConfig

    cls = {
        "estimator": EstimatorConfig,
        "controller": ControllerConfig,
        "simulator": SimConfig,
        "bridge": BridgeConfig,
    }.get(role)
    if cls is None:
        return {}
    return {f.name: f.default for f in fields(cls) if f.default is not MISSING}


def installed(relative: str) -> dict:
    pkg, _, rest = relative.partition("/")
    return yaml.safe_load((INSTALL / pkg / "share" / pkg / rest).read_text())


def same(a, b) -> bool:
    if isinstance(a, float) or isinstance(b, float):
        return isinstance(a, (int, float)) and isinstance(b, (int, float)) and math.isclose(a, b)
    if isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)):
        return list(a) == list(b)
    return a == b


@pytest.mark.parametrize("role", ["estimator", "controller", "monitor", "simulator", "bridge"])
def test_the_installed_parameter_file_holds_every_declared_parameter_with_its_default(
    role, ros_env
):
    cls, relative = nodes()[role]
    rclpy.init()
    try:
        node = cls()
        try:
            declared = {
                name: p.value
                for name, p in node._parameters.items()
                if name not in NOT_IN_FILES and not name.startswith("qos_overrides")
            }
            name = node.get_name()
        finally:
            node.leave_safe() if hasattr(node, "leave_safe") else None
            node.destroy_node()
    finally:
        rclpy.shutdown()
    params = installed(relative).get(name, {}).get("ros__parameters", {})
    missing = sorted(set(declared) - set(params))
    assert not missing, f"{relative} lacks {name}'s {missing}"
    unknown = sorted(set(params) - set(declared))
    assert not unknown, f"{relative} sets {name}'s undeclared {unknown}"
    differ = {k: (params[k], declared[k]) for k in declared if not same(params[k], declared[k])}
    assert not differ, f"{relative}: file value, node default: {differ}"
    # The node's default of a parameter its core configuration also has is the core's.
    core = core_defaults(role)
    differ = {k: (declared[k], core[k]) for k in declared.keys() & core.keys()}
    differ = {k: v for k, v in differ.items() if not same(*v)}
    assert not differ, f"{name}: node default, core default: {differ}"

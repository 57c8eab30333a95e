"""The package boundaries are dependencies, checked: the cores import neither ROS nor CasADi,
the processes of the control loop never load CasADi, and the enumerations the cores keep
agree with the message definitions."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"

# The ROS-free core, by rule: every module of the core packages (physics, estimation, control,
# monitoring, protocols) but their nodes and message conversions, and the bringup's pieces that
# hold no ROS (the declarative graph, the run's evaluation, the live view's scene).
CORE_PACKAGES = ("hopper_description", "hopper_sim", "hopper_hardware", "hopper_control")
BRINGUP_CORE = ("graph", "evaluation", "live_scene", "launch_files", "foxglove_layout")


def modules_of(package: str) -> list[str]:
    return sorted(
        f"{package}.{f.stem}"
        for f in (SRC / package / package).glob("*.py")
        if f.stem != "__init__"
    )


def is_ros_side(name: str) -> bool:
    """A node, or the conversions between messages and the core's types."""
    mod = name.rsplit(".", 1)[1]
    return mod.endswith("_node") or mod == "ros_conversions"


CORE = [m for p in CORE_PACKAGES for m in modules_of(p) if not is_ros_side(m)]
CORE += [f"hopper_bringup.{m}" for m in BRINGUP_CORE]
# Offline tools, by rule every module of hopper_planning: ROS-free too, and the only place
# CasADi may be imported.
OFFLINE = modules_of("hopper_planning")
ROS = {
    "rclpy",
    "hopper_msgs",
    "hopper_ros",
    "sensor_msgs",
    "std_msgs",
    "diagnostic_msgs",
    "rosgraph_msgs",
    "lifecycle_msgs",
    "rcl_interfaces",
    "builtin_interfaces",
    "rosidl_runtime_py",
}
# Every process in the control loop (robot interface, estimator, controller, monitor).
LOOP_NODES = [
    "hopper_sim.sim_node",
    "hopper_hardware.bridge_node",
    "hopper_control.estimator_node",
    "hopper_control.controller_node",
    "hopper_control.monitor_node",
    "hopper_bringup.composed",
]


def module_file(name: str) -> Path:
    pkg, mod = name.split(".")
    return SRC / pkg / pkg / f"{mod}.py"


def imported_roots(path: Path) -> set[str]:
    """Top-level packages a module imports anywhere (module level or inside functions)."""
    roots = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            roots |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            roots.add(node.module.split(".")[0])
    return roots


@pytest.mark.parametrize("name", CORE + OFFLINE)
def test_core_and_offline_modules_import_no_ros(name):
    bad = imported_roots(module_file(name)) & ROS
    assert not bad, f"{name} imports {sorted(bad)}"


@pytest.mark.parametrize("name", CORE)
def test_core_modules_import_no_casadi(name):
    assert "casadi" not in imported_roots(module_file(name)), name


def loaded_after_import(modules: list[str]) -> set[str]:
    code = (
        "import importlib, sys\n"
        f"for m in {modules!r}: importlib.import_module(m)\n"
        "print(' '.join(sorted({k.split('.')[0] for k in sys.modules})))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return set(r.stdout.split())


def test_the_core_loads_neither_ros_nor_casadi_at_run_time():
    loaded = loaded_after_import(CORE)
    assert not loaded & (ROS | {"casadi"}), sorted(loaded & (ROS | {"casadi"}))


@pytest.mark.parametrize("name", LOOP_NODES)
def test_control_loop_processes_never_load_casadi(name):
    loaded = loaded_after_import([name])
    assert "rclpy" in loaded  # the check sees what the node loads
    assert "casadi" not in loaded


def test_the_rule_finds_the_cores_and_leaves_out_the_nodes():
    """The lists above come from the tree: a new core module is checked without anyone adding
    it, and the nodes are not taken for core."""
    for name in ("hopper_sim.kernel", "hopper_sim.fast", "hopper_control.estimator",
                 "hopper_hardware.wire", "hopper_description.model"):  # fmt: skip
        assert name in CORE, name
    for name in ("hopper_planning.batch_loop", "hopper_planning.closed_loop",
                 "hopper_planning.robustness_study", "hopper_planning.optimizer"):  # fmt: skip
        assert name in OFFLINE, name
    assert not [m for m in CORE if is_ros_side(m)]
    assert "hopper_control.estimator_node" not in CORE


def test_a_failing_boundary_is_seen():
    """The checks above would notice a core module that reached for ROS."""
    assert "rclpy" in loaded_after_import(["hopper_ros.node_util"])
    assert "casadi" in loaded_after_import(["hopper_planning.optimizer"])


def test_core_enumerations_agree_with_the_messages():
    from hopper_control.controller import Source
    from hopper_description.model import EVENT_IMPACT, EVENT_RELEASE, Domain
    from hopper_msgs.msg import ActuatorCommand, HopEvent, HopState
    from hopper_ros.ros_conversions import EVENT_CODES

    for s in Source:
        assert getattr(ActuatorCommand, f"SOURCE_{s.name}") == s.value
    for d in Domain:
        assert getattr(HopState, f"DOMAIN_{d.name}") == d.value
    assert set(EVENT_CODES) == {*EVENT_IMPACT, *EVENT_RELEASE, "apex", "perturbation"}
    for kind, code in EVENT_CODES.items():
        assert getattr(HopEvent, kind.upper()) == code


def test_no_function_in_src_is_over_100_lines():
    """A function a newcomer reads at once: cut along its sections when it grows."""
    long = []
    for path in SRC.rglob("*.py"):
        if "test" in path.parts or "launch" in path.parts:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                lines = node.end_lineno - node.lineno + 1
                if lines > 100:
                    long.append(f"{path.relative_to(SRC)}:{node.lineno} {node.name} ({lines})")
    assert not long, long

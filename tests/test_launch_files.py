"""The launch files are the bringup's graph: the shipped files are what the generator writes
from hopper_bringup.graph, and evaluated with their arguments (upstream launch is not on PyPI:
its classes are recorded here) they start the graph's processes with the graph's parameters.
(Checked by hand with upstream launch and launch_ros: each file starts, namespaces and stops
its nodes cleanly.)"""

import json
import sys
import types
from pathlib import Path

import pytest
import yaml

from hopper_bringup.graph import CHAINED, GraphOptions, build_graph, compose
from hopper_bringup.launch_files import launch_files, render

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ROOT / "src/hopper_bringup/launch"
INSTALLED = ROOT / "install/hopper_bringup/share/hopper_bringup/launch"


@pytest.mark.parametrize("lf", launch_files(), ids=lambda lf: lf.name)
def test_the_shipped_launch_files_are_generated_from_the_graph(lf):
    shipped = (LAUNCH / lf.name).read_text()
    assert shipped == render(lf), (
        f"regenerate: python -m hopper_bringup.launch_files --out {LAUNCH}"
    )
    assert (INSTALLED / lf.name).read_text() == shipped  # installed where ros2 launch looks


class Rec:
    """A recorded launch action or substitution: its class name, arguments and keywords."""

    def __init__(self, kind, *args, **kw):
        self.kind, self.args, self.kw = kind, args, kw


def stub_modules():
    def cls(kind):
        return lambda *a, **k: Rec(kind, *a, **k)

    mods = {}
    for name, members in {
        "launch": ["LaunchDescription"],
        "launch.actions": ["DeclareLaunchArgument", "ExecuteProcess"],
        "launch.conditions": ["IfCondition"],
        "launch.substitutions": ["LaunchConfiguration"],
        "launch_ros.actions": ["Node"],
        "launch_ros.parameter_descriptions": ["ParameterValue"],
        "launch_ros.substitutions": ["ExecutableInPackage"],
    }.items():
        m = types.ModuleType(name)
        for member in members:
            setattr(m, member, cls(member))
        mods[name] = m
    mods["launch_ros"] = types.ModuleType("launch_ros")
    return mods


def evaluate(path: Path, overrides: dict) -> tuple[list, dict]:
    """The file's (actions, launch arguments' values), with the recorded classes."""
    saved = {k: sys.modules.get(k) for k in stub_modules()}
    sys.modules.update(stub_modules())
    try:
        ns = {}
        exec(compile(path.read_text(), str(path), "exec"), ns)
        desc = ns["generate_launch_description"]()
    finally:
        for k, v in saved.items():
            if v is None:
                sys.modules.pop(k, None)
            else:
                sys.modules[k] = v
    actions = desc.args[0]
    values = {}
    for a in actions:
        if a.kind == "DeclareLaunchArgument":
            values[a.args[0]] = a.kw.get("default_value")
    values.update(overrides)
    assert None not in values.values(), f"a required argument is not given: {values}"
    return [a for a in actions if a.kind != "DeclareLaunchArgument"], values


def text(v, values) -> str:
    """A substitution (or a list of them) as launch joins it."""
    if isinstance(v, Rec) and v.kind == "LaunchConfiguration":
        return values[v.args[0]]
    if isinstance(v, list):
        return "".join(text(x, values) for x in v)
    assert isinstance(v, str), v
    return v


def parameter(v, values):
    """A node parameter as launch_ros evaluates it: substitutions read as YAML, a
    ParameterValue of type str as the text itself."""
    if isinstance(v, Rec) and v.kind == "ParameterValue":
        assert v.kw == {"value_type": str}
        return text(v.args[0], values)
    if isinstance(v, (Rec, list)):
        return yaml.safe_load(text(v, values))
    return v


def processes(path: Path, overrides: dict) -> list[dict]:
    actions, values = evaluate(path, overrides)
    out = []
    for a in actions:
        if a.kind == "ExecuteProcess":
            exe, *args = a.kw["cmd"]
            assert exe.kind == "ExecutableInPackage"
            cond = a.kw.get("condition")
            out.append(
                {
                    "package": exe.args[1],
                    "executable": exe.args[0],
                    "args": [text(x, values) for x in args],
                    "condition": cond and text(cond.args[0], values),
                }
            )
            continue
        assert a.kind == "Node" and a.kw["remappings"] == [("/clock", "clock")]
        params = a.kw.get("parameters", [{}])[0]
        out.append(
            {
                "package": a.kw["package"],
                "executable": a.kw["executable"],
                "namespace": text(a.kw["namespace"], values),
                "parameters": {k: parameter(v, values) for k, v in params.items()},
                "args": [text(x, values) for x in a.kw.get("arguments", [])],
            }
        )
    return out


def expected(specs, namespace=""):
    out = []
    for s in specs:
        if not s.ros:
            out.append(
                {
                    "package": s.package,
                    "executable": s.executable,
                    "args": s.args,
                    "condition": "true",
                }
            )
        else:
            out.append(
                {
                    "package": s.package,
                    "executable": s.executable,
                    "namespace": namespace,
                    "parameters": s.parameters,
                    "args": s.args,
                }
            )
    return out


def normalized(procs):
    """The composed host's --config as data (its JSON text may differ in spacing)."""
    for p in procs:
        if "--config" in p["args"]:
            i = p["args"].index("--config") + 1
            p["args"] = [*p["args"][:i], json.loads(p["args"][i]), *p["args"][i + 1 :]]
    return procs


def test_the_lockstep_graph_of_the_launch_file_is_the_bringups():
    args = {"model": "single", "clearance": "0.25", "trajectory_dir": "/traj", "namespace": "r7"}
    got = processes(LAUNCH / "hopper.launch.py", args)
    o = GraphOptions(
        model="single",
        clearance=0.25,
        initial_clearance=0.25,
        trajectory_dir=Path("/traj"),
        mode="lockstep",
    )
    assert normalized(got) == normalized(expected(build_graph(o), "r7"))
    for p in got:  # every process is an installed executable
        assert (ROOT / "install" / p["package"] / "lib" / p["package"] / p["executable"]).exists()


def test_the_hardware_graph_of_the_launch_file_is_the_bringups():
    args = {"key_file": "/k/link.key", "trajectory_dir": "/traj"}
    got = processes(LAUNCH / "hopper_hardware.launch.py", args)
    o = GraphOptions(
        mode="realtime",
        backend="hardware",
        key_file=Path("/k/link.key"),
        trajectory_dir=Path("/traj"),
        actuation_periods=3,
        rt_priority=50,
    )
    specs = build_graph(o)
    robot = next(s for s in specs if s.role == "robot")
    robot.parameters.update(peer_host="127.0.0.1", autostart=True)
    assert normalized(got) == normalized(expected(compose(specs, "hardware", CHAINED, ["--chain"])))
    emulate = processes(LAUNCH / "hopper_hardware.launch.py", {**args, "emulate": "false"})
    assert emulate[0]["condition"] == "false"  # a real board: no emulator
    with pytest.raises(AssertionError, match="required argument"):
        processes(LAUNCH / "hopper_hardware.launch.py", {})  # no key: refused


def test_two_robots_each_have_their_namespace_and_clock():
    got = processes(LAUNCH / "two_robots.launch.py", {"trajectory_dir": "/traj"})
    assert [p["namespace"] for p in got] == ["robot1"] * 4 + ["robot2"] * 4
    o = GraphOptions(trajectory_dir=Path("/traj"), mode="lockstep")
    one = expected(build_graph(o))
    assert normalized(got) == normalized(
        [{**p, "namespace": ns} for ns in ("robot1", "robot2") for p in one]
    )

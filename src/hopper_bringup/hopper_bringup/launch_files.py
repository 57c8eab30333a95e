"""The launch files of the suite (``ros2 launch hopper_bringup <file>`` on a full ROS 2
install), generated from the bringup's declarative graph (:func:`hopper_bringup.graph.
build_graph`), so that a launch and a bringup start the same processes with the same
parameters:

    python -m hopper_bringup.launch_files --out src/hopper_bringup/launch

A test checks that the shipped files are what this writes. The launch arguments (``model``,
``clearance``, ``namespace``, ...) enter the graph as ``$(var NAME)`` placeholders and come
out as ``LaunchConfiguration`` substitutions. What the bringup does around the graph stays
with it: optimizing missing trajectories (run ``optimize`` or a bringup first), driving the
bridge's lifecycle (here the bridge configures and activates itself, ``autostart``), the
evaluation and the summary.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import textwrap
from dataclasses import dataclass, field
from pathlib import Path

from .graph import CHAINED, GraphOptions, NodeSpec, build_graph, compose

PLACEHOLDER = re.compile(r"\$\(var (\w+)\)")
# Launch arguments that are numbers: unquoted in the composed host's JSON, parsed as YAML in a
# node's parameters; the others are strings (ParameterValue of type str: "" stays "").
NUMERIC = {"clearance", "board_port", "bridge_port"}


def var(name: str) -> str:
    return f"$(var {name})"


@dataclass
class Argument:
    name: str
    default: str | None  # None: the user must give it
    description: str


@dataclass
class LaunchFile:
    name: str
    doc: str
    arguments: list[Argument]
    graph: list[NodeSpec]  # the processes, started once under each namespace
    namespaces: list[str]  # names, or the placeholder of the namespace argument
    usage: str = ""
    conditions: dict[str, str] = field(default_factory=dict)  # role -> boolean argument


COMMON = [
    Argument("model", "double", "the robot's parameter set: double | single"),
    Argument("clearance", "0.3", "target foot clearance [m] (its trajectory file must exist)"),
    Argument(
        "trajectory_dir",
        "",
        "trajectory files ('': $ROS_HOME/hopper/trajectories)",
    ),
]
NAMESPACE = Argument("namespace", "", "the graph's namespace (its nodes, topics and clock)")


# The launch arguments every file has, as the graph's options.
COMMON_OPTIONS = {
    "model": var("model"),
    "clearance": var("clearance"),
    "initial_clearance": var("clearance"),
    "trajectory_dir": var("trajectory_dir"),
}


def _sim_graph() -> list[NodeSpec]:
    return build_graph(GraphOptions(**COMMON_OPTIONS, mode="lockstep"))


def _hardware_graph() -> list[NodeSpec]:
    """The bringup's real-time hardware graph: the board emulator (unless ``emulate:=false``),
    the control-loop host (bridge, estimator, controller in one process) and the monitor."""
    o = GraphOptions(
        **COMMON_OPTIONS,
        mode="realtime",
        backend="hardware",
        key_file=var("key_file"),
        board_port=var("board_port"),
        bridge_port=var("bridge_port"),
        actuation_periods=3,
        rt_priority=50,
        loop="topics",  # composed below, once the robot's parameters are set
    )
    specs = build_graph(o)
    robot = next(s for s in specs if s.role == "robot")
    robot.parameters["peer_host"] = var("board_host")
    robot.parameters["autostart"] = True  # no supervisor drives its lifecycle here
    return compose(specs, "hardware", CHAINED, ["--chain"])


def launch_files() -> list[LaunchFile]:
    hardware_args = [
        Argument("key_file", None, "the link key file (64 hex digits, mode 0600)"),
        Argument("emulate", "true", "start the board emulator (false: a real board)"),
        Argument("board_host", "127.0.0.1", "the board's IPv4 address"),
        Argument("board_port", "27000", "the board's UDP port"),
        Argument("bridge_port", "27001", "the bridge's UDP port"),
    ]
    return [
        LaunchFile(
            "hopper.launch.py",
            "The hopper graph in lockstep: the simulator, the phase estimator, the playback "
            "controller and the Poincaré monitor, each its own process (the bringup's default "
            "graph).",
            [*COMMON, NAMESPACE],
            _sim_graph(),
            [var("namespace")],
            "ros2 launch hopper_bringup hopper.launch.py [model:=single] [clearance:=0.25] "
            "[namespace:=robot1]",
        ),
        LaunchFile(
            "hopper_hardware.launch.py",
            "The hopper on its board, in real time: the board emulator (or a real board), the "
            "control-loop host (hardware bridge, phase estimator and controller in one "
            "process) and the Poincaré monitor (the bringup's --backend hardware graph).",
            [*COMMON, NAMESPACE, *hardware_args],
            _hardware_graph(),
            [var("namespace")],
            "ros2 launch hopper_bringup hopper_hardware.launch.py key_file:=/path/link.key "
            "[emulate:=false board_host:=192.168.1.20]",
            conditions={"board": "emulate"},
        ),
        LaunchFile(
            "two_robots.launch.py",
            "Two hopper graphs side by side in lockstep, namespaces robot1 and robot2, each "
            "with its own simulated clock.",
            COMMON,
            _sim_graph(),
            ["robot1", "robot2"],
            "ros2 launch hopper_bringup two_robots.launch.py [model:=single]",
        ),
    ]


# -- emission ----------------------------------------------------------------------------------
def _expr(value, parameter: bool = False) -> str:
    """A Python expression of a value, placeholders as LaunchConfiguration substitutions (a
    string with text around one: the list of pieces launch concatenates). ``parameter``: a
    node parameter's value (a string argument as a ParameterValue of type str)."""
    if isinstance(value, str):
        whole = PLACEHOLDER.fullmatch(value)
        if parameter and whole and whole.group(1) not in NUMERIC:
            return f"ParameterValue(Var({whole.group(1)!r}), value_type=str)"
        pieces = [p for p in PLACEHOLDER.split(value)]
        if len(pieces) == 1:
            return repr(value)
        out = []
        for i, p in enumerate(pieces):
            if i % 2:
                out.append(f"Var({p!r})")
            else:  # long text in pieces of a line each (launch joins them)
                out += [repr(p[k : k + 64]) for k in range(0, len(p), 64)]
        return out[0] if len(out) == 1 else "[" + ", ".join(out) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k!r}: {_expr(v, parameter)}" for k, v in value.items()) + "}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_expr(v) for v in value) + "]"
    return repr(value)


def _args(spec: NodeSpec) -> list:
    """The process's plain arguments; the composed host's JSON --config with placeholders."""
    args = list(spec.args)
    if "--config" in args:
        i = args.index("--config") + 1
        text = json.dumps(json.loads(args[i]))
        for name in NUMERIC:  # a number in the JSON: its placeholder unquoted
            text = text.replace(f'"{var(name)}"', var(name))
        args[i] = text
    return args


def _node(spec: NodeSpec, condition: str | None) -> str:
    """The action of one process; its namespace is the generated ``graph()``'s argument."""
    cond = f", condition=IfCondition(Var({condition!r}))" if condition else ""
    if not spec.ros:  # the board emulator: a plain process
        cmd = [f"ExecutableInPackage({spec.executable!r}, {spec.package!r})"]
        cmd += [_expr(a) for a in spec.args]
        return f"ExecuteProcess(cmd=[{', '.join(cmd)}], output='screen'{cond})"
    fields = [
        f"package={spec.package!r}",
        f"executable={spec.executable!r}",
        # (not for a process of several nodes: a name remaps every node of it)
        f"name={spec.node_name!r}" if spec.node_name and spec.executable != "composed" else "",
        "namespace=namespace",
        f"parameters=[{_expr(spec.parameters, parameter=True)}]" if spec.parameters else "",
        f"arguments={_expr(_args(spec))}" if spec.args else "",
        # A relative clock: /clock at the root, <namespace>/clock in one (one per graph).
        "remappings=[('/clock', 'clock')]",
        "output='screen'",
    ]
    return f"Node({', '.join(f for f in fields if f)}{cond})"


HEADER = (
    "# Generated from hopper_bringup.graph by `python -m hopper_bringup.launch_files`: change\n"
    "# the graph, not this file (a test checks that the two agree)."
)


def render(lf: LaunchFile) -> str:
    """The launch file's text (ruff-formatted, as the tree is)."""
    args = [
        f"DeclareLaunchArgument({a.name!r}"
        + (f", default_value={a.default!r}" if a.default is not None else "")
        + f", description={a.description!r})"
        for a in lf.arguments
    ]
    actions = [  # (a ROS install records with `ros2 bag record`)
        _node(s, lf.conditions.get(s.role))
        for s in lf.graph
        if s.role not in ("recorder", "live_view")
    ]
    graphs = [f"*graph({_expr(ns)})" for ns in lf.namespaces]
    doc = textwrap.fill(lf.doc, 96)
    usage = textwrap.fill(lf.usage, 92, initial_indent="    ", subsequent_indent="        ")
    text = f'''{HEADER}
"""{doc}

{usage}
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration as Var
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import ExecutableInPackage


def graph(namespace):
    """The graph's processes, its nodes under ``namespace``."""
    return [{", ".join(actions)}]


def generate_launch_description():
    return LaunchDescription([{", ".join([*args, *graphs])}])
'''
    if "ParameterValue(" not in "".join(actions):
        text = text.replace("from launch_ros.parameter_descriptions import ParameterValue\n", "")
    if "IfCondition(" not in "".join(actions):
        text = text.replace("from launch.conditions import IfCondition\n", "")
    if "ExecuteProcess(" not in "".join(actions):
        text = text.replace(", ExecuteProcess\n", "\n")
        text = text.replace("from launch_ros.substitutions import ExecutableInPackage\n", "")
    return _ruff_format(text)


def _ruff_format(text: str) -> str:
    ruff = Path(sys.executable).with_name("ruff")
    r = subprocess.run(
        [str(ruff), "format", "--stdin-filename", "launch.py", "-"],
        input=text,
        capture_output=True,
        text=True,
        check=True,
    )
    return r.stdout


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="launch_files", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True, help="the launch/ folder")
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    for lf in launch_files():
        (a.out / lf.name).write_text(render(lf))
        print(f"launch_files: {a.out / lf.name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The declarative description of a hopper graph: which processes, in which start order, with
which parameters. One description serves the separate-process mode (each node its own process,
``ros2 run`` style) and the composed mode (the nodes in one process, one executor).

Roles: ``board`` (the hardware emulator, when no robot is named), ``recorder``, ``robot`` (the
robot interface: simulator node or hardware bridge), ``estimator``, ``controller``, ``monitor``,
``live_view`` (optional: the Foxglove WebSocket server).
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

from hopper_control.trajectory_file import default_trajectory_dir

# The nodes that can share a process (composed mode), in start order.
COMPOSABLE = ("robot", "estimator", "controller", "monitor")
# The control-loop host: the robot interface calls the estimator and controller cores.
CHAINED = ("robot", "estimator", "controller")
ROBOT = {  # backend -> the robot interface's (package, executable, node name)
    "sim": ("hopper_sim", "sim_node", "hopper_sim"),
    "hardware": ("hopper_hardware", "bridge_node", "hopper_bridge"),
}


@dataclass
class NodeSpec:
    role: str
    package: str
    executable: str
    parameters: dict = field(default_factory=dict)  # ROS parameters (--ros-args -p)
    args: list[str] = field(default_factory=list)  # plain arguments (processes without ROS args)
    node_name: str | None = None  # the ROS node, for lifecycle transitions
    lifecycle: bool = False  # configured and activated by the supervisor
    remaps: list[str] = field(default_factory=list)  # ROS remapping rules (--ros-args -r)
    ros: bool = True  # a ROS process (takes --ros-args); the board emulator is not

    def command(self) -> list[str]:
        cmd = [*executable(self.package, self.executable), *self.args]
        if not self.ros or not (self.parameters or self.remaps):
            return cmd
        return cmd + ros_args(self.parameters, self.remaps)


def executable(pkg: str, exe: str) -> list[str]:
    """The installed executable lib/<pkg>/<exe> (what `ros2 run` would start); the module of
    the same name when the package is not installed (a source tree on PYTHONPATH)."""
    try:
        from ament_index_python.packages import get_package_prefix

        path = Path(get_package_prefix(pkg)) / "lib" / pkg / exe
        if path.exists():
            return [str(path)]
    except Exception:
        pass
    return [sys.executable, "-m", f"{pkg}.{exe}"]


def ros_args(params: dict, remaps=()) -> list[str]:
    out = ["--ros-args"]
    for k, v in params.items():
        if isinstance(v, bool):
            v = "true" if v else "false"
        out += ["-p", f"{k}:={v}"]
    for r in remaps:
        out += ["-r", r]
    return out


def namespace_remaps(namespace: str) -> list[str]:
    """The remapping rules that put a graph in ``namespace``: its nodes, and its clock (one
    /clock per graph: robots side by side in lockstep each keep their own simulated time)."""
    ns = namespace.strip("/")
    return [f"__ns:=/{ns}", f"/clock:=/{ns}/clock"] if ns else []


@dataclass
class GraphOptions:
    """What a user chooses; :func:`build_graph` turns it into processes."""

    model: str = "double"
    params: Path | None = None  # YAML parameter file: the model the controllers believe
    robot_params: Path | None = None  # the simulated robot's true parameters (None: params)
    clearance: float = 0.3  # [m] target
    initial_clearance: float = 0.3  # [m]
    mode: str = "lockstep"  # lockstep | realtime (the simulator backend)
    backend: str = "sim"  # sim | hardware
    board_host: str | None = None  # a real robot's board; None: start the emulator
    board_port: int = 27000
    bridge_port: int = 27001
    emulator_args: list[str] = field(default_factory=list)
    truth_log: Path | None = None  # the emulator's true apexes
    board_summary: Path | None = None  # the emulator's counters at its end (JSON)
    key_file: Path | None = None  # the link key of the board and the bridge (None: insecure)
    apex_regulation: bool = True  # the controller holds the apex at the target
    replan: bool = False  # the re-planner: identify the robot from its hops, re-plan its hop
    pd: bool = False
    kp: float = 1000.0
    kd: float = 60.0
    controller_mode: str = "playback"  # playback | zero
    sensor_set: str = "full"
    seed: int = 0
    control_period: float = 1e-3
    # The answer to sample k acts from period k + this (the robot interface's schedule); the
    # controller evaluates its profile that far ahead.
    actuation_periods: int = 0
    loop: str = "topics"  # topics | chained (the control-loop host in the robot's process)
    rt_priority: int = 0  # SCHED_FIFO priority of the robot's loop (0: none)
    perturb_every: int = 0
    trajectory_dir: Path = field(default_factory=default_trajectory_dir)
    record: Path | None = None  # bag directory
    record_topics: str | None = None
    storage: str = "mcap"
    truth_listeners: int = 0  # ground_truth subscribers the lockstep start waits for
    monitor: bool = True
    composed: bool = False
    namespace: str = ""  # the graph's namespace ("" : the root), its clock with it
    live_view_port: int | None = None  # a Foxglove WebSocket live view on this port


def build_graph(o: GraphOptions) -> list[NodeSpec]:
    """The processes of a graph in start order (the board and recorder first, so that the
    first messages are kept and the bridge finds its board)."""
    hardware = o.backend == "hardware"
    sim_time = not hardware and o.mode == "lockstep"
    common = {"use_sim_time": sim_time, "control_period": o.control_period}
    specs = []
    if hardware and not o.board_host:
        args = [
            *("--model", o.model, "--port", str(o.board_port)),
            *("--bridge-port", str(o.bridge_port), "--clearance", str(o.initial_clearance)),
            *("--seed", str(o.seed), "--period", str(o.control_period), "--hold-until-enabled"),
            *(["--truth-log", str(o.truth_log)] if o.truth_log else []),
            *(["--summary", str(o.board_summary)] if o.board_summary else []),
            *(["--params", str(o.robot_params or o.params)] if o.robot_params or o.params else []),
            *(["--key-file", str(o.key_file)] if o.key_file else ["--insecure"]),
            # The emulated board above the robot's host: a late board looks like a late robot.
            *(["--rt-priority", str(min(99, o.rt_priority + 10))] if o.rt_priority else []),
            *o.emulator_args,
        ]
        specs.append(
            NodeSpec("board", "hopper_hardware", "hardware_emulator", args=args, ros=False)
        )
    if o.record:
        args = ["--out", str(o.record), "--storage", o.storage]
        args += ["--counts", f"{o.record}.counts.json"]
        args += ["--topics", o.record_topics] if o.record_topics else []
        specs.append(NodeSpec("recorder", "hopper_bringup", "record", args=args))
    pkg, exe, name = ROBOT[o.backend]
    if hardware:
        robot = {
            "model": o.model,
            "peer_host": o.board_host or "127.0.0.1",
            "peer_port": o.board_port,
            "local_port": o.bridge_port,
            "actuation_delay_periods": o.actuation_periods,
            "control_period": o.control_period,
            "rt_priority": o.rt_priority,
        }
        if o.key_file:
            robot["key_file"] = str(o.key_file)
        else:
            robot["insecure"] = True
    else:
        robot = {
            "model": o.model,
            "mode": o.mode,
            "initial_clearance": o.initial_clearance,
            "sensor_set": o.sensor_set,
            "seed": o.seed,
            "perturb_every": o.perturb_every,
            "control_period": o.control_period,
            "actuation_delay_periods": o.actuation_periods,
            "rt_priority": o.rt_priority,
            # The graph's nodes on simulated time need /clock for their 1 s timers only.
            "clock_every": 10,
            # Listeners the lockstep start waits for: joint_states the estimator (unless the
            # chain calls it) and the recorder, ground_truth the recorder and the evaluation.
            "min_subscribers": int(o.loop != "chained") + int(bool(o.record)),
            "min_truth_subscribers": int(bool(o.record)) + o.truth_listeners,
        }
    if o.params:
        robot["parameter_file"] = str(o.params)
    if o.robot_params and not hardware:  # the board emulator takes them above
        robot["true_parameter_file"] = str(o.robot_params)
    specs.append(NodeSpec("robot", pkg, exe, robot, node_name=name, lifecycle=hardware))
    specs.append(NodeSpec("estimator", "hopper_control", "estimator_node", dict(common)))
    ctl = {"trajectory_dir": str(o.trajectory_dir), "clearance": o.clearance, **common}
    ctl["apex_regulation"] = o.apex_regulation
    if o.controller_mode != "playback":
        ctl["mode"] = o.controller_mode
    if o.actuation_periods:
        ctl["actuation_delay"] = o.actuation_periods * o.control_period
    if o.pd:
        ctl.update(kp=o.kp, kd=o.kd)
    specs.append(NodeSpec("controller", "hopper_control", "controller_node", ctl))
    if o.monitor:
        mon = {"target_clearance": o.clearance, "use_sim_time": common["use_sim_time"]}
        specs.append(NodeSpec("monitor", "hopper_control", "monitor_node", mon))
    if o.replan:
        rp = {"clearance": o.clearance, "trajectory_dir": str(o.trajectory_dir)}
        rp["control_period"] = o.control_period
        specs.append(NodeSpec("replanner", "hopper_bringup", "replanner", rp))
    if o.live_view_port is not None:
        view = {"port": o.live_view_port}
        specs.append(NodeSpec("live_view", "hopper_bringup", "live_view", view))
    if o.loop == "chained":
        specs = compose(specs, o.backend, CHAINED, ["--chain"])
    elif o.composed:
        specs = compose(specs, o.backend, COMPOSABLE)
    for s in specs:
        s.remaps = namespace_remaps(o.namespace)
    return specs


def compose(specs: list[NodeSpec], backend: str, roles, extra=()) -> list[NodeSpec]:
    """The nodes of ``roles`` as one process (``composed``), the others unchanged."""
    nodes = [s for s in specs if s.role in roles]
    config = {s.role: s.parameters for s in nodes}
    robot = next(s for s in nodes if s.role == "robot")
    one = NodeSpec(
        "robot",
        "hopper_bringup",
        "composed",
        args=["--config", json.dumps(config), "--backend", backend, *extra],
        node_name=robot.node_name,
        lifecycle=robot.lifecycle,
    )
    rest = [s for s in specs if s.role not in roles]
    i = next((k for k, s in enumerate(rest) if s.role == "monitor"), len(rest))
    return [*rest[:i], one, *rest[i:]]

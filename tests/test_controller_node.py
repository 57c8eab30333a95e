"""The controller over a running lockstep graph: what plays is always for the robot of
robot_parameters (a reset to another robot with no trajectory for it disables the motor and
says ERROR, never plays the old file), its clearance parameter is what plays or is about to,
and its diagnostics are told apart by namespace."""

import subprocess
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.srv import GetParameters
from rosutil import call, spin_until

from hopper_bringup.bringup import set_param
from hopper_bringup.graph import GraphOptions, build_graph
from hopper_description.model import HopperModel
from hopper_description.parameters import config_dir, default_params
from hopper_msgs.msg import ActuatorCommand, HopEvent
from hopper_msgs.srv import LoadTrajectory, ResetSimulation
from hopper_planning.optimize import ensure_trajectory
from hopper_ros.node_util import qos_best_effort, qos_events


@pytest.fixture(scope="module")
def double_dir(tmp_path_factory):
    """Trajectories of the double-spring robot only (0.25 and 0.3 m)."""
    d = tmp_path_factory.mktemp("double_only")
    model = HopperModel(default_params("double"))
    for c in (0.25, 0.3):
        ensure_trajectory(d, model, c, log=lambda s: None)
    return d


def get_clearance(node) -> float:
    r = call(
        node,
        GetParameters,
        "hopper_controller/get_parameters",
        GetParameters.Request(names=["clearance"]),
    )
    return r.values[0].double_value


class Graph:
    """A lockstep graph of the simulator, estimator and controller (one process, composed),
    started from the bringup's declarative graph."""

    def __init__(self, env, trajectory_dir, namespace=""):
        o = GraphOptions(
            mode="lockstep",
            composed=True,
            monitor=False,
            trajectory_dir=trajectory_dir,
            namespace=namespace,
        )
        self.procs = [subprocess.Popen(s.command(), env=env) for s in build_graph(o)]

    def stop(self):
        for p in self.procs:
            p.send_signal(2)
        codes = []
        for p in self.procs:
            try:
                codes.append(p.wait(15))
            except subprocess.TimeoutExpired:
                p.kill()
                codes.append("killed")
        return codes


def test_a_reset_to_another_robot_never_plays_the_old_trajectory(ros_env, ros, double_dir):
    status, commands, apexes = {}, [], []

    def on_diag(m):
        for st in m.status:
            status[st.name] = st

    ros.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 50)
    ros.create_subscription(
        ActuatorCommand, "actuator/command", commands.append, qos_best_effort(1000)
    )
    ros.create_subscription(
        HopEvent,
        "hop_events",
        lambda m: m.event == HopEvent.APEX and apexes.append(m),
        qos_events(),
    )
    g = Graph(ros_env, double_dir)
    try:
        ctl = "hopper_controller: controller"

        def values():
            return {kv.key: kv.value for kv in status[ctl].values} if ctl in status else {}

        assert spin_until(ros, lambda: values().get("clearance") == "0.300", 90), status
        assert status[ctl].level == b"\x00" and status[ctl].message == "playing"
        # The clearance parameter is the target: it and what plays agree after the apex.
        assert set_param(ros, "hopper_controller", "clearance", 0.25)
        assert get_clearance(ros) == 0.25
        n = len(apexes)
        assert spin_until(ros, lambda: len(apexes) > n + 1, 60)
        assert spin_until(ros, lambda: values().get("clearance") == "0.250", 5), values()
        # A reset to the single-spring robot, for which this folder has no trajectory.
        single = str(config_dir() / "single_spring.yaml")
        r = call(
            ros,
            ResetSimulation,
            "hopper_sim/reset",
            ResetSimulation.Request(apex_clearance=0.3, parameter_file=single),
        )
        assert r.success, r.message
        assert spin_until(ros, lambda: status[ctl].level == b"\x02", 10), status[ctl]
        assert "motor disabled: no trajectory for this robot at 0.25 m" in status[ctl].message
        assert "clearance" not in values()  # nothing plays
        commands.clear()
        assert spin_until(ros, lambda: len(commands) > 500, 30)  # lockstep goes on
        assert all(c.mode == ActuatorCommand.MODE_DISABLED and c.force == 0.0 for c in commands)
        # Back to the double-spring robot: its trajectory of the target (0.25 m) plays again.
        double = str(config_dir() / "double_spring.yaml")
        r = call(
            ros,
            ResetSimulation,
            "hopper_sim/reset",
            ResetSimulation.Request(apex_clearance=0.25, parameter_file=double),
        )
        assert r.success, r.message
        assert spin_until(ros, lambda: status[ctl].level == b"\x00", 10), status[ctl]
        assert values().get("clearance") == "0.250"
        # A file loaded by path sets the clearance parameter to the file's.
        r = call(
            ros,
            LoadTrajectory,
            "hopper_controller/load_trajectory",
            LoadTrajectory.Request(path=str(double_dir / "double_0.30.npz")),
        )
        assert r.success, r.message
        assert get_clearance(ros) == 0.3
        assert spin_until(ros, lambda: values().get("target_clearance") == "0.300", 5)
    finally:
        assert all(c in (0, -2) for c in g.stop())


def test_two_robots_diagnostics_are_told_apart(ros_env, ros, double_dir):
    """Each status named by the node's fully qualified name, the robot by its namespace; the
    lockstep simulator's stamp is simulated time, as every other stamp of its graph."""
    status = {}

    def on_diag(m):
        for st in m.status:
            status[st.name] = (st.hardware_id, m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec)

    ros.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 50)
    graphs = [Graph(ros_env, double_dir, ns) for ns in ("robot1", "robot2")]
    try:
        names = [
            f"{ns}/hopper_{n}"
            for ns in ("robot1", "robot2")
            for n in ("sim: simulator", "controller: controller")
        ]
        assert spin_until(ros, lambda: all(n in status for n in names), 90), sorted(status)
        assert status["robot1/hopper_sim: simulator"][0] == "robot1/hopper"
        assert status["robot2/hopper_controller: controller"][0] == "robot2/hopper"
        t_sim = status["robot1/hopper_sim: simulator"][1]
        assert 0.0 < t_sim < time.time() - 1e6, t_sim  # simulated seconds, not 1.8e9
    finally:
        for g in graphs:
            g.stop()

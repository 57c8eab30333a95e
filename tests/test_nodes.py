"""Single nodes over DDS: bad commands never reach the physics, the real-time watchdog zeroes
the force, out-of-range parameters are refused."""

import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rosutil import call, spin_until
from sensor_msgs.msg import JointState

from hopper_msgs.msg import ActuatorCommand, HopperParameters, HopState
from hopper_ros.node_util import qos_best_effort, qos_latched, stamp_to_float

ROOT = Path(__file__).resolve().parents[1]
SIM = ROOT / "install/hopper_sim/lib/hopper_sim/sim_node"
MONITOR = ROOT / "install/hopper_control/lib/hopper_control/monitor_node"
OPTIMIZE = ROOT / "install/hopper_planning/lib/hopper_planning/optimize"


def start(exe, env, *params):
    args = [str(exe)]
    if params:
        args += ["--ros-args", *[a for p in params for a in ("-p", p)]]
    return subprocess.Popen(args, env=env)


def stop(p):
    p.send_signal(2)
    try:
        return p.wait(10)
    except subprocess.TimeoutExpired:
        p.kill()
        return "killed"


def test_nan_inf_and_excess_commands_never_reach_the_physics(ros_env, ros):
    sim = start(SIM, ros_env, "mode:=lockstep", "min_subscribers:=0")
    try:
        truth, diag = [], {}
        ros.create_subscription(HopState, "ground_truth", truth.append, qos_best_effort(50))

        def on_diag(m):
            for st in m.status:
                if "simulator" in st.name:
                    diag.update({kv.key: kv.value for kv in st.values})

        ros.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
        pub = ros.create_publisher(ActuatorCommand, "actuator/command", qos_best_effort())
        assert spin_until(ros, lambda: truth)
        for force in (math.nan, math.inf, -math.inf, 1e6, -1e6, 100.0):
            last = truth[-1]
            cmd = ActuatorCommand(mode=ActuatorCommand.MODE_FORCE, force=force)
            cmd.header.stamp = last.header.stamp
            n = len(truth)
            t_last = stamp_to_float(last.header.stamp)
            for _ in range(50):  # best effort: resend until the simulator has stepped
                pub.publish(cmd)
                if spin_until(
                    ros,
                    lambda n=n, t_last=t_last: (
                        len(truth) > n and stamp_to_float(truth[-1].header.stamp) > t_last
                    ),
                    0.2,
                ):
                    break
            applied = truth[-1].actuator_force
            assert math.isfinite(applied)
            assert abs(applied) <= 450.0
            if not math.isfinite(force):
                assert applied == 0.0
            elif abs(force) > 450:
                assert applied == math.copysign(450.0, force)
            else:
                assert applied == force
        assert spin_until(ros, lambda: int(diag.get("cmd_rejected_nonfinite", 0)) >= 3, 5.0), diag
        assert int(diag["cmd_clamped_peak"]) >= 2
    finally:
        assert stop(sim) in (0, -2)


def test_realtime_watchdog_zeroes_the_force_when_commands_stop(ros_env, ros):
    sim = start(SIM, ros_env, "mode:=realtime", "watchdog_timeout:=0.02")
    try:
        truth = []
        ros.create_subscription(HopState, "ground_truth", truth.append, qos_best_effort(100))
        pub = ros.create_publisher(ActuatorCommand, "actuator/command", qos_best_effort())
        assert spin_until(ros, lambda: len(truth) > 10)
        t0 = time.monotonic()
        while time.monotonic() - t0 < 0.5:  # a controller commanding -20 N at about 1 kHz
            pub.publish(ActuatorCommand(mode=ActuatorCommand.MODE_FORCE, force=-20.0))
            rclpy.spin_once(ros, timeout_sec=0.001)
        assert any(s.actuator_force == -20.0 for s in truth[-100:])
        t_stop = time.monotonic()
        n = len(truth)
        assert spin_until(ros, lambda: len(truth) > n + 200, 5.0)
        zero_after = [i for i, s in enumerate(truth[n:]) if s.actuator_force == 0.0]
        assert zero_after, "force never went to zero"
        # 1 kHz samples: zeroed within the 20 ms watchdog plus scheduling slack on a loaded CI
        assert zero_after[0] <= 150, zero_after[0]
        assert all(s.actuator_force == 0.0 for s in truth[n + zero_after[0] :])
        assert time.monotonic() - t_stop < 5.0
    finally:
        assert stop(sim) in (0, -2)


def test_clock_convention_of_the_simulator_in_both_modes(ros_env, ros):
    """Lockstep: every stamp is simulated time and /clock carries it. Real time (the default,
    like the hardware bridge): every stamp is system time and there is no /clock."""
    from rosgraph_msgs.msg import Clock

    clock, states = [], []
    answer = ros.create_publisher(ActuatorCommand, "actuator/command", 10)

    def on_sample(m):  # a zero-force answer to each sample: lockstep steps on
        states.append(m)
        cmd = ActuatorCommand(mode=ActuatorCommand.MODE_FORCE, force=0.0)
        cmd.header.stamp = m.header.stamp
        answer.publish(cmd)

    ros.create_subscription(Clock, "/clock", clock.append, 100)
    ros.create_subscription(JointState, "joint_states", on_sample, qos_best_effort(100))
    sim = start(SIM, ros_env, "mode:=lockstep", "min_subscribers:=0", "clock_every:=4")
    try:
        assert spin_until(ros, lambda: len({stamp_to_float(c.clock) for c in clock}) > 3)
        last = stamp_to_float(states[-1].header.stamp)
        assert last < 100.0  # simulated time from 0
        ticks = sorted({round(stamp_to_float(c.clock), 6) for c in clock})
        samples = {round(stamp_to_float(m.header.stamp), 6) for m in states}
        # /clock carries the samples' time, every fourth (a tick may come before its sample)
        assert {t for t in ticks if t <= max(samples)} <= samples
        assert len(ticks) > 3 and np.allclose(np.diff(ticks), 4e-3), ticks
        assert {t for t in samples if round(t / 1e-3) % 4 == 0 and t <= ticks[-1]} <= set(ticks)
    finally:
        assert stop(sim) in (0, -2)
    clock.clear()
    states.clear()
    sim = start(SIM, ros_env)  # the default: real time
    try:
        assert spin_until(ros, lambda: len(states) > 100)
        lag = time.time() - stamp_to_float(states[-1].header.stamp)
        assert abs(lag) < 1.0, lag  # system time
        assert not clock and ros.count_publishers("/clock") == 0
        from hopper_msgs.srv import ResetSimulation

        before = stamp_to_float(states[-1].header.stamp)
        req = ResetSimulation.Request(apex_clearance=0.2, parameter_file="")
        assert call(ros, ResetSimulation, "hopper_sim/reset", req).success
        n = len(states)
        assert spin_until(ros, lambda: len(states) > n + 10)
        after = [stamp_to_float(m.header.stamp) for m in states[n:]]
        assert min(after) > before, (before, min(after))  # a reset never sends time back
    finally:
        assert stop(sim) in (0, -2)


def test_out_of_range_parameter_is_refused(ros_env, ros):
    mon = start(MONITOR, ros_env)
    try:
        cli = ros.create_client(SetParameters, "/hopper_monitor/set_parameters")
        assert cli.wait_for_service(timeout_sec=15.0)

        def set_target(v):
            req = SetParameters.Request(
                parameters=[
                    Parameter(
                        name="target_clearance",
                        value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=v),
                    )
                ]
            )
            fut = cli.call_async(req)
            rclpy.spin_until_future_complete(ros, fut, timeout_sec=10.0)
            return fut.result().results[0]

        bad = set_target(5.0)
        assert (not bad.successful and "target_clearance" in bad.reason) or "range" in bad.reason
        assert set_target(0.25).successful
    finally:
        assert stop(mon) in (0, -2)


PERTURB = "hopper_sim/perturb"
LOAD = "hopper_controller/load_trajectory"


def test_simulator_reset_and_perturb_services(ros_env, ros, tmp_path):
    from hopper_msgs.srv import Perturb, ResetSimulation

    sim = start(SIM, ros_env, "mode:=lockstep", "min_subscribers:=0", "min_truth_subscribers:=1")
    try:
        truth = []
        ros.create_subscription(HopState, "ground_truth", truth.append, qos_best_effort(50))
        r = call(
            ros,
            ResetSimulation,
            "hopper_sim/reset",
            ResetSimulation.Request(apex_clearance=0.2, parameter_file=""),
        )
        assert r.success, r.message
        assert spin_until(ros, lambda: truth and abs(truth[-1].foot_height - 0.2) < 1e-9)
        bad = call(
            ros,
            ResetSimulation,
            "hopper_sim/reset",
            ResetSimulation.Request(apex_clearance=5.0, parameter_file=""),
        )
        assert not bad.success and "apex_clearance" in bad.message
        bad = call(
            ros,
            ResetSimulation,
            "hopper_sim/reset",
            ResetSimulation.Request(apex_clearance=0.2, parameter_file="/nonexistent.yaml"),
        )
        assert not bad.success and "cannot read" in bad.message
        # Hostile parameter files: refused with the reason, the node lives on unchanged.
        from hopper_description.parameters import config_dir

        text = (config_dir() / "double_spring.yaml").read_text()
        hostile = {
            "big.yaml": text.replace("k_s: 7400.0", "k_s: " + "9" * 400).encode(),
            "bin.yaml": b"\xff\xfe\x00k_s: 1\n\x80",
            "keys.yaml": (text + "\n1: 2\n").encode(),
            "other.yaml": text.replace("k_s: 7400.0", "k_s: 7000.0").encode(),
        }
        for name, data in hostile.items():
            f = tmp_path / name
            f.write_bytes(data)
        for name in ("big.yaml", "bin.yaml", "keys.yaml"):
            req = ResetSimulation.Request(apex_clearance=0.2, parameter_file=str(tmp_path / name))
            bad = call(ros, ResetSimulation, "hopper_sim/reset", req)
            assert not bad.success and bad.message, (name, bad.message)
        params = []
        ros.create_subscription(HopperParameters, "robot_parameters", params.append, qos_latched())
        assert spin_until(ros, lambda: params)
        req = ResetSimulation.Request(
            apex_clearance=5.0, parameter_file=str(tmp_path / "other.yaml")
        )
        bad = call(ros, ResetSimulation, "hopper_sim/reset", req)  # refused: the parameters stay
        assert not bad.success and "apex_clearance" in bad.message
        spin_until(ros, lambda: False, timeout=0.5)
        assert all(abs(m.k_s - 7400.0) < 1e-9 for m in params), [m.k_s for m in params]
        ok = call(
            ros, Perturb, "hopper_sim/perturb", Perturb.Request(dq=[0.01, 0.0, 0.0], dqd=[0.0] * 3)
        )
        assert ok.success
        nan = call(
            ros,
            Perturb,
            "hopper_sim/perturb",
            Perturb.Request(dq=[math.nan, 0.0, 0.0], dqd=[0.0] * 3),
        )
        assert not nan.success
        fast = call(
            ros, Perturb, "hopper_sim/perturb", Perturb.Request(dq=[0.0] * 3, dqd=[1e3, 0.0, 0.0])
        )
        assert not fast.success and "dqd" in fast.message
        n = len(truth)
        assert spin_until(ros, lambda: len(truth) > n + 10)  # still running
    finally:
        assert stop(sim) in (0, -2)


def test_controller_load_trajectory_service_checks_the_file(ros_env, ros, tmp_path):
    from hopper_msgs.srv import LoadTrajectory

    ctl_exe = ROOT / "install/hopper_control/lib/hopper_control/controller_node"
    sim = start(SIM, ros_env, "mode:=lockstep", "min_subscribers:=5")  # publishes parameters only
    ctl = start(ctl_exe, ros_env, f"trajectory_dir:={tmp_path}")
    try:
        bad = tmp_path / "bad.npz"
        bad.write_bytes(b"nope")
        deadline = time.monotonic() + 60
        r = None
        while time.monotonic() < deadline:  # until the controller has its parameters
            r = call(ros, LoadTrajectory, LOAD, LoadTrajectory.Request(path=str(bad)))
            if "robot_parameters" not in r.message:
                break
            time.sleep(0.5)
        assert not r.success and "not a readable" in r.message, r.message
        # Its hashes match, its arrays are empty: refused at load, not at the next apex.
        made = subprocess.run(
            [OPTIMIZE, "--model", "double", "--clearance", "0.3", "--out", str(tmp_path / "t")],
            env=ros_env,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert made.returncode == 0, made.stderr
        d = dict(np.load(tmp_path / "t" / "double_0.30.npz", allow_pickle=False))
        for k in ("tau", "u", "y_ref", "yd_ref"):
            d[k] = np.zeros(0)
        from hopper_control.trajectory_file import content_hash

        d["content_hash"] = content_hash(d)  # as a faulty writer would: the arrays refuse it
        empty = tmp_path / "empty.npz"
        np.savez(empty, **d)
        r = call(ros, LoadTrajectory, LOAD, LoadTrajectory.Request(path=str(empty)))
        assert not r.success and "at least 2 samples" in r.message, r.message
        # The controller never optimizes: the file comes from the explicit command.
        assert not (tmp_path / "double_0.30.npz").exists()
        made = subprocess.run(
            [OPTIMIZE, "--model", "double", "--clearance", "0.3", "--out", str(tmp_path)],
            env=ros_env,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert made.returncode == 0, made.stderr
        good = tmp_path / "double_0.30.npz"
        r = call(ros, LoadTrajectory, LOAD, LoadTrajectory.Request(path=str(good)))
        assert r.success and r.model == "double" and r.clearance == 0.3 and r.cost > 0, r.message
    finally:
        stop(ctl)
        stop(sim)


def test_a_stalled_node_still_exits_after_sigint(ros_env):
    """A callback that never returns keeps the spin loop from seeing the stop flag; the
    shutdown guard ends the process anyway (FORCED_EXIT) instead of leaving it to a kill."""
    from hopper_ros.node_util import FORCED_EXIT, SHUTDOWN_GRACE

    code = (
        "import time, rclpy\n"
        "from hopper_ros.node_util import init_ros, make_executor, spin_until_shutdown\n"
        "init_ros(); n = rclpy.create_node('stalled')\n"
        "n.create_timer(0.05, lambda: (print('stuck', flush=True), time.sleep(600)))\n"
        "ex = make_executor(); ex.add_node(n); spin_until_shutdown(ex)\n"
    )
    p = subprocess.Popen(
        [sys.executable, "-c", code], env=ros_env, stdout=subprocess.PIPE, text=True
    )
    try:
        assert p.stdout.readline().strip() == "stuck"
        t0 = time.monotonic()
        p.send_signal(2)
        assert p.wait(SHUTDOWN_GRACE + 10) == FORCED_EXIT
        assert time.monotonic() - t0 >= SHUTDOWN_GRACE - 0.5
    finally:
        if p.poll() is None:
            p.kill()


_STALLED_TEARDOWN = """
import ctypes, rclpy
from rclpy.node import Node
from hopper_ros.node_util import run_nodes

hold_the_lock = ctypes.PyDLL(None).sleep  # libc sleep(3) without releasing the GIL


class Stuck(Node):
    def __init__(self):
        super().__init__("stuck")
        self.create_timer(0.05, lambda: print("up", flush=True))

    def leave_safe(self):
        if "{where}" == "leave_safe":
            hold_the_lock(600)
        print("safe", flush=True)

    def destroy_node(self):
        if "{where}" == "teardown":
            hold_the_lock(600)
        super().destroy_node()


run_nodes([Stuck])
"""


@pytest.mark.parametrize("where", ["teardown", "leave_safe"])
def test_a_stall_holding_the_interpreter_lock_still_ends_the_process(ros_env, where):
    """A stall in the middleware can hold the interpreter's lock, so no Python thread can end
    the process. Once the robot is left safe, the kernel's alarm ends it and the supervisor
    counts a forced exit; a stall before the safe state is sent ends it as a failure. Both
    print every thread's stack first."""
    from hopper_bringup.supervisor import Supervisor
    from hopper_ros.node_util import SHUTDOWN_GRACE, TEARDOWN_ALARM

    p = subprocess.Popen(
        [sys.executable, "-c", _STALLED_TEARDOWN.replace("{where}", where)],
        env=ros_env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert p.stdout.readline().strip() == "up"
        t0 = time.monotonic()
        p.send_signal(2)
        code = p.wait(SHUTDOWN_GRACE + 10)
        waited = time.monotonic() - t0
        out, err = p.stdout.read(), p.stderr.read()
    finally:
        if p.poll() is None:
            p.kill()
    assert "most recent call first" in err
    sup = Supervisor([], ros_env)
    sup.codes = {"robot": code}
    if where == "teardown":
        assert "safe" in out and code == TEARDOWN_ALARM, (code, err[-2000:])
        assert SHUTDOWN_GRACE <= waited <= SHUTDOWN_GRACE + 4
        assert sup.failed() == {} and sup.forced() == ["robot"]
    else:
        assert "safe" not in out and code == 1, (code, err[-2000:])
        assert sup.failed() == {"robot": 1}


def test_robot_yaml_and_node_files_load_through_params_file(ros_env, ros, tmp_path):
    """The shipped robot YAML is a ROS 2 parameter file: with --params-file the simulator takes
    its fields (here k_s changed), next to the node's own installed parameter file. Every
    package with a config/ folder installs files in it."""
    from rcl_interfaces.srv import GetParameters

    share = {p.parent.name: p for p in (ROOT / "install").glob("*/share/*/config")}
    assert share and all(any(d.glob("*.yaml")) for d in share.values()), share
    robot = tmp_path / "robot.yaml"
    text = (share["hopper_description"] / "double_spring.yaml").read_text()
    robot.write_text(
        text.replace("k_s: 7400.0", "k_s: 7000.0").replace("m_mover: 1.85", "m_mover: 1.9")
    )
    args = [str(SIM), "--ros-args", "--params-file", str(share["hopper_sim"] / "sim_node.yaml")]
    args += ["--params-file", str(robot), "-p", "mode:=lockstep", "-p", "min_subscribers:=0"]
    sim = subprocess.Popen(args, env=ros_env)
    try:
        params = []
        ros.create_subscription(HopperParameters, "robot_parameters", params.append, qos_latched())
        assert spin_until(ros, lambda: params)
        assert abs(params[-1].k_s - 7000.0) < 1e-9 and abs(params[-1].k_p - 8100.0) < 1e-9
        # robot_description: the URDF of that set, latched (a late subscriber gets it)
        import xml.etree.ElementTree as ET

        from std_msgs.msg import String

        urdf = []
        ros.create_subscription(String, "robot_description", urdf.append, qos_latched())
        assert spin_until(ros, lambda: urdf)
        mover = ET.fromstring(urdf[-1].data).find("link[@name='mover']/inertial/mass")
        assert float(mover.get("value")) == 1.9
        cli = ros.create_client(GetParameters, "/hopper_sim/get_parameters")
        assert cli.wait_for_service(timeout_sec=10.0)
        fut = cli.call_async(GetParameters.Request(names=["k_s", "mode", "initial_clearance"]))
        rclpy.spin_until_future_complete(ros, fut, timeout_sec=10.0)
        k_s, mode, h = fut.result().values
        assert (k_s.double_value, mode.string_value, h.double_value) == (7000.0, "lockstep", 0.3)
    finally:
        assert stop(sim) in (0, -2)
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace("k_s: 7400.0", "k_s: 1.0e9"))
    r = subprocess.run(
        [str(SIM), "--ros-args", "--params-file", str(bad)],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode != 0 and "k_s" in r.stdout + r.stderr, r.stdout + r.stderr

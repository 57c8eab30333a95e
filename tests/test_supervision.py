"""Nothing dies silently: a loop thread that dies (the simulator's control loop, the bridge's
receive loop) leaves the robot safe, says so at once (stderr, ERROR on /diagnostics), ends its
process with LOOP_DIED, and the bringup names the thread and the error; a sample the
middleware refuses to publish is counted and the loop goes on.

The faults are injected from outside the product (``helpers/faults/sitecustomize.py`` on the
children's PYTHONPATH): a control chain that raises, a publisher that raises RCLError."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import HELPERS

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
from bench_soak import children, role_of
from rosutil import spin_until
from test_graph import assert_ok, bringup, bringup_command
from test_hardware import hardware_backend

from hopper_ros.node_util import LOOP_DIED


@pytest.fixture(scope="module")
def traj_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("trajectories")


def with_fault(env: dict, fault: str) -> dict:
    env = dict(env, HOPPER_TEST_FAULT=fault)
    env["PYTHONPATH"] = os.pathsep.join([str(HELPERS / "faults"), env.get("PYTHONPATH", "")])
    return env


@pytest.mark.parametrize(
    "backend, thread, status",
    [
        ((), "control_loop", "hopper_sim: simulator"),
        (("hardware",), "receive_loop", "hopper_bridge: link"),
    ],
    ids=["simulator", "hardware"],
)
def test_a_dead_loop_thread_ends_its_process_safe_and_named(
    ros_env, traj_dir, tmp_path, backend, thread, status
):
    args = ["--mode", "realtime", "--hops", "30"]
    if backend:
        args += hardware_backend()
    # Late enough for the graph's discovery (a status sent before the bringup's subscription
    # is matched reaches no one; stderr and the exit code still say it).
    env = with_fault(ros_env, "chain_raises_after:6.0")
    s = bringup(env, traj_dir, tmp_path, *args, timeout=120)
    assert s["_returncode"] == 1 and not s["ok"]
    assert s["exit_codes"]["robot"] == LOOP_DIED, s["exit_codes"]
    # Within seconds of the death, not at the bringup's timeout (100 s here).
    assert s["wall_s"] < 25.0, s["wall_s"]
    why = f"thread '{thread}' died: RuntimeError: injected fault"
    assert why in s["_stderr"] and "robot left safe" in s["_stderr"]
    assert f"bringup: node(s) exited early: {{'robot': '{LOOP_DIED} (a loop" in s["_stderr"]
    assert s["loop_deaths"].get(status, "").startswith(why), s["loop_deaths"]
    d = s["diagnostics"][status]
    assert d["level"] == 2 and d["values"]["thread"] == thread
    if backend:  # the board: its current zeroed by the bridge's safe frames, then no command
        assert s["board"]["answered"] > 0 and s["exit_codes"]["board"] == 0


def test_a_refused_publish_is_counted_and_the_loop_goes_on(ros_env, traj_dir, tmp_path):
    # A recorder takes joint_states (a 1 kHz stream nobody takes is not published at all).
    env = with_fault(ros_env, "publish_refused:joint_states:3")
    args = ("--mode", "realtime", "--hops", "12", "--record", str(tmp_path / "bag"))
    s = bringup(env, traj_dir, tmp_path, *args, timeout=120)
    assert_ok(s)
    assert s["target"]["held"], s["target"]
    d = s["diagnostics"]["hopper_sim: simulator"]
    refused = int(d["values"]["publish_failures"])
    assert refused > 1000 and d["level"] == 1, d  # a third of ~5000 samples: WARN
    assert "samples refused by the middleware" in d["message"]
    assert "cannot publish data" in d["values"]["publish_last_failure"]


class Spec:
    """A lifecycle process of the supervisor's kind (role, node name, command)."""

    def __init__(self, role, node_name, cmd):
        self.role, self.node_name, self.lifecycle, self.cmd = role, node_name, True, cmd

    def command(self):
        return self.cmd


def test_the_bringup_waits_for_a_slow_robot_and_names_a_dead_one(ros_env, ros):
    """Readiness, not a fixed time: a robot process that joins the graph 12 s late (more than
    the old fixed 10 s wait) is configured and activated; one that died is named with its
    code, at once."""
    from hopper_bringup.supervisor import StartError, Supervisor

    slow = Spec(
        "robot",
        "slow_robot",
        [sys.executable, str(HELPERS / "slow_lifecycle_node.py"), "12", "slow_robot"],
    )
    sup = Supervisor([slow], ros_env, ros, log=lambda s: None)
    sup.start()
    try:
        t0 = time.monotonic()
        assert sup.activate(wait=0.0)
        assert time.monotonic() - t0 > 10.0
    finally:
        sup.stop()
    dead = Spec("robot", "dead_robot", [sys.executable, "-c", "raise SystemExit(3)"])
    sup = Supervisor([dead], ros_env, ros, log=lambda s: None)
    sup.start()
    t0 = time.monotonic()
    with pytest.raises(StartError, match="robot exited with code 3 before its service"):
        sup.activate()
    assert time.monotonic() - t0 < 5.0
    sup.stop()


def test_a_killed_control_loop_host_leaves_zero_current_within_20_ms(
    ros_env, ros, traj_dir, tmp_path
):
    """SIGKILL of the chained host (bridge, estimator and controller in one process) while the
    robot hops: nothing of it can send a safe frame; the board's own watchdog zeroes the
    current within 20 ms of the last command it applied."""
    from hopper_msgs.msg import HopEvent
    from hopper_ros.node_util import qos_events

    apexes = []
    ros.create_subscription(
        HopEvent,
        "hop_events",
        lambda m: m.event == HopEvent.APEX and apexes.append(m),
        qos_events(),
    )
    out = tmp_path / "summary.json"
    cmd = bringup_command(traj_dir, out, 100, "--hops", "100", *hardware_backend())
    p = subprocess.Popen(
        cmd, env=ros_env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )
    try:
        # Hop 3's apex: the robot hops under the board's current.
        assert spin_until(ros, lambda: len(apexes) >= 3 or p.poll() is not None, 90)
        hosts = [k for k in children(p.pid) if role_of(k) == "composed"]
        assert len(hosts) == 1, [(k, role_of(k)) for k in children(p.pid)]
        os.kill(hosts[0], signal.SIGKILL)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    s = json.loads(out.read_text())
    assert s["exit_codes"]["robot"] == -signal.SIGKILL, (s["exit_codes"], err[-2000:])
    board = s["board"]
    assert board["watchdog"] >= 1, board
    print(f"board watchdog: zero current {board['watchdog_gap_max_ms']} ms after the last command")
    assert 0 < board["watchdog_gap_max_ms"] <= 20.0, board


def test_a_stalled_graph_and_a_stalled_teardown_still_end_with_a_summary(
    ros_env, traj_dir, tmp_path
):
    """The graph goes quiet (no hop event ever reaches the bringup) and the bringup's own
    teardown would never return: it ends on its stall watch, writes its summary before it
    leaves the middleware, and exits within its teardown limit with the run's code."""
    from hopper_bringup.bringup import TEARDOWN_LIMIT

    env = with_fault(ros_env, "publish_refused:hop_events:1,teardown_stall:hopper_bringup")
    t0 = time.monotonic()
    s = bringup(
        env,
        traj_dir,
        tmp_path,
        "--mode",
        "realtime",
        "--hops",
        "5",
        "--stall-timeout",
        "6",
        timeout=120,
    )
    took = time.monotonic() - t0
    assert s["_returncode"] == 1 and not s["ok"] and s["stalled"], s["_stderr"][-2000:]
    assert "no hop event for 6 s while every process runs" in s["_stderr"]
    assert "leaving the middleware stalled" in s["_stderr"]
    assert took < 6 + TEARDOWN_LIMIT + 40, took  # start-up, the watch, the bounded teardown

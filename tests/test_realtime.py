"""Real time: the robot holds its hop when the loop runs against the clock (the control chain
in the robot interface's process, commands applied on a fixed schedule), and lockstep stays
deterministic whichever way the loop is wired."""

import os

import numpy as np
import pytest
from test_graph import assert_ok, bringup, true_apexes
from test_hardware import hardware_backend


@pytest.fixture(scope="module")
def traj_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("trajectories")


@pytest.mark.skipif(os.cpu_count() < 2, reason="real time needs two cores")
def test_real_time_hardware_backend_holds_every_apex_within_a_centimetre(
    ros_env, traj_dir, tmp_path
):
    """1 kHz against the board emulator on the same two cores, open loop: every true apex
    after hop 5 within 1 cm of 0.3 m, and (nearly) every period answered on schedule."""
    s = bringup(ros_env, traj_dir, tmp_path, "--hops", "20", *hardware_backend())
    assert_ok(s)
    assert s["loop"] == "chained" and s["actuation_periods"] >= 1
    true = [h for _, h in true_apexes(s, after=5) if h is not None]
    assert len(true) >= 14, s["hops"]
    assert np.max(np.abs(np.array(true) - 0.3)) < 0.01, true
    assert s["target"]["held"], s["target"]
    board = s["board"]
    unanswered = (board["cmd_late"] + board["cmd_missing"]) / board["periods"]
    assert unanswered < 0.05, board  # loose: a shared CI machine; the benchmark has the figure


def test_lockstep_is_deterministic_and_the_chain_equals_the_topic_loop(ros_env, traj_dir, tmp_path):
    """The same run twice over topics, and once with the chain in the simulator's process:
    the true apexes agree to 1e-5 m (the chain is the same computation without the DDS hop)."""
    runs = []
    for i, loop in enumerate(("topics", "topics", "chained")):
        d = tmp_path / str(i)
        d.mkdir()
        s = bringup(ros_env, traj_dir, d, "--hops", "8", "--loop", loop, "--no-evaluate")
        assert_ok(s)
        runs.append(dict(true_apexes(s)))
    hops = sorted(set(runs[0]) & set(runs[1]) & set(runs[2]) - {0})
    assert len(hops) >= 7
    a, b, c = (np.array([r[h] for h in hops]) for r in runs)
    assert np.max(np.abs(a - b)) < 1e-5, (a, b)
    assert np.max(np.abs(a - c)) < 1e-5, (a, c)


@pytest.mark.skipif(os.cpu_count() < 2, reason="real time needs two cores")
def test_real_time_simulator_holds_what_lockstep_holds(ros_env, traj_dir, tmp_path):
    d1, d2 = tmp_path / "lockstep", tmp_path / "realtime"
    d1.mkdir()
    d2.mkdir()
    lock = bringup(ros_env, traj_dir, d1, "--hops", "12", "--no-evaluate")
    rt = bringup(ros_env, traj_dir, d2, "--hops", "12", "--mode", "realtime")
    assert_ok(lock)
    assert_ok(rt)
    a = np.array([h for _, h in true_apexes(lock, after=5) if h is not None])
    b = np.array([h for _, h in true_apexes(rt, after=5) if h is not None])
    assert len(a) >= 6 and len(b) >= 6
    assert abs(a.mean() - b.mean()) < 0.002, (a, b)
    sim = rt["diagnostics"]["hopper_sim: simulator"]["values"]
    assert sim["loop"] == "chained" and int(sim["cmd_missing"]) == 0

"""Real time: the robot holds its hop when the loop runs against the clock (the control chain
in the robot interface's process, commands applied on a fixed schedule), and lockstep stays
deterministic whichever way the loop is wired."""

import math
import os
import sys
from pathlib import Path

import numpy as np
import pytest
from test_graph import assert_ok, bringup, true_apexes
from test_hardware import hardware_backend, skip_unless_the_machine_kept_time

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
from bench_realtime import PD_ON_Y
from stall_injector import Injected


@pytest.fixture(scope="module")
def traj_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("trajectories")


STALLED = 5  # periods of a hop without their command (held): enough to move an apex 1 cm


def unexplained_apex_errors(hops, target, tolerance, after):
    """The hops after ``after`` whose true apex is off ``target`` by ``tolerance`` or more
    without a cause the board counted: a hop is explained if the board held a stale command
    in ``STALLED`` or more of its periods (a stalled loop on a shared machine), or, after
    such a hop, while its apex error shrinks hop by hop (the open-loop robot recovering)."""
    bad, recovering, prev = [], False, math.inf
    for h in hops:
        z, n = h["apex_clearance_true_m"], h.get("unanswered_periods") or 0
        if z is None:
            continue
        err = abs(z - target)
        if n >= STALLED:
            recovering = True
        elif err >= tolerance and not (recovering and err < prev):
            if h["hop"] > after:
                bad.append((h["hop"], round(z, 4), n))
            recovering = False
        elif err < tolerance:
            recovering = False
        prev = err
    return bad


def test_apex_errors_are_explained_only_by_counted_stalls():
    rows = [
        (0.30, 0),
        (0.2998, 0),
        (0.25, 9),  # a stall: explained
        (0.26, 0),  # recovering
        (0.275, 1),
        (0.2995, 0),
        (0.28, 0),  # off 2 cm with nothing counted
        (0.285, 0),  # shrinking, but no stall started it
    ]
    hops = [
        {"hop": i + 1, "apex_clearance_true_m": z, "unanswered_periods": n}
        for i, (z, n) in enumerate(rows)
    ]
    assert unexplained_apex_errors(hops, 0.3, 0.01, 0) == [(7, 0.28, 0), (8, 0.285, 0)]
    hops[3]["apex_clearance_true_m"] = 0.24  # worse after the stall: not a recovery
    assert unexplained_apex_errors(hops, 0.3, 0.01, 0)[0] == (4, 0.24, 0)


@pytest.mark.skipif(os.cpu_count() < 2, reason="real time needs two cores")
def test_real_time_hardware_backend_holds_every_apex_within_a_centimetre(
    ros_env, traj_dir, tmp_path
):
    """1 kHz against the board emulator on the same two cores, open loop: every true apex
    after hop 5 within 1 cm of 0.3 m unless the board counted the stall that moved it (and
    then the robot recovers), and (nearly) every period answered on schedule."""
    s = bringup(ros_env, traj_dir, tmp_path, "--hops", "20", *hardware_backend())
    skip_unless_the_machine_kept_time(s["board"])
    assert_ok(s)
    assert s["loop"] == "chained" and s["actuation_periods"] >= 1
    true = [h for _, h in true_apexes(s, after=5) if h is not None]
    assert len(true) >= 14, s["hops"]
    assert all(h["unanswered_periods"] is not None for h in s["hops"][1:]), s["hops"]
    bad = unexplained_apex_errors(s["hops"], 0.3, 0.01, after=5)
    assert not bad, (bad, [(h["hop"], h["apex_clearance_true_m"]) for h in s["hops"]])
    # The estimator, in real time, sees each apex where it is (the bringup's own verdict on the
    # target uses these and knows no stall: it may rightly say "not held" after one).
    est = [
        abs(h["apex_clearance_est_m"] - h["apex_clearance_true_m"])
        for h in s["hops"][6:]
        if h["apex_clearance_true_m"] is not None
    ]
    assert max(est) < 0.002, est
    board = s["board"]
    unanswered = (board["cmd_late"] + board["cmd_missing"]) / board["periods"]
    assert unanswered < 0.05, board  # loose: a shared CI machine; the benchmark has the figure


@pytest.mark.skipif(os.cpu_count() < 2, reason="real time needs two cores")
def test_real_time_hardware_backend_rides_out_stalls_of_its_cpus(ros_env, traj_dir, tmp_path):
    """1 kHz against the board emulator, PD on y, while each CPU is taken away for 0.2-4 ms
    about every 12 ms (a sixth of its time), above every thread of the graph
    (``bench/stall_injector.py``, as an overloaded host deschedules a virtual CPU): the loop
    catches up after each stall instead of answering late for periods after it, so it keeps
    answering (under 5 % of the periods unanswered; 0.02-2.7 % seen), the apexes after hop 5
    stay at 0.3 m (median error under 5 mm) and no hop collapses.

    PD, not open loop: a stall longer than the actuation delay (3 periods) still loses that
    period's command, and the open-loop robot gives back each such loss at only |lambda| about
    0.77 a hop, so its apex under these stalls depends on how many of them are long (a mean
    6 mm low in docs/benchmarks.md, with runs 2.8 cm low): a bound on it would measure the
    draw of the stalls, not the loop. PD on y holds the height through them (0.5 mm low)."""
    with Injected(seed=1) as injected:
        if injected.refused:  # no right to SCHED_FIFO: it could not take a CPU from the loop
            pytest.skip(injected.refused)
        s = bringup(ros_env, traj_dir, tmp_path, "--hops", "30", *hardware_backend(), *PD_ON_Y)
    stalls = injected.figures
    assert all(c["stalls"] > 300 for c in stalls["cpus"]), stalls  # it did stall the CPUs
    # The stalls make the board itself late on about 3 % of its periods; twice that is the
    # machine (seen: 7-16 % on a slow moment, with a sixth of the periods unanswered whatever
    # the loop did: the graph and the stalls then ask for more than the two CPUs give).
    skip_unless_the_machine_kept_time(s["board"], limit=0.06)
    link = s["diagnostics"]["hopper_bridge: link"]["values"]
    # The machine's throughput, which the board's lateness does not show: the chain's wall
    # time per sample (read to command sent) is about 200 us on a quiet machine and 350-460 us
    # under these stalls; at over half the period (seen: 940 us, with 650 us and a twentieth
    # of the periods unanswered without stalls) the two CPUs cannot carry the graph and the
    # stalls, and the loop's catching up is not what the run measures.
    compute = float(link["compute_mean_us"])
    if compute > 500.0:
        pytest.skip(f"the machine is too slow: the chain took {compute:.0f} us per 1 ms sample")
    assert_ok(s)
    board = s["board"]
    unanswered = (board["cmd_late"] + board["cmd_missing"]) / board["periods"]
    assert unanswered < 0.05, board
    true = [h for _, h in true_apexes(s, after=5) if h is not None]
    assert len(true) >= 24, s["hops"]
    error = np.median(np.abs(np.array(true) - 0.3))
    assert error < 0.005 and min(true) > 0.2, (true, unanswered, board["late_periods"])
    assert int(link["samples_superseded"]) > 0, link  # it did fall behind, and caught up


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
def test_real_time_robot_whose_model_is_wrong_holds_the_height_asked_for(
    ros_env, traj_dir, tmp_path
):
    """1 kHz against the board emulator that simulates the robot as built (dampings ×1.5,
    k_s ×0.9) while the bridge's estimator and controller believe the model: over hops 15-30
    the median apex within 2 mm of 0.3 m and every apex within 2 mm unless the board counted
    the stall that moved it."""
    from hopper_description.parameters import config_dir

    built = str(config_dir() / "double_spring_as_built.yaml")
    s = bringup(ros_env, traj_dir, tmp_path, "--hops", "30", "--robot-params", built,
                *hardware_backend())  # fmt: skip
    skip_unless_the_machine_kept_time(s["board"])
    assert_ok(s)
    true = [h for hop, h in true_apexes(s, after=14) if hop <= 30 and h is not None]
    assert len(true) >= 14, s["hops"]
    assert abs(np.median(true) - 0.3) <= 2e-3, true
    bad = unexplained_apex_errors(s["hops"], 0.3, 0.002, after=14)
    assert not bad, (bad, [(h["hop"], h["apex_clearance_true_m"]) for h in s["hops"]])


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

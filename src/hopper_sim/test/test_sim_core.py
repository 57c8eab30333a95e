"""The simulator core behind the simulator node, without ROS."""

import math

import numpy as np
import pytest

from hopper_description.parameters import ParameterError, default_params
from hopper_sim.sim_core import SimConfig, SimulatorCore

P = default_params("double")


def core(**kw) -> SimulatorCore:
    return SimulatorCore(P, SimConfig(**kw))


def test_lockstep_steps_only_on_an_answer_to_the_current_sample():
    c = core()
    assert c.answers_current_sample(0.0)
    c.command(-5.0)
    c.step()
    assert c.t == pytest.approx(1e-3)
    assert not c.answers_current_sample(0.0)  # an old answer
    assert not c.answers_current_sample(3e-3)  # an answer to a sample not yet sent
    assert c.counters["stale"] == 2
    assert c.answers_current_sample(1e-3 + 1e-5)


def test_pipelined_lockstep_steps_when_the_command_of_the_period_is_known():
    c = core(actuation_delay_periods=2)
    c.start_pipeline()
    for _ in range(2):  # nothing can act on the first two periods: they step at once
        assert c.may_step()
        c.step()
    assert c.k == 2 and not c.may_step()  # period 2 waits for the answer to sample 0
    c.command_for(-5.0, True, 0)
    assert c.may_step()
    c.step()
    assert c.force == -5.0 and c.k == 3 and not c.may_step()
    # The answer to sample 1 never came; the one to sample 2 did: period 3 steps with the
    # previous command holding (counted), period 4 with the answer to sample 2.
    c.command_for(-7.0, True, 2)
    assert c.may_step()
    c.step()
    assert c.force == -5.0 and c.counters["cmd_missing"] == 1
    assert c.may_step()
    c.step()
    assert c.force == -7.0 and c.k == 5 and not c.may_step()
    c.pipelined_answer(-9.0, True, 2)  # the second answer to sample 2 (it was sent again)
    assert c.counters["stale"] == 1 and c.counters["cmd_late"] == 0 and not c.may_step()


def test_pipelined_lockstep_runs_the_hop_of_a_simulator_waiting_for_each_answer():
    """The order in which answers arrive does not change the run: the same commands acting
    over the same periods give the same states, bit for bit."""
    forces = [-3.0 * (k % 7) for k in range(40)]
    waiting, piped = core(actuation_delay_periods=2), core(actuation_delay_periods=2)
    piped.start_pipeline()
    for k in range(40):  # one answer per sample, given before the simulator moves on
        waiting.command_for(forces[k], True, k)
        waiting.step()
    answered = 0
    while piped.k < 40:
        while piped.may_step() and piped.k < 40:
            piped.step()
        piped.pipelined_answer(forces[answered], True, answered)
        answered += 1
    assert piped.k == waiting.k
    assert np.array_equal(piped.sim.x, waiting.sim.x)
    assert piped.counters["cmd_missing"] == waiting.counters["cmd_missing"]


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_nonfinite_commands_become_zero_force(bad):
    c = core()
    assert c.command(bad) == 0.0 and c.force == 0.0
    assert c.counters["cmd_rejected_nonfinite"] == 1


def test_excess_force_is_clamped_to_the_parameter_sets_peak():
    c = core()
    assert c.command(1e6) == P.f_peak
    assert c.command(-1e6) == -P.f_peak
    assert c.counters["cmd_clamped_peak"] == 2
    assert c.command(20.0, enabled=False) == 0.0 and c.counters["disabled"] == 1


def test_watchdog_zeroes_a_held_force():
    c = core(watchdog_timeout=0.02)
    c.command(-30.0)
    c.watchdog(0.01)
    assert c.force == -30.0
    c.watchdog(0.03)
    assert c.force == 0.0 and c.counters["watchdog_zeroed"] == 1


def test_requested_perturbation_acts_at_the_next_apex_only():
    c = core(clearance=0.3)
    with pytest.raises(ValueError, match="finite"):
        c.request_perturbation([math.nan, 0, 0], [0, 0, 0])
    with pytest.raises(ValueError, match=r"0\.1 m"):
        c.request_perturbation([0.2, 0, 0], [0, 0, 0])
    with pytest.raises(ValueError, match=r"dqd must be within \+-1\.0 m/s"):
        c.request_perturbation([0, 0, 0], [1e3, 0, 0])  # once sent the body 1.5 km up
    c.request_perturbation([0.01, 0, 0], [0, 0, 0])
    ref = core(clearance=0.3)  # the same run without the kick
    apexes = 0
    for _ in range(3000):  # a zero-force hop: fall, stance, rise to the apex
        for sim in (c, ref):
            sim.command(-5.0)  # hold the mover on its stop
        apexes += sum(e.kind == "apex" for e in c.step())
        ref.step()
        if apexes:
            break
        assert c.sim.x[0] == ref.sim.x[0]  # nothing before the apex
    assert apexes == 1 and c._pending_kick is None
    assert c.sim.x[0] - ref.sim.x[0] == pytest.approx(0.01, abs=1e-12)


def test_truth_is_consistent_with_the_model():
    c = core(clearance=0.25)
    tr = c.truth()
    assert tr.foot_height == pytest.approx(0.25)
    assert tr.domain == 1 and math.isnan(tr.time_since_touchdown)
    assert tr.energy == pytest.approx(c.model.energy(tr.x[:3], tr.x[3:]).total)
    pos, _vel = c.measure()
    assert np.abs(pos - tr.x[:3]).max() < 1e-3


def test_reset_rejects_an_apex_outside_its_range():
    c = core()
    with pytest.raises(ParameterError, match="outside"):
        c.load(P, 2.0)
    c.load(P, 0.1)
    assert c.truth().foot_height == pytest.approx(0.1) and c.k == 0


def test_real_time_command_acts_at_its_period_and_late_ones_are_counted():
    c = core(actuation_delay_periods=2)
    c.command_for(-20.0, True, sample=0)  # for the period starting at sample 2
    c.step()  # period 0: nothing scheduled, zero force
    assert c.force == 0.0
    c.step()  # period 1
    assert c.force == 0.0
    c.step()  # period 2: the command acts
    assert c.force == -20.0 and c.k == 3
    c.command_for(-30.0, True, sample=0)  # for period 2: already over
    assert c.counters["cmd_late"] == 1
    c.step()  # period 3: no answer came for it, the previous holds
    assert c.force == -20.0 and c.counters["cmd_missing"] == 1
    assert c.sample_index(c.t + 1e-6) == c.k


def test_a_refused_reset_changes_nothing():
    c = core(clearance=0.3)
    before = c.params
    other = before.replace(k_s=7000.0)
    for _ in range(50):
        c.step()
    t, x = c.t, c.sim.x.copy()
    for bad in (5.0, -0.1, float("nan")):
        with pytest.raises(ParameterError, match="apex_clearance"):
            c.load(other, bad)
    assert c.params is before and c.t == t and np.array_equal(c.sim.x, x)
    c.load(other, 0.2)  # an accepted one takes everything, the encoders too
    assert c.params is other and c.sensors.resolution[0] == other.enc_body_resolution


def test_a_kick_below_the_ground_keeps_the_foot_on_it():
    c = core(clearance=0.02)
    c.request_perturbation([-0.1, 0, 0], [0, 0, 0])
    for _ in range(2000):
        c.command(-5.0)
        if any(e.kind == "perturbation" for e in c.step()):
            break
    assert c.model.foot_height(c.sim.x[:3]) >= -1e-12


def test_memory_stays_flat_over_many_hops():
    """The simulator behind the node keeps the newest events only, and one cached table per
    step length: the same 1 ms period after an event is the same cache key."""
    c = core(clearance=0.3)
    seen = 0
    for k in range(6000):  # the peak force reversing each period: hundreds of events
        c.command(450.0 if k % 2 else -450.0)
        seen += len(c.step())
    assert seen > 150 and len(c.sim.events) <= 100, seen
    for flow in c.sim._flows.values():
        assert len(flow._chunks) <= 2 and len(flow._steps) <= 2, (
            flow._chunks.keys(),
            flow._steps.keys(),
        )


def test_a_reload_and_a_hold_keep_time_running():
    """Stamps never go back: a reset (new apex, new parameters) keeps the sample count, and a
    held robot (before the controller answers) advances time at the same state."""
    core = SimulatorCore(default_params("double"), SimConfig(clearance=0.3))
    for _ in range(50):
        core.command(0.0)
        core.step()
    t = core.t
    core.load(default_params("single"), 0.2)
    assert core.t == t and core.sim.t == pytest.approx(t)
    x = core.sim.x.copy()
    core.hold()
    core.hold()
    assert core.t == pytest.approx(t + 2 * core.cfg.period)
    assert np.array_equal(core.sim.x, x) and core.sim.t == pytest.approx(core.t)
    assert core.truth().foot_height == pytest.approx(0.2)


def test_hop_indices_keep_counting_across_kicks_and_reloads():
    """A kick at an apex or a reset is not a new run: the true hop index and the time since
    the last touchdown go on (they restarted at 0 after every kick)."""
    c = SimulatorCore(default_params("double"), SimConfig(clearance=0.3, perturb_every=2))
    hops, tau_after_kick = [], []
    for _ in range(3000):
        c.command(0.0)
        for e in c.step():
            if e.kind in ("touchdown", "perturbation"):
                hops.append((e.kind, e.hop))
            if e.kind == "perturbation":
                tau_after_kick.append(c.truth().time_since_touchdown)
    touchdowns = [h for k, h in hops if k == "touchdown"]
    assert touchdowns == list(range(1, len(touchdowns) + 1)) and len(touchdowns) >= 5
    assert all(h > 0 for k, h in hops if k == "perturbation")
    assert tau_after_kick and all(t > 0.1 for t in tau_after_kick)
    n = c.sim.hops
    c.load(default_params("double"), 0.3)
    assert c.sim.hops == n

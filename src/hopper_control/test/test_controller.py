"""The playback/PD controller core, without ROS: one call per period, the same for the
simulator and the hardware."""

import math

import numpy as np
import pytest

from hopper_control.controller import SAFE_STOP, ControllerConfig, PlaybackController, Source
from hopper_control.optimal_hop import OptimalHop, PhaseSolution
from hopper_control.trajectory_file import TrajectoryFile
from hopper_description.actuator import ActuatorLimits
from hopper_description.model import Domain
from hopper_description.parameters import default_params

P = default_params("double")
STANCE = 0.06  # [s] actuated stance of the synthetic profile
STEP = 2.5e-4


def trajectory(clearance=0.3, amplitude=100.0, hold=-50.0) -> TrajectoryFile:
    def ph(domain, actuated, duration):
        return PhaseSolution(domain, actuated, duration, np.zeros((2, 6)), np.zeros(2))

    phases = [
        ph(Domain.FLIGHT_LOCKED, False, 0.2),
        ph(Domain.STANCE_FREE, True, STANCE),
        ph(Domain.STANCE_LOCKED, False, 0.001),
        ph(Domain.FLIGHT_LOCKED, False, 0.2),
    ]
    hop = OptimalHop("double", "double_paper", clearance, P.hash, phases, 1.0)
    tau = np.arange(0.0, 0.261 + STEP / 2, STEP)
    u = np.where(tau < STANCE, amplitude * np.sin(np.pi * tau / STANCE), hold)
    y_ref = np.where(tau < STANCE, 0.02 * np.sin(np.pi * tau / STANCE), 0.0)
    yd_ref = np.gradient(y_ref, STEP)
    return TrajectoryFile(
        "double", "double_paper", P.hash, clearance, 1.0, amplitude, {}, STEP, tau, u, y_ref,
        yd_ref, 0.13, hold, np.zeros(6), hop,
    )  # fmt: skip


def ctl(**cfg) -> PlaybackController:
    return PlaybackController(
        trajectory(), ActuatorLimits(P, thermal=False), ControllerConfig(**cfg)
    )


def test_playback_is_the_profile_half_a_period_and_the_delay_ahead():
    c = ctl(period=1e-3, actuation_delay=2e-3)
    tr = c.traj
    for tau in (0.0, 0.01, 0.0305, 0.05):
        cmd = c.command(tau, 0.0, 0.0)
        assert cmd.source == Source.PLAYBACK and cmd.enabled
        assert cmd.force == pytest.approx(np.interp(tau + 2.5e-3, tr.tau, tr.u))
        assert cmd.feedback == 0.0


def test_before_the_first_touchdown_and_after_the_profile_the_mover_is_held():
    c = ctl()
    for tau in (math.nan, 10.0):
        cmd = c.command(tau, 0.0, 0.0)
        assert cmd.source == Source.HOLD and cmd.force == -50.0
    # The time reset: the same tau after any number of hops gives the same force.
    assert c.command(0.02, 0.0, 0.0).force == c.command(0.02, 0.0, 0.0).force


def test_pd_on_y_pushes_toward_the_reference():
    c = ctl(kp=1000.0, kd=60.0, period=0.0)
    tau = 0.03
    y_ref = float(np.interp(tau, c.traj.tau, c.traj.y_ref))
    low = c.command(tau, y_ref - 0.001, 0.0)  # mover above its reference: push it down
    assert low.source == Source.FEEDBACK
    yd_ref = float(np.interp(tau, c.traj.tau, c.traj.yd_ref))
    assert low.feedback == pytest.approx(1000.0 * 0.001 + 60.0 * yd_ref)
    # With a delay the error is taken where the mover will be when the command acts.
    d = ctl(kp=1000.0, kd=0.0, period=0.0, actuation_delay=0.002)
    moving = d.command(tau, y_ref, yd_ref + 0.5)  # on the reference, 1 mm beyond it in 2 ms
    assert moving.feedback == pytest.approx(-1000.0 * 0.5 * 0.002)
    # Tracking the reference exactly gets no feedback, with or without delay.
    assert d.command(tau, y_ref, yd_ref).feedback == pytest.approx(0.0, abs=1e-9)
    assert c.command(tau, y_ref, yd_ref).feedback == pytest.approx(0.0, abs=1e-9)
    assert low.force == pytest.approx(low.feedforward + low.feedback)


def test_lock_pulse_follows_the_actuated_stance():
    c = ctl(lock_pulse_force=80.0, lock_pulse_duration=0.01, period=0.0)
    assert c.actuated_end == pytest.approx(STANCE)
    assert c.command(STANCE + 0.005, 0.0, 0.0).force == -80.0
    assert c.command(STANCE + 0.005, 0.0, 0.0).source == Source.LOCK_PULSE
    assert c.command(STANCE + 0.02, 0.0, 0.0).source == Source.PLAYBACK


def test_saturation_is_the_parameter_sets_peak_force():
    limits = ActuatorLimits(P.replace(f_peak=60.0, f_continuous=20.0), thermal=False)
    c = PlaybackController(trajectory(amplitude=300.0), limits, ControllerConfig(period=0.0))
    assert c.command(STANCE / 2, 0.0, 0.0).force == 60.0
    c = ctl(kp=1e5, period=0.0)
    assert c.command(STANCE / 2, -1.0, 0.0).force == P.f_peak


def test_nan_state_gives_zero_force_from_the_safe_source():
    c = ctl()
    for y, yd in ((math.nan, 0.0), (0.0, math.inf)):
        cmd = c.command(0.01, y, yd)
        assert cmd.force == 0.0 and cmd.source == Source.SAFE


def test_safe_stop_once_when_the_state_stream_stops():
    c = ctl(state_timeout=0.05)
    assert c.check_timeout(100.0) is None  # nothing came yet: nothing to stop
    c.command(0.01, 0.0, 0.0, now=1.0)
    assert c.check_timeout(1.04) is None
    assert c.check_timeout(1.06) is SAFE_STOP and not SAFE_STOP.enabled
    assert c.check_timeout(1.07) is None and c.stopped
    c.command(0.01, 0.0, 0.0, now=2.0)  # states again: armed again
    assert not c.stopped


def test_zero_current_mode_needs_no_trajectory():
    c = PlaybackController(None, ActuatorLimits(P), ControllerConfig(zero_current=True))
    cmd = c.command(0.01, 0.0, 0.0)
    assert cmd.force == 0.0 and cmd.enabled and cmd.source == Source.MANUAL
    with pytest.raises(ValueError):
        PlaybackController(None, ActuatorLimits(P), ControllerConfig())


def test_a_new_target_plays_from_the_next_apex():
    c = ctl(period=0.0)
    c.switch_at_next_apex(trajectory(clearance=0.4, amplitude=200.0))
    assert c.traj.clearance == 0.3 and c.target_clearance == 0.4
    assert c.command(STANCE / 2, 0, 0).force == pytest.approx(100.0)
    c.on_apex()
    assert c.traj.clearance == 0.4
    assert c.command(STANCE / 2, 0, 0).force == pytest.approx(200.0)


def test_predicted_touchdown_splits_the_period_it_falls_in():
    c = ctl(period=1e-3, actuation_delay=2e-3)
    tau_old = 0.2  # late in the previous hop's flight: the hold
    # The touchdown is predicted 2.4 ms ahead: the command acts over [2, 3] ms from now. With
    # the mover locked before touchdown the hold is not needed there: the interval carries the
    # impulse of its 0.6 ms of stance (the new hop's profile at its middle, times 0.6).
    new = np.interp(0.3e-3, c.traj.tau, c.traj.u)
    assert c.locked_before_touchdown
    cmd = c.command(tau_old, 0.0, 0.0, time_to_touchdown=2.4e-3)
    assert cmd.force == pytest.approx(0.6 * new) and cmd.source == Source.PLAYBACK
    # With a free mover in flight the flight part keeps the old profile: 40 % hold, 60 % new.
    c.locked_before_touchdown = False
    cmd = c.command(tau_old, 0.0, 0.0, time_to_touchdown=2.4e-3)
    assert cmd.force == pytest.approx(0.4 * -50.0 + 0.6 * new)
    # Predicted before the acting interval: the whole interval is the new hop's.
    cmd = c.command(tau_old, 0.0, 0.0, time_to_touchdown=1.0e-3)
    assert cmd.force == pytest.approx(np.interp(1.5e-3, c.traj.tau, c.traj.u))
    # Predicted after it: the hold still.
    assert c.command(tau_old, 0.0, 0.0, time_to_touchdown=3.5e-3).force == -50.0
    assert c.command(tau_old, 0.0, 0.0, time_to_touchdown=math.nan).force == -50.0


def test_a_robot_standing_past_the_profile_restarts_it():
    """Stance long after the profile (the motor was off, the robot stands): the profile plays
    again from there, as at a touchdown; in flight the same tau only holds; a real touchdown
    (a small tau) counts from itself again."""
    c = ctl(period=1e-3, standing_restart=0.5)
    tr = c.traj
    assert c.command(384.0, 0.0, 0.0, stance=False).source == Source.HOLD  # held in the air
    first = c.command(384.0, 0.0, 0.0, stance=True)  # standing: the profile restarts
    assert first.source == Source.PLAYBACK
    assert first.force == pytest.approx(np.interp(0.5e-3, tr.tau, tr.u))
    mid = c.command(384.0 + 0.03, 0.0, 0.0, stance=True)
    assert mid.force == pytest.approx(np.interp(0.0305, tr.tau, tr.u))
    # Still standing after it and the wait: once more.
    again = c.command(384.0 + tr.duration + 0.6, 0.0, 0.0, stance=True)
    assert again.force == pytest.approx(first.force)
    # A touchdown: counted from itself.
    assert c.command(0.01, 0.0, 0.0, stance=True).force == pytest.approx(
        np.interp(0.0105, tr.tau, tr.u)
    )
    # Within the profile's end plus the wait nothing restarts.
    late = c.command(tr.duration + 0.2, 0.0, 0.0, stance=True)
    assert late.source == Source.HOLD


# -- the apex regulator ----------------------------------------------------------------------
def test_the_regulator_corrects_the_apex_error_in_energy_and_integrates_it():
    """Zero error keeps the scale; a low apex raises the next stance's scale by the gains'
    share of the error in units of the stance work; the integral keeps what it learnt."""
    from hopper_control.controller import regulate_apex

    per = 7.0  # [1/m]
    assert regulate_apex(0.0, 0.0, 0.7, 0.7, per, 0.5, 3.0) == (1.0, 0.0)
    s, i = regulate_apex(-0.01, 0.0, 0.7, 0.7, per, 0.5, 3.0)  # 1 cm low
    assert i == pytest.approx(0.7 * 0.07) and s == pytest.approx(1.0 + 1.4 * 0.07)
    s2, i2 = regulate_apex(0.0, i, 0.7, 0.7, per, 0.5, 3.0)  # on target: the integral stays
    assert i2 == i and s2 == pytest.approx(1.0 + i)
    s3, i3 = regulate_apex(math.nan, i, 0.7, 0.7, per, 0.5, 3.0)  # no apex measured
    assert (s3, i3) == (s2, i)


def test_the_regulator_stays_within_its_bounds_without_wind_up():
    from hopper_control.controller import regulate_apex

    s, i = 1.0, 0.0
    for _ in range(50):  # a robot that never reaches its target
        s, i = regulate_apex(-0.2, i, 0.7, 0.7, 7.0, 0.5, 1.6)
    assert s == 1.6 and i == pytest.approx(0.6)
    s, i = regulate_apex(0.0, i, 0.7, 0.7, 7.0, 0.5, 1.6)  # on target: leaves the bound at once
    assert s <= 1.6
    for _ in range(50):
        s, i = regulate_apex(0.5, i, 0.7, 0.7, 7.0, 0.5, 1.6)
    assert s == 0.5 and i == pytest.approx(-0.5)


def pushing() -> TrajectoryFile:
    """The synthetic hop with a mover that moves with the force (positive stance work)."""
    tr = trajectory()
    tr.y_ref = 0.01 * (1 - np.cos(np.pi * np.minimum(tr.tau, STANCE) / STANCE))
    tr.yd_ref = np.gradient(tr.y_ref, STEP)
    return tr


def regulated(tr=None, **cfg) -> PlaybackController:
    cc = ControllerConfig(period=0.0, apex_regulation=True, **cfg)
    return PlaybackController(tr or pushing(), ActuatorLimits(P, thermal=False), cc)


def test_the_scale_acts_on_the_stance_force_only_and_from_the_apex():
    c = regulated()
    base = c.command(STANCE / 2, 0, 0).force
    hold = c.command(0.2, 0, 0).force
    c.on_apex(0.29)  # 1 cm low
    assert c.scale > 1.0
    assert c.command(STANCE / 2, 0, 0).force == pytest.approx(c.scale * base)
    assert c.command(0.2, 0, 0).force == hold  # the flight's hold is not the stance's work
    # the stance's work on the profile sets the scale per metre: M g / W
    tr = c.traj
    m = tr.tau < c.stance_end
    assert c.stance_end == pytest.approx(STANCE + 0.001)  # the stance phases from touchdown
    work = float((tr.u[m] * tr.yd_ref[m]).sum() * tr.step)
    assert c.per_metre == pytest.approx((P.m_body + P.m_mover + P.m_foot) * P.g / work)
    off = PlaybackController(pushing(), ActuatorLimits(P, thermal=False), ControllerConfig())
    off.on_apex(0.29)
    assert off.scale == 1.0


def test_the_scale_keeps_the_stance_within_the_motors_peak_and_the_strokes_room():
    c = regulated()
    assert c.scale_max == pytest.approx(min(3.0, P.f_peak / 100.0))
    for _ in range(30):
        c.on_apex(0.0)  # no hop at all
    assert c.scale == c.scale_max
    assert abs(c.command(STANCE / 2, 0, 0).force) <= P.f_peak
    # a hop that takes the mover within stroke_room of the end of its travel: only lower
    tr = pushing()
    tr.y_ref = tr.y_ref * (P.y_stroke - 0.005) / tr.y_ref.max()
    near = regulated(tr)
    assert not near.regulable and c.regulable
    for h in (0.2, 0.4):
        near.on_apex(h)
        assert near.scale == 1.0  # played as it is


def test_a_switch_lifts_the_first_stance_toward_the_new_height_without_winding_up():
    """At a switch the new hop starts from the old one's apex: the proportional part acts on
    the error against the new target, and the integral part leaves the transient out."""
    c = regulated(switch_transient_hops=1)
    c.switch_at_next_apex(trajectory(clearance=0.4, amplitude=200.0))
    c.on_apex(0.3)  # on the old target, 10 cm below the new one
    assert c.traj.clearance == 0.4
    assert c.scale > 1.0 and c._integral == 0.0
    assert c.last_regulation.target_clearance == 0.4 and c.last_regulation.active
    c.on_apex(0.38)  # the transient's next apex: still the proportional part only
    assert c._integral == 0.0
    c.on_apex(0.39)  # then the integral learns again
    assert c._integral > 0.0


def test_the_compiled_law_agrees_with_its_python_source():
    cfg = dict(kp=1000.0, kd=60.0, period=1e-3, actuation_delay=1e-3, lock_pulse_force=20.0,
               lock_pulse_duration=0.004, standing_restart=0.02)  # fmt: skip
    limits = ActuatorLimits(P, thermal=False)
    fast = PlaybackController(trajectory(), limits, ControllerConfig(**cfg))
    slow = PlaybackController(trajectory(), limits, ControllerConfig(**cfg), compiled=False)
    rng = np.random.default_rng(4)
    sources = set()
    for k in range(3000):
        tau = math.nan if k < 5 else (k % 400) * 1e-3 - 0.01  # before, in and past the profile
        ttd = rng.uniform(-1e-3, 4e-3) if k % 7 == 0 else math.nan
        y, yd = rng.normal(0.01, 0.01), rng.normal(0.0, 0.3)
        stance = bool(k % 400 < 300)
        fast.scale = slow.scale = 1.0 + 0.1 * math.sin(k)
        a = fast.command(tau, y, yd, None, ttd, stance)
        b = slow.command(tau, y, yd, None, ttd, stance)
        assert a.source == b.source and fast._restart == slow._restart
        assert (a.force, a.feedforward, a.feedback) == pytest.approx(
            (b.force, b.feedforward, b.feedback), abs=1e-9
        )
        sources.add(a.source)
    assert {Source.FEEDBACK, Source.LOCK_PULSE, Source.HOLD} <= sources

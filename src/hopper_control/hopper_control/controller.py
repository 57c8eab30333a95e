"""Trajectory playback / PD controller of the hopper, ROS-free: one call per control period,
the same for the simulator and the hardware.

The force is the optimal profile against the time since the detected touchdown (time reset at
every touchdown), the hold force in flight after the profile, optional PD on y toward the
optimal y(t), an optional brief "lock" pulse after the actuated part (the paper's fix for the
bouncing mover-body impact), and saturation by the actuator limits of the parameter set. A NaN
anywhere gives zero force from the SAFE source. A target change takes effect at the next apex.
When no state came for ``state_timeout`` [s] the controller disables the motor once (a safe
stop); ``zero_current`` holds zero force throughout (drop tests).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from enum import IntEnum
from typing import NamedTuple

import numpy as np

from hopper_description.actuator import ActuatorLimits

from .trajectory_file import TrajectoryFile


class Source(IntEnum):
    """Where a command's force comes from; the values are ActuatorCommand.SOURCE_* (the
    message definition is the reference, a test checks that they agree)."""

    NONE = 0
    PLAYBACK = 1
    FEEDBACK = 2
    LOCK_PULSE = 3
    HOLD = 4
    SAFE = 5
    MANUAL = 6


@dataclass
class Command:
    force: float  # [N]
    feedforward: float  # [N]
    feedback: float  # [N]
    source: Source
    enabled: bool = True  # False: driver disabled (zero current)


@dataclass
class Regulation:
    """What the apex regulator did at an apex (:meth:`PlaybackController.on_apex`)."""

    apex_clearance: float  # [m] measured
    target_clearance: float  # [m] of the hop that made the apex
    integral_before: float  # the integral part before the apex (dimensionless)
    integral: float  # after it
    scale: float  # of the next stance's force (dimensionless)
    active: bool  # False: the stance plays unscaled


SAFE_STOP = Command(0.0, 0.0, 0.0, Source.SAFE, enabled=False)
# The answer to a sample when nothing may play (no trajectory for this robot): zero force,
# driver disabled, and an answer (a lockstep simulator steps on it; a safe stop it would not).
DISABLED = Command(0.0, 0.0, 0.0, Source.NONE, enabled=False)


@dataclass
class ControllerConfig:
    kp: float = 0.0  # [N/m] PD on y
    kd: float = 0.0  # [N s/m]
    lock_pulse_force: float = 0.0  # [N] magnitude of the pull after the actuated part
    lock_pulse_duration: float = 0.0  # [s]
    # The command is held for one period (zero-order hold): evaluating the profile half a
    # period ahead makes the held value the period's mean force (without it a 1 kHz playback
    # loses about 1 cm of a 0.3 m hop).
    period: float = 1e-3  # [s]
    # The robot interface applies the answer to a sample this long after it (a fixed number
    # of periods): the profile is evaluated that much ahead too. About 2 cm of a 0.3 m hop are
    # lost per millisecond of uncompensated delay.
    actuation_delay: float = 0.0  # [s]
    state_timeout: float = 0.05  # [s] no state for this long (wall time): safe stop
    # In stance this long after the profile ended, the robot stands (the motor was off, or a
    # user set it down): the profile restarts there, as at a touchdown. From rest the
    # double-spring robot climbs back to its cycle (0.3 m: within 1 cm in about 20 hops).
    standing_restart: float = 0.5  # [s]
    zero_current: bool = False  # hold zero force (drop tests)
    # Apex regulation: at each apex the stance force of the next hop is scaled by a factor that
    # corrects the apex error (:func:`regulate_apex`); off, the stance is the pure playback.
    apex_regulation: bool = False
    apex_gain: float = 1.0  # proportional: fraction of the apex error corrected per hop
    apex_integral_gain: float = 0.7  # integral: fraction of the error added per hop
    scale_min: float = 0.5  # bounds of the stance force's scale (dimensionless); the upper
    scale_max: float = 3.0  # one also keeps the stance's peak within the motor's peak force
    # After a switch to another hop its first apexes are its transient from the old apex: the
    # integral part leaves them out (integrated, a transient winds it up into an overshoot).
    switch_transient_hops: int = 1
    # A hop whose mover comes this close [m] to the lower end of its travel leaves no room to
    # regulate: the stance is played as it is (a stronger stance drives the mover into the
    # end of its travel, and the plastic impact loses the hop; a weaker one changes the
    # mover's flight, which the PD tracks, enough to lose some robots' hops).
    stroke_room: float = 0.01


class PlaybackController:
    """``limits``: the robot's actuator limits (peak clamp, NaN rejection); the thermal part
    stays with the actuator, which knows the winding's state."""

    def __init__(
        self,
        trajectory: TrajectoryFile | None,
        limits: ActuatorLimits,
        config: ControllerConfig | None = None,
        compiled: bool = True,
    ):
        """``compiled``: the law of a period compiled (numba); False runs its source in
        Python."""
        self.cfg = config or ControllerConfig()
        self._law = compiled_law() if compiled else period_command
        if trajectory is None and not self.cfg.zero_current:
            raise ValueError("a trajectory is needed unless the controller holds zero current")
        self.traj = trajectory
        self.limits = limits
        self._pending: TrajectoryFile | None = None
        self._last_state: float | None = None  # wall time of the newest state [s]
        self._restart = 0.0  # [s] time since touchdown at which the profile restarted
        self.stopped = False  # a safe stop is in force (until the next state)
        self.scale = 1.0  # the apex regulator's factor on the stance force
        self._integral = 0.0  # its integral part (scale - 1 at zero error)
        self.last_regulation: Regulation | None = None
        self._settling = 0  # apexes left of a new hop's transient
        self._set_actuated_end()

    def _set_actuated_end(self):
        """Time since touchdown where the actuated stance part of the profile ends, and
        whether the mover is locked in the flight before touchdown."""
        if self.traj is None:
            self.actuated_end = self.stance_end = 0.0
            self.locked_before_touchdown = False
            self.per_metre, self.scale_max, self.regulable = 0.0, 1.0, False
            return
        hop = self.traj.hop
        k = hop.touchdown_phase
        self.locked_before_touchdown = hop.phases[k - 1].domain.locked
        t = 0.0
        for p in hop.phases[k:]:
            if not p.actuated:
                break
            t += p.duration
            if not p.domain.stance:
                break
        self.actuated_end = t
        self.stance_end = sum(p.duration for p in hop.phases[k:][: _stance_count(hop.phases[k:])])
        self.per_metre = scale_per_metre(self.traj, self.stance_end, self.limits.params)
        # the largest scale the motor can play: the stance's peak force at the peak limit
        peak = float(abs(self.traj.u[self.traj.tau < self.stance_end]).max(initial=0.0))
        self.scale_max = min(self.cfg.scale_max, self.limits.f_peak / peak if peak else 1.0)
        room = self.limits.params.y_stroke - float(self.traj.y_ref.max())  # [m]
        self.regulable = room >= self.cfg.stroke_room and self.per_metre > 0.0

    def switch_at_next_apex(self, trajectory: TrajectoryFile):
        self._pending = trajectory

    def on_apex(self, clearance: float = math.nan):
        """At an apex of foot ``clearance`` [m] (NaN: not known): a pending trajectory takes
        over, then the regulator sets the scale of the next stance from the apex error.

        At a switch the error is taken against the new target (the new hop starts from the
        old one's apex: the proportional part lifts or lowers its first stance toward the
        new height), and the integral part leaves out the switch apex and the next
        ``switch_transient_hops`` (they are the new hop's transient, not the robot's model
        error; integrated, they wind it up into an overshoot). A hop planned for another set
        of parameters (re-planned for the identified robot) starts with no integral: what it
        had learnt was the old model's error."""
        c = self.cfg
        before = self._integral
        if self._pending is not None:
            if self._pending.parameter_hash != self.traj.parameter_hash:
                before = self._integral = 0.0  # a hop planned for another (identified) model
            self.traj, self._pending = self._pending, None
            self._set_actuated_end()
            self._settling = c.switch_transient_hops + 1
        target = self.traj.clearance if self.traj is not None else math.nan
        active = bool(c.apex_regulation and self.regulable)
        if active:
            ki = c.apex_integral_gain if self._settling <= 0 else 0.0
            self._settling -= 1
            self.scale, self._integral = regulate_apex(
                clearance - target, self._integral, c.apex_gain, ki, self.per_metre,
                c.scale_min, self.scale_max,
            )  # fmt: skip
        else:
            self.scale, self._integral = 1.0, 0.0
        self.last_regulation = Regulation(
            clearance, target, before, self._integral, self.scale, active
        )

    @property
    def target_clearance(self) -> float:
        return (self._pending or self.traj).clearance

    def command(
        self,
        tau: float,
        y: float,
        yd: float,
        now: float | None = None,
        time_to_touchdown: float = math.nan,
        stance: bool = False,
    ) -> Command:
        """Command for the period it will act in; ``tau`` is the time since the detected
        touchdown [s] (NaN before the first), ``y``/``yd`` the estimated parallel-spring state
        [m, m/s], ``now`` the wall time [s] of the state (for the safe-stop timeout),
        ``time_to_touchdown`` the estimator's prediction in flight [s], ``stance`` whether the
        estimated domain is a stance domain (a robot standing past the profile restarts it).

        The command acts over [actuation_delay, actuation_delay + period] from the sample; its
        value is the profile at the middle of that interval (the held value is then the
        interval's mean). When the predicted touchdown falls in or before that interval, the
        profile restarts there. If the mover is locked in the flight before touchdown, the
        interval carries the impulse of its stance part: the new hop's force at the middle of
        that part, times the part's share of the interval. A locked mover's force only changes
        the hardstop force, so the flight part needs no hold; a hold left on into the stance
        keeps the mover locked (about 0.5 mm of a 0.3 m hop, by an amount that depends on where
        the touchdown falls in the period), and the full stance force unlocks the mover early
        in flight. With a free mover the flight part keeps the old profile and the stance part
        gets the new hop's, weighted by their lengths.
        """
        if now is not None:
            self._last_state, self.stopped = now, False
        if self.cfg.zero_current:
            return Command(0.0, 0.0, 0.0, Source.MANUAL)
        c = self.cfg
        ff, fb, source, self._restart = self._law(
            tau, stance, self._restart, c.standing_restart, y, yd, time_to_touchdown,
            c.actuation_delay, c.period, self.locked_before_touchdown, self._profile,
        )  # fmt: skip
        return Command(self._sat(ff + fb), ff, fb, source)

    @property
    def _profile(self) -> Profile:
        """What the law plays now (the regulator's scale of this hop included)."""
        tr, c = self.traj, self.cfg
        return Profile(
            tr.step, tr.u, tr.y_ref, tr.yd_ref, tr.duration, tr.hold_force,
            self.actuated_end, c.kp, c.kd, c.lock_pulse_force, c.lock_pulse_duration,
            self.stance_end, self.scale,
        )  # fmt: skip

    def check_timeout(self, now: float) -> Command | None:
        """The safe stop, once, when no state came for ``state_timeout`` [s] of wall time."""
        if self._last_state is None or self.stopped:
            return None
        if now - self._last_state > self.cfg.state_timeout:
            self.stopped = True
            return SAFE_STOP
        return None

    def _sat(self, f: float) -> float:
        return self.limits.limited(f)


def _stance_count(phases) -> int:
    """How many phases from the first are stance phases in a row."""
    n = 0
    while n < len(phases) and phases[n].domain.stance:
        n += 1
    return n


def scale_per_metre(traj: TrajectoryFile, stance_end: float, params) -> float:
    """[1/m] The change of the stance force's scale that raises the next apex by a metre, to
    first order in energy: the scaled stance adds its motor work W = ∫ u ẏ dτ (over the stance,
    on the optimal hop) times the change, and a metre of apex is the robot's weight M g times
    a metre. NaN-free: 0 when the stance does no positive work (nothing to scale)."""
    m = traj.tau < stance_end
    work = float((traj.u[m] * traj.yd_ref[m]).sum() * traj.step)  # [J]
    weight = params.m_total * params.g  # [N]
    return weight / work if work > 0.0 else 0.0


def _interp(tau: float, step: float, values) -> float:
    """Linear interpolation on the profile's uniform grid (``np.interp`` without its call
    overhead: one period of the control loop calls it up to three times)."""
    f = tau / step
    i = int(f)
    if i < 0:
        return float(values[0])
    if i >= len(values) - 1:
        return float(values[len(values) - 1])
    w = f - i
    return float(values[i] * (1.0 - w) + values[i + 1] * w)


# The law itself, as plain functions of numbers and arrays: the controller above calls them, and
# a study compiles the same functions into its batch loop (one copy of the law).


class Profile(NamedTuple):
    """What the law plays and how (numba compiles it as a struct): the trajectory's force and
    references on their grid, the hold, the feedback gains, the lock pulse and the apex
    regulator's scale of the stance."""

    step: float  # [s] grid of u, y_ref, yd_ref (from the touchdown)
    u: np.ndarray  # [N] optimal force
    y_ref: np.ndarray  # [m] optimal parallel-spring deflection
    yd_ref: np.ndarray  # [m/s] its rate
    duration: float  # [s] of the profile
    hold: float  # [N] the pull that holds the mover before the first touchdown
    actuated_end: float  # [s] end of the actuated part
    kp: float  # [N/m] PD on y
    kd: float  # [N s/m]
    lock_force: float  # [N] lock pulse after the actuated part (0: none)
    lock_duration: float  # [s]
    stance_end: float  # [s] end of the stance the regulator scales
    scale: float  # the apex regulator's scale of that stance


def regulate_apex(error, integral, gain, integral_gain, per_metre, scale_min, scale_max):
    """``(scale, integral)``: the apex regulator's force scale for the next stance, after an
    apex ``error`` [m] above its target. ``per_metre`` [1/m] is the change of the scale that
    raises the apex by a metre (:func:`scale_per_metre`), ``gain`` and ``integral_gain`` the
    fractions of the error that the proportional and the integral part correct per hop
    (dimensionless). The scale stays in [scale_min, scale_max], and so does one plus the
    integral (no wind-up; a large error the proportional part saturates on leaves the
    integral as it is). A NaN error leaves both unchanged."""
    if not math.isfinite(error):
        return min(max(1.0 + integral, scale_min), scale_max), integral
    x = -error * per_metre
    integral = min(max(integral + integral_gain * x, scale_min - 1.0), scale_max - 1.0)
    scale = min(max(1.0 + gain * x + integral, scale_min), scale_max)
    return scale, integral


def since_restart(tau, stance, restart, duration, standing_restart):
    """``(tau, restart)``: ``tau`` [s] counted from the latest restart of a standing robot (a
    new touchdown, a smaller ``tau``, ends the restart); in stance ``standing_restart`` [s]
    past the profile's ``duration`` the profile restarts."""
    if not math.isfinite(tau) or tau < restart:
        return tau, 0.0
    if stance and tau - restart > duration + standing_restart:
        restart = tau
    return tau - restart, restart


def period_command(
    tau, stance, restart, standing_restart, y, yd, time_to_touchdown, delay, period,
    locked_before_touchdown, prof: Profile,
):  # fmt: skip
    """``(feedforward, feedback, source, restart)``: one period of the law
    (:meth:`PlaybackController.command`), :func:`since_restart` then
    :func:`playback_command`."""
    tau, restart = since_restart(tau, stance, restart, prof.duration, standing_restart)
    ff, fb, source = playback_command(
        tau, y, yd, time_to_touchdown, delay, period, locked_before_touchdown, prof
    )
    return ff, fb, source, restart


@functools.cache
def compiled_law():
    """:func:`period_command` compiled (numba, cached beside this file), from its source."""
    from .compiled import compiled

    profile = compiled(profile_command, _interp=compiled(_interp))
    return compiled(
        period_command, cache=True, since_restart=compiled(since_restart),
        playback_command=compiled(playback_command, profile_command=profile),
    )  # fmt: skip


def playback_command(tau, y, yd, time_to_touchdown, delay, period, locked_before_touchdown, prof):
    """``(feedforward, feedback, source)`` [N, N, Source] for the period the command acts in
    (:meth:`PlaybackController.command`): the acting interval [delay, delay + period] from the
    sample, its middle on the profile; when the predicted touchdown falls in or before it,
    the profile restarts there (the locked-flight and free-flight splits of the docstring
    there). Saturation is the caller's."""
    if not (math.isfinite(y) and math.isfinite(yd)):
        return 0.0, 0.0, Source.SAFE
    ahead = delay + 0.5 * period  # the acting interval's middle
    start = delay - time_to_touchdown  # since the predicted touchdown
    if start + period > 0.0:  # (False for NaN)
        if start >= 0.0:
            return profile_command(start + 0.5 * period, y, yd, ahead, prof)
        flight = -start  # [s] of the interval before the touchdown
        ff_new, fb_new, src_new = profile_command(0.5 * (period - flight), y, yd, ahead, prof)
        if locked_before_touchdown:
            return (1.0 - flight / period) * ff_new, fb_new, src_new
        ff_old, _fb, _src = profile_command(tau + delay + 0.5 * flight, y, yd, ahead, prof)
        w = flight / period
        return w * ff_old + (1.0 - w) * ff_new, 0.0, Source.PLAYBACK
    return profile_command(tau + ahead, y, yd, ahead, prof)


def profile_command(tau, y, yd, ahead, prof: Profile):
    """``(feedforward, feedback, source)`` of the profile at ``tau`` [s] since touchdown (the
    hold outside the profile); ``ahead`` [s] separates the sample from ``tau``. PD acts on the
    tracking error at the sample extrapolated ``ahead`` (first order): a delayed loop's
    feedback then acts on the error it will meet, and a loop that tracks exactly gets no
    feedback (comparing the sampled velocity with the reference ``ahead`` of it would leave a
    bias of the reference's acceleration times ``ahead``, which moved the single-spring hop's
    apex by centimetres)."""
    step, u, hold, kp, kd = prof.step, prof.u, prof.hold, prof.kp, prof.kd
    if not math.isfinite(tau):  # before the first touchdown: hold the mover (or nothing)
        return hold, 0.0, (Source.HOLD if hold else Source.NONE)
    if tau > prof.duration:  # a late touchdown: the profile's last force holds
        ff = float(u[len(u) - 1])
        return ff, 0.0, (Source.HOLD if ff else Source.NONE)
    ff = _interp(tau, step, u)
    if tau < prof.stance_end:  # the apex regulator's correction of this stance
        ff *= prof.scale
    source = Source.PLAYBACK
    if prof.lock_force and prof.actuated_end <= tau < prof.actuated_end + prof.lock_duration:
        ff = -abs(prof.lock_force)
        source = Source.LOCK_PULSE
    fb = 0.0
    if (kp or kd) and source == Source.PLAYBACK:
        e = _interp(tau - ahead, step, prof.y_ref) - y
        ed = _interp(tau - ahead, step, prof.yd_ref) - yd
        fb = kp * (e + ed * ahead) + kd * ed
        source = Source.FEEDBACK
    if not math.isfinite(ff + fb):
        source = Source.SAFE
    return ff, fb, source

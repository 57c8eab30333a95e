"""Trajectory playback / PD controller of the hopper, ROS-free: one call per control period,
the same for the simulator and the hardware.

The force is the optimal profile against the time since the detected touchdown (time reset at
every touchdown), the hold force in flight after the profile, optional PD on y toward the
optimal y(t), an optional brief "lock" pulse after the actuated part (the paper's fix for the
bouncing mover-body impact), and saturation to the force limit. A NaN anywhere gives zero force
from the SAFE source. A target change takes effect at the next apex.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .trajectory_file import TrajectoryFile

SOURCE_NONE, SOURCE_PLAYBACK, SOURCE_FEEDBACK, SOURCE_LOCK_PULSE, SOURCE_HOLD, SOURCE_SAFE = range(
    6
)


@dataclass
class Command:
    force: float  # [N]
    feedforward: float
    feedback: float
    source: int  # SOURCE_* (equal to ActuatorCommand.SOURCE_*)


@dataclass
class ControllerConfig:
    kp: float = 0.0  # [N/m] PD on y
    kd: float = 0.0  # [N s/m]
    f_limit: float = 450.0  # [N] saturation
    lock_pulse_force: float = 0.0  # [N] magnitude of the pull after the actuated part
    lock_pulse_duration: float = 0.0  # [s]
    # The command is held for one period (zero-order hold): evaluating the profile half a
    # period ahead makes the held value the period's mean force (without it a 1 kHz playback
    # loses about 1 cm of a 0.3 m hop).
    period: float = 1e-3  # [s]
    # In real time the command for a sample acts some periods later (transport, the board's
    # next tick): the profile is evaluated that much ahead too. About 2 cm of a 0.3 m hop are
    # lost per millisecond of uncompensated delay.
    actuation_delay: float = 0.0  # [s]


class PlaybackController:
    def __init__(self, trajectory: TrajectoryFile, config: ControllerConfig | None = None):
        self.cfg = config or ControllerConfig()
        self.traj = trajectory
        self._pending: TrajectoryFile | None = None
        self._set_actuated_end()

    def _set_actuated_end(self):
        """Time since touchdown where the actuated stance part of the profile ends."""
        hop = self.traj.hop
        k = hop.touchdown_phase
        t = 0.0
        for p in hop.phases[k:]:
            if not p.actuated:
                break
            t += p.duration
            if not p.domain.stance:
                break
        self.actuated_end = t

    def switch_at_next_apex(self, trajectory: TrajectoryFile):
        self._pending = trajectory

    def on_apex(self):
        if self._pending is not None:
            self.traj, self._pending = self._pending, None
            self._set_actuated_end()

    @property
    def target_clearance(self) -> float:
        return (self._pending or self.traj).clearance

    def command(self, tau: float, y: float, yd: float, in_stance_or_after_td: bool = True):
        """Force for the current period; ``tau`` is the time since the detected touchdown (NaN
        before the first), ``y``/``yd`` the estimated parallel-spring state."""
        tr, c = self.traj, self.cfg
        tau = tau + c.actuation_delay + 0.5 * c.period
        if not all(math.isfinite(v) for v in (y, yd)):
            return Command(0.0, 0.0, 0.0, SOURCE_SAFE)
        if not math.isfinite(tau) or tau > tr.duration:
            # Before the first touchdown or after the profile: hold the mover (or nothing).
            hold = tr.hold_force
            return Command(self._sat(hold), hold, 0.0, SOURCE_HOLD if hold else SOURCE_NONE)
        ff = float(np.interp(tau, tr.tau, tr.u))
        source = SOURCE_PLAYBACK
        if c.lock_pulse_force and self.actuated_end <= tau < self.actuated_end + (
            c.lock_pulse_duration
        ):
            ff = -abs(c.lock_pulse_force)
            source = SOURCE_LOCK_PULSE
        fb = 0.0
        if (c.kp or c.kd) and source == SOURCE_PLAYBACK:
            y_ref = float(np.interp(tau, tr.tau, tr.y_ref))
            yd_ref = float(np.interp(tau, tr.tau, tr.yd_ref))
            fb = c.kp * (y_ref - y) + c.kd * (yd_ref - yd)
            source = SOURCE_FEEDBACK
        return Command(self._sat(ff + fb), ff, fb, source)

    def _sat(self, f: float) -> float:
        if not math.isfinite(f):
            return 0.0
        return float(min(max(f, -self.cfg.f_limit), self.cfg.f_limit))

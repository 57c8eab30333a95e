"""The actuator limits: the one piece between any controller and any motor (ROS-free).

Every force that reaches the physics, simulated or real, passes :meth:`ActuatorLimits.apply`:

* a force that is NaN or infinite becomes zero (and is counted);
* a force beyond the peak force ``f_peak`` [N] is clamped to it;
* an I^2 t model of the winding (:class:`ThermalModel`) derates the limit from ``f_peak``
  toward the continuous force ``f_continuous`` as the winding heats, so that holding any force
  keeps the winding at or below its continuous rating.

The limits come from the parameter set; nothing here is hard-coded.
"""

from __future__ import annotations

import math

from .parameters import HopperParams

# Outcomes of :meth:`ActuatorLimits.limited` (also the names of its counters).
OK = "ok"
NONFINITE = "rejected_nonfinite"
CLAMPED_PEAK = "clamped_peak"
DERATED_THERMAL = "derated_thermal"


class ThermalModel:
    """I^2 t model of the winding: theta' = ((F/F_cont)^2 - theta) / tau.

    theta = 1 is the steady temperature rise at the continuous force, the most allowed. Above
    ``derate_start`` the force limit falls linearly from the peak to the continuous force, which
    it reaches at theta = 1; holding the continuous force keeps theta <= 1. (Force and current
    are proportional, F = k_f I, so the model is the same in amperes.)
    """

    def __init__(self, f_peak: float, f_cont: float, tau: float, derate_start: float = 0.8):
        self.f_peak, self.f_cont, self.tau = f_peak, f_cont, tau
        self.derate_start = derate_start
        self.theta = 0.0

    def update(self, force: float, dt: float):
        """Advance by dt [s] with the force [N] held (exact for a constant force)."""
        target = (force / self.f_cont) ** 2
        self.theta = target + (self.theta - target) * math.exp(-max(dt, 0.0) / self.tau)

    def limit(self) -> float:
        """The force limit [N] now."""
        if self.theta <= self.derate_start:
            return self.f_peak
        s = min(1.0, (self.theta - self.derate_start) / (1.0 - self.derate_start))
        return self.f_peak - s * (self.f_peak - self.f_cont)


class ActuatorLimits:
    """NaN rejection, peak clamp and thermal derating of motor force commands [N].

    ``apply(force, now)`` returns the force to apply from ``now`` [s] on; the winding heats with
    the force applied since the previous call. ``counts`` holds how often each limit acted.
    With ``thermal=False`` only the NaN rejection and the peak clamp act (a controller's own
    saturation, which does not know the winding's state).
    """

    def __init__(self, params: HopperParams, thermal: bool = True):
        self.params = params
        self.f_peak = float(params.f_peak)
        self.thermal = (
            ThermalModel(params.f_peak, params.f_continuous, params.motor_thermal_tau)
            if thermal
            else None
        )
        self.counts = {NONFINITE: 0, CLAMPED_PEAK: 0, DERATED_THERMAL: 0}
        self.applied = 0.0  # [N] the force applied since the last call
        self.verdict = OK
        self._t: float | None = None

    def limit(self) -> float:
        """The force limit [N] now (peak, or less when the winding is hot)."""
        return self.thermal.limit() if self.thermal is not None else self.f_peak

    def advance(self, now: float) -> None:
        """Heat the winding with the force applied since the previous call, up to ``now`` [s]."""
        if self.thermal is None:
            return
        if self._t is not None:
            self.thermal.update(self.applied, now - self._t)
        self._t = now

    def limited(self, force: float) -> float:
        """The force [N] within the limits now (counts which limit acted, in ``verdict``)."""
        verdict = OK
        if not math.isfinite(force):
            verdict, force = NONFINITE, 0.0
        else:
            lim = self.limit()
            if abs(force) > self.f_peak:
                verdict = CLAMPED_PEAK
            elif abs(force) > lim:
                verdict = DERATED_THERMAL
            force = max(-lim, min(lim, float(force)))
        if verdict != OK:
            self.counts[verdict] += 1
        self.verdict = verdict
        return force

    def hold(self, force: float, now: float | None = None) -> None:
        """The motor applies ``force`` [N] from ``now`` on (already within the limits)."""
        if now is not None:
            self.advance(now)
        self.applied = float(force)

    def apply(self, force: float, now: float | None = None) -> float:
        """Limit a command and apply it from ``now`` [s] on; returns the applied force [N]."""
        if now is not None:
            self.advance(now)
        f = self.limited(force)
        self.applied = f
        return f

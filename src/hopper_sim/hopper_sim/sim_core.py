"""The simulator behind the robot interface, ROS-free: command intake, lockstep and real-time
stepping, perturbations, sensing and the true state (the simulator node only converts messages).

* Every command passes the one actuator-limits piece (NaN rejected, f_peak clamp, thermal
  derating); a disabled motor applies zero force.
* Lockstep: a command advances the simulation one control period only if it answers the
  current sample (its stamp equals the sample's time); a controller's own safe stop holds zero
  force without stepping. With ``actuation_delay_periods`` d >= 1 the lockstep is pipelined:
  the answer to sample k acts over period k + d, so period k steps as soon as the answer to
  sample k - d is in (:meth:`SimulatorCore.may_step`) and d samples are in flight. The run is
  the one a simulator waiting for every answer would make with that delay; an answer that never
  came (a later one did) leaves the previous command holding, counted ``cmd_missing``.
* Real time: a command names the sample it answers and acts over the period that starts
  ``actuation_delay_periods`` after that sample (0: at once), as the robot's board does; one
  that arrives after its period began is late (counted, the previous command holds). A
  watchdog zeroes the force when commands stop for ``watchdog_timeout`` [s] of wall time.
* Perturbations: a kick of the state at the next apex (requested), or every n apexes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hopper_description.actuator import OK, ActuatorLimits
from hopper_description.model import BOTTOM, GROUND, STOP, HopperModel, S, contacts_of
from hopper_description.parameters import HopperParams, ParameterError

from .fast import FastSimulator
from .hybrid import Event, apex_state
from .sensors import SensorConfig, SensorModel

COUNTERS = (
    "commands",
    "cmd_rejected_nonfinite",
    "cmd_clamped_peak",
    "cmd_derated_thermal",
    "stale",
    "watchdog_zeroed",
    "resent",
    "disabled",
    "safe_commands",
    "cmd_late",
    "cmd_missing",
)
PERTURB_MAX = 0.1  # [m] largest position kick a caller may ask for
PERTURB_MAX_VELOCITY = 1.0  # [m/s] largest velocity kick


@dataclass
class SimConfig:
    period: float = 1e-3  # [s] control period
    clearance: float = 0.3  # [m] initial apex
    watchdog_timeout: float = 0.015  # [s] real time: zero force when commands stop
    perturb_every: int = 0  # apexes between automatic kicks (0: never)
    perturb_size: float = 0.005  # [m] automatic kick of the body height, alternating sign
    actuation_delay_periods: int = 0  # real time: the answer to sample k acts from k + this
    sensors: SensorConfig = field(default_factory=SensorConfig)


@dataclass
class Truth:
    """The true state at a sample: what ground_truth carries."""

    t: float  # [s] simulated time
    x: np.ndarray  # (6,) q, q'
    domain: int
    hop_index: int
    time_since_touchdown: float  # [s], NaN before the first touchdown
    foot_height: float  # [m], >= 0
    ground_force: float  # [N]
    hardstop_force: float  # [N], stop minus bottom
    energy: float  # [J]
    force: float  # [N] applied motor force


class SimulatorCore:
    def __init__(self, params: HopperParams, cfg: SimConfig | None = None):
        self.cfg = cfg or SimConfig()
        self.counters = dict.fromkeys(COUNTERS, 0)
        self._pending_kick: tuple[np.ndarray, np.ndarray] | None = None
        self._scheduled: dict[int, tuple[float, bool]] = {}  # period -> (force, enabled)
        self._delayed = False
        self._free_until = 0  # pipelined lockstep: periods before this step with no answer
        self.load(params, self.cfg.clearance)
        self.sensors = SensorModel(params, self.cfg.sensors)

    # -- set-up -------------------------------------------------------------------------------
    def load(self, params: HopperParams, clearance: float):
        """(Re)start at rest at an apex of ``clearance`` [m], with these parameters."""
        if not (isinstance(clearance, (int, float)) and 0.0 <= clearance <= 1.0):
            raise ParameterError(f"apex_clearance {clearance!r} m outside [0, 1] m")
        # Everything checked above: from here on nothing fails, so a refused load leaves the
        # robot as it was (its parameters, state and sensors).
        self.params = params
        self.model = HopperModel(params)
        self._force_rows: dict = {}  # domain -> contact force rows on (x, u, du/dt, 1)
        self._X = np.zeros(9)
        self._X[8] = 1.0
        self.limits = ActuatorLimits(params)
        # A reload keeps the time and the hop count running: stamps never go back, hop
        # indices never repeat.
        self.k = getattr(self, "k", 0)  # samples since the start
        hops = self.sim.hops if hasattr(self, "sim") else 0
        x0 = apex_state(self.model, clearance)
        self.sim = FastSimulator(self.model, x0, t0=self.t)
        self.sim.prepare(self.cfg.period)  # no kernel load in the first period
        self.sim.hops = hops
        self.sim.max_events = 100  # memory stays flat over any number of hops
        self.force = 0.0  # [N] applied
        self.apexes = 0
        if hasattr(self, "sensors"):  # a reload: the encoders of the new parameters
            self.sensors = SensorModel(params, self.cfg.sensors)

    @property
    def t(self) -> float:
        """Simulated time of the current sample [s]."""
        return self.k * self.cfg.period

    # -- commands -----------------------------------------------------------------------------
    def command(self, force: float, enabled: bool = True) -> float:
        """Take a command: the force [N] applied from now on (within the actuator limits)."""
        self.counters["commands"] += 1
        if not enabled:
            self.counters["disabled"] += 1
            self.force = self.limits.apply(0.0, self.t)
            return self.force
        self.force = self.limits.apply(force, self.t)
        if self.limits.verdict != OK:
            self.counters["cmd_" + self.limits.verdict] += 1
        return self.force

    def sample_index(self, stamp: float) -> int:
        """The sample a stamp [s] names."""
        return round(stamp / self.cfg.period)

    def command_for(self, force: float, enabled: bool, sample: int):
        """Real time: a command answering ``sample``; it acts over the period that starts
        ``actuation_delay_periods`` later, or is late if that period has begun."""
        d = self.cfg.actuation_delay_periods
        if d == 0:
            self.command(force, enabled)
            return
        self._delayed = True
        target = sample + d
        if target < self.k:
            self.counters["cmd_late"] += 1
            return
        self._scheduled[target] = (force, enabled)

    def start_pipeline(self):
        """Pipelined lockstep (d >= 1) from the current sample: the next d periods step with
        no answer (none can act on them), and the loop fills its pipeline."""
        self._free_until = self.k + self.cfg.actuation_delay_periods

    def pipelined_answer(self, force: float, enabled: bool, sample: int):
        """Pipelined lockstep: the answer to ``sample``. One whose period has already been
        stepped is stale (the second answer to a sample sent again, a resend), not late."""
        if sample + self.cfg.actuation_delay_periods < self.k:
            self.counters["stale"] += 1
            return
        self.command_for(force, enabled, sample)

    def may_step(self) -> bool:
        """Pipelined lockstep: whether the current period can be stepped now, i.e. what acts
        over it is known: the answer to sample k - d, none (the first d periods after
        :meth:`start_pipeline`), or the previous command because that answer was lost (a later
        one is in; answers come in order)."""
        k, sched = self.k, self._scheduled
        return k < self._free_until or k in sched or (bool(sched) and max(sched) > k)

    def answers_current_sample(self, stamp: float) -> bool:
        """Lockstep: does a command stamped ``stamp`` [s] answer the current sample?"""
        if abs(stamp - self.t) > 0.25 * self.cfg.period:
            self.counters["stale"] += 1
            return False
        return True

    def safe_stop(self):
        """A controller's own safe stop: zero force, not an answer to the sample."""
        self.counters["safe_commands"] += 1
        self.force = self.limits.apply(0.0, self.t)

    def watchdog(self, since_last_command: float):
        """Real time: zero the force if no command came for the watchdog timeout [s]."""
        if since_last_command > self.cfg.watchdog_timeout and self.force != 0.0:
            self.counters["watchdog_zeroed"] += 1
            self.force = self.limits.apply(0.0, self.t)

    # -- physics ------------------------------------------------------------------------------
    def step(self) -> list:
        """Advance one control period with the applied force; returns its events
        (:class:`hopper_sim.hybrid.Event`, true ones, and a "perturbation" when a kick was
        applied at its apex)."""
        if self._delayed:
            cmd = self._scheduled.pop(self.k, None)
            if cmd is not None:
                self.command(*cmd)
            elif self.force != 0.0:
                self.counters["cmd_missing"] += 1  # the previous command holds
            if self._scheduled and min(self._scheduled) < self.k:
                self._scheduled = {k: v for k, v in self._scheduled.items() if k >= self.k}
        events = self.sim.advance(self.force, self.cfg.period, record=False)
        self.k += 1
        n = sum(1 for e in events if e.kind == "apex")
        if n:
            kick = self._on_apex(n)
            if kick is not None:
                events = [*events, kick]
        return events

    def hold(self):
        """One period with the robot held where it is (a user holding it before the
        controller first answers): time runs on, the state stays."""
        self.k += 1
        self._restart(self.sim.x, self.sim.domain, self.t)

    def _restart(self, x, domain, t: float):
        """The simulator from state ``x`` at time ``t`` [s], with the hop count, the apex count
        and the last touchdown kept (a kick or a held period is not a new run)."""
        sim = self.sim
        hops, n_apex, td = sim.hops, sim.n_apex, sim.t_touchdown
        sim.reset(x, domain, t)
        sim.hops, sim.n_apex, sim.t_touchdown = hops, n_apex, td

    def request_perturbation(self, dq, dqd):
        """Kick the state by (dq [m], dqd [m/s]) at the next apex; raises ValueError if not
        finite or beyond PERTURB_MAX."""
        dq, dqd = np.array(dq, float).reshape(3), np.array(dqd, float).reshape(3)
        if not (np.all(np.isfinite(dq)) and np.all(np.isfinite(dqd))):
            raise ValueError("dq and dqd must be finite")
        if np.abs(dq).max() > PERTURB_MAX:
            raise ValueError(f"dq must be within +-{PERTURB_MAX} m, got {dq.tolist()}")
        if np.abs(dqd).max() > PERTURB_MAX_VELOCITY:
            raise ValueError(f"dqd must be within +-{PERTURB_MAX_VELOCITY} m/s, got {dqd.tolist()}")
        self._pending_kick = (dq, dqd)

    def _on_apex(self, n: int) -> Event | None:
        """Count apexes; apply a due kick (returned as a perturbation event)."""
        self.apexes += n
        c = self.cfg
        kick = None
        if self._pending_kick is not None:
            kick, self._pending_kick = self._pending_kick, None
        elif c.perturb_every and self.apexes % c.perturb_every == 0:
            sign = 1.0 if (self.apexes // c.perturb_every) % 2 else -1.0
            kick = (np.array([sign * c.perturb_size, 0.0, 0.0]), np.zeros(3))
        if kick is None:
            return None
        before = self.sim.x.copy()
        x = before.copy()
        x[:3] += kick[0]
        x[3:] += kick[1]
        x[S.Y] = min(max(x[S.Y], 0.0), self.params.y_stroke)  # stays within its travel
        x[S.Z_B] += max(0.0, -self.model.foot_height(x[:3]))  # and the foot above the ground
        self._restart(x, None, self.sim.t)
        d = self.sim.domain
        return Event(self.sim.t, "perturbation", d, d, before, x.copy(), 0.0, self.sim.hops)

    # -- outputs ------------------------------------------------------------------------------
    def _contact_forces(self, domain, x) -> dict[str, float]:
        """The model's constraint forces of the domain, from its cached affine rows."""
        rows = self._force_rows.get(domain)
        if rows is None:
            rows = self._force_rows[domain] = self.model.augmented_flow(domain)[1]
        X = self._X
        X[:6], X[6] = x, self.force
        f = {GROUND: 0.0, STOP: 0.0, BOTTOM: 0.0}
        for c, lam in zip(contacts_of(domain), rows @ X, strict=True):
            f[c] = float(lam)
        return f

    def measure(self) -> tuple[np.ndarray, np.ndarray]:
        """Sensor reading (positions [m], velocities [m/s]; NaN where nothing is measured)."""
        return self.sensors.measure(self.sim.x)

    def truth(self) -> Truth:
        m, d, x = self.model, self.sim.domain, self.sim.x
        f = self._contact_forces(d, x)
        td = self.sim.t_touchdown
        return Truth(
            t=self.t,
            x=x,
            domain=int(d),
            hop_index=self.sim.hops,
            time_since_touchdown=self.sim.t - td if td is not None else math.nan,
            foot_height=max(0.0, m.foot_height(x[:3])),
            ground_force=float(f[GROUND]),
            hardstop_force=float(f[STOP] - f[BOTTOM]),
            energy=m.total_energy(x),
            force=self.force,
        )

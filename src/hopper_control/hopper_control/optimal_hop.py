"""One periodic hop as solved by the trajectory optimizer (ROS-free, no CasADi): the phases
apex to apex with their exact states and piecewise-linear force, and what the playback derives
from them (dense trajectory, the profile against time since touchdown, the flight hold force).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from hopper_description.model import STOP, Domain, HopperModel, contacts_of


@dataclass
class PhaseSolution:
    domain: Domain
    actuated: bool
    duration: float
    x: np.ndarray  # (N+1, 6) at the mesh nodes
    u: np.ndarray  # (N+1,)

    @property
    def t(self) -> np.ndarray:
        return np.linspace(0.0, self.duration, len(self.u))


@dataclass
class OptimalHop:
    """One periodic hop: phases apex to apex, the force and state against time."""

    model_name: str
    cycle: str
    clearance: float
    parameter_hash: str
    phases: list[PhaseSolution]
    cost: float
    solver: dict = field(default_factory=dict)

    # -- derived ------------------------------------------------------------------------------
    @property
    def apex_state(self) -> np.ndarray:
        return self.phases[0].x[0].copy()

    @property
    def f_max(self) -> float:
        return float(max(np.abs(p.u).max() for p in self.phases))

    @property
    def durations(self) -> list[float]:
        return [p.duration for p in self.phases]

    @property
    def touchdown_phase(self) -> int:
        for i, p in enumerate(self.phases):
            if p.domain.stance:
                return i
        raise ValueError("cycle without stance")

    def dense_phases(self, model: HopperModel, step: float = 2.5e-4):
        """Exact state and force on a fine grid, per phase: list of (t, x, u) with t from the
        phase start; each includes both ends of its phase."""
        out = []
        for p in self.phases:
            Ab, _ = model.augmented_flow(p.domain)
            n = len(p.u) - 1
            h = p.duration / n
            m = max(1, math.ceil(h / step))
            E = scipy.linalg.expm(Ab * h / m)
            ts, xs, us = [], [], []
            for k in range(n):
                s = (p.u[k + 1] - p.u[k]) / h
                X = np.concatenate([p.x[k], [p.u[k], s, 1.0]])
                for j in range(m):
                    ts.append(k * h + j * h / m)
                    xs.append(X[:6].copy())
                    us.append(X[6])
                    X = E @ X
            ts.append(p.duration)
            xs.append(p.x[-1])
            us.append(p.u[-1])
            out.append((np.array(ts), np.array(xs), np.array(us)))
        return out

    def dense(self, model: HopperModel, step: float = 2.5e-4):
        """Exact state and force on a fine grid over the cycle (apex to apex).

        Returns t [s] from the apex, x (n, 6), u (n,), domain (n,).
        """
        ts, xs, us, ds = [], [], [], []
        t0 = 0.0
        for p, (t, x, u) in zip(self.phases, self.dense_phases(model, step), strict=True):
            ts.append(t0 + t)
            xs.append(x)
            us.append(u)
            ds.append(np.full(len(t), int(p.domain)))
            t0 += p.duration
        return np.concatenate(ts), np.concatenate(xs), np.concatenate(us), np.concatenate(ds)

    def playback_profile(self, model: HopperModel, step: float = 2.5e-4, hold: float | None = None):
        """The force and reference against time since touchdown, on a uniform grid.

        Covers touchdown -> apex -> next touchdown (right-continuous at phase boundaries).
        Unactuated locked flight phases carry a pull that keeps the mover on its stop (in a
        locked domain the motor force changes no motion, only the hardstop force): ``hold``
        [N] throughout, or by default :meth:`least_pull` along the phase.
        Returns (tau, u, y, yd, tau_apex).
        """
        k = self.touchdown_phase
        order = list(range(k, len(self.phases))) + list(range(k))
        dense = self.dense_phases(model, step)
        taus, us, ys, yds = [], [], [], []
        t0 = 0.0
        tau_apex = 0.0
        for i in order:
            p = self.phases[i]
            t, x, u = dense[i]
            if not p.actuated and p.domain.locked and not p.domain.stance:
                u = least_pull(model, p.domain, x, t) if hold is None else np.full(len(u), hold)
            taus.append(t0 + t[:-1])  # drop the end: the next phase starts there
            us.append(u[:-1])
            ys.append(x[:-1, 1])
            yds.append(x[:-1, 4])
            t0 += p.duration
            if i == len(self.phases) - 1:
                tau_apex = t0
        taus.append([t0])
        us.append([us[-1][-1]])
        ys.append([ys[-1][-1]])
        yds.append([yds[-1][-1]])
        tau, u, y, yd = (np.concatenate(a) for a in (taus, us, ys, yds))
        grid = np.arange(0.0, t0 + 0.5 * step, step)
        return (
            grid,
            np.interp(grid, tau, u),
            np.interp(grid, tau, y),
            np.interp(grid, tau, yd),
            (tau_apex),
        )

    def hold_force(self, model: HopperModel, margin: float = 10.0) -> float:
        """Pull [N] (<= 0) that keeps the mover locked through the unactuated locked flights.

        The hardstop force there is ``lambda_0 - u``; the worst tensile ``lambda_0`` is taken
        on the exact dense trajectory (the foot's vibration is faster than the flight mesh).
        """
        worst = 0.0
        for p, (_t, x, u) in zip(self.phases, self.dense_phases(model, 1e-4), strict=True):
            if p.actuated or p.domain.stance or not p.domain.locked:
                continue
            _, Lb = model.augmented_flow(p.domain)
            i = contacts_of(p.domain).index(STOP)
            X = np.hstack([x, u[:, None], np.zeros((len(u), 1)), np.ones((len(u), 1))])
            worst = min(worst, float((X @ Lb[i]).min()))
        return -(abs(worst) + margin) if worst < 0 else 0.0

    def summary(self) -> str:
        doms = "->".join(f"D{int(p.domain)}" for p in self.phases)
        return (
            f"{self.model_name} {self.cycle} H_f={self.clearance:.2f} m: cost {self.cost:.1f} "
            f"N^2 s, F_max {self.f_max:.1f} N, {doms}, durations "
            + ", ".join(f"{1e3 * d:.1f}" for d in self.durations)
            + f" ms, {self.solver.get('iterations', '?')} it, "
            f"{self.solver.get('wall_s', 0):.2f} s"
        )


def least_pull(model: HopperModel, domain: Domain, x, t, margin: float = 10.0, window=5e-3):
    """The pull [N] (<= 0) that keeps a locked mover on its stop along a flight: the
    tensile hardstop force the motion would need with zero motor force (the foot's
    vibration on the series spring pulls the body away from the mover after lift-off, then
    decays), its worst value within ``window`` [s] either side, plus ``margin`` [N].

    ``x`` (n, 6) are the exact states at times ``t`` [s] of the locked flight. Against a
    constant hold of the worst value, this keeps the same motion for a tenth of the flight's
    I^2 R: the hold otherwise costs more than the stance work of the hop."""
    _, Lb = model.augmented_flow(domain)
    row = Lb[contacts_of(domain).index(STOP)]
    n = len(t)
    X = np.hstack([x, np.zeros((n, 2)), np.ones((n, 1))])
    lam0 = X @ row  # hardstop force with u = 0 [N]; < 0: the stop would have to pull
    worst = np.array([lam0[(t >= ti - window) & (t <= ti + window)].min() for ti in t])
    return np.minimum(worst, 0.0) - margin

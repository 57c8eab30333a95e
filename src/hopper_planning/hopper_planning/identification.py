"""Identification of stiffnesses and dampings from zero-current drop tests (ROS-free).

As in the paper (Sec. IV-A): the robot is dropped with the motor at zero current; the hybrid
simulator, started from each drop's first sample at rest, is fitted to the measured positions
(z_b, y, delta, whichever are measured) by nonlinear least squares over
theta = (k_p, k_s, c_b, c_p, c_s) (in log space, so that they stay positive) plus one start
height per drop. Confidence intervals from the Gauss-Newton covariance at the solution.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from hopper_description.model import HopperModel
from hopper_description.parameters import HopperParams
from hopper_sim.hybrid import HybridSimulator, ZeroOrderHold

FITTED = ("k_p", "k_s", "c_b", "c_p", "c_s")


@dataclass
class Drop:
    """One drop test: sample times [s] from release and measured positions (NaN = unmeasured)."""

    t: np.ndarray
    pos: np.ndarray  # (n, 3)


@dataclass
class FitResult:
    params: HopperParams
    values: dict[str, float]
    ci95: dict[str, float]  # half widths
    rms_residual_m: float
    residuals: list[np.ndarray]
    simulated: list[np.ndarray]
    cost: float
    nfev: int
    success: bool


def simulate_drop(model: HopperModel, z0: float, t: np.ndarray, lag: float = 0.0) -> np.ndarray:
    """Positions at times t of a zero-force drop released from rest at body height z0 at time
    -lag (t = 0 is the first sample)."""
    x0 = np.array([z0, 0.0, 0.0, 0.0, 0.0, 0.0])
    sim = HybridSimulator(model, x0, t0=-float(lag))
    dt = float(np.median(np.diff(t)))
    tr = sim.run(ZeroOrderHold([], dt), t_end=float(t[-1]) + 1e-9)
    # Samples at the grid points (the last record at each time: after any event there).
    idx = np.searchsorted(tr.t, t + 1e-12, side="right") - 1
    return tr.q[idx]


def fit_drops(
    nominal: HopperParams, drops: list[Drop], start: dict[str, float] | None = None
) -> FitResult:
    start = dict(start or {n: getattr(nominal, n) for n in FITTED})
    fitted = [n for n in FITTED if not (n == "k_p" and nominal.model == "single")]
    scale = [max(start[n], 1e-3) for n in fitted]
    masks = [np.isfinite(d.pos) for d in drops]
    std = np.array([2e-5, 2e-6, 2e-5])  # weights: the sensors' noise scale

    nf, nd = len(fitted), len(drops)

    def unpack(th):
        vals = {n: s * float(np.exp(v)) for n, s, v in zip(fitted, scale, th[:nf], strict=True)}
        return vals, th[nf : nf + nd], th[nf + nd :]

    def residuals(th):
        vals, z0s, lags = unpack(th)
        model = HopperModel(nominal.replace(**vals))
        out = []
        for d, m, z0, lag in zip(drops, masks, z0s, lags, strict=True):
            q = simulate_drop(model, z0, d.t, lag)
            r = (q - np.nan_to_num(d.pos)) / std
            out.append(r[m])
        return np.concatenate(out)

    # Per drop: the start height and the time from release to the first sample (a recording
    # may miss the first samples), both nuisance parameters of the fit.
    z0s = [float(d.pos[0, 0]) for d in drops]
    th0 = np.concatenate([np.zeros(nf), z0s, np.full(nd, 1e-4)])
    # Bounds: each value within a factor 5 of its start, the release at most 0.2 s early.
    lo = np.concatenate([np.full(nf, -np.log(5.0)), np.full(nd, -np.inf), np.zeros(nd)])
    hi = np.concatenate([np.full(nf, np.log(5.0)), np.full(nd, np.inf), np.full(nd, 0.2)])
    sol = least_squares(
        residuals, th0, x_scale="jac", diff_step=1e-6, max_nfev=300, bounds=(lo, hi)
    )
    vals, _, _ = unpack(sol.x)
    # Covariance of theta from J^T J scaled by the residual variance; delta method to values.
    # Parameters held at a bound (a release time of 0) are fixed: leave them out.
    free = np.flatnonzero(sol.active_mask == 0)
    J = sol.jac[:, free]
    dof = max(1, len(sol.fun) - len(free))
    s2 = float(sol.fun @ sol.fun) / dof
    cov = np.full((len(sol.x), len(sol.x)), np.nan)
    cov[np.ix_(free, free)] = np.linalg.pinv(J.T @ J) * s2
    ci = {n: 1.96 * vals[n] * float(np.sqrt(max(cov[i, i], 0.0))) for i, n in enumerate(fitted)}
    params = nominal.replace(**vals)
    model = HopperModel(params)
    _, z0_fit, lag_fit = unpack(sol.x)
    sims = [
        simulate_drop(model, z0, d.t, lag)
        for d, z0, lag in zip(drops, z0_fit, lag_fit, strict=True)
    ]
    res = [
        np.where(m, s - np.nan_to_num(d.pos), np.nan)
        for s, d, m in zip(sims, drops, masks, strict=True)
    ]
    rms = float(np.sqrt(np.nanmean(np.concatenate([r[:, 0] for r in res]) ** 2)))
    return FitResult(
        params, vals, ci, rms, res, sims, float(sol.cost), int(sol.nfev), bool(sol.success)
    )

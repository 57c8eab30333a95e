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
from hopper_description.parameters import IDENTIFIED, HopperParams
from hopper_sim.hybrid import HybridSimulator, ZeroOrderHold

FITTED = IDENTIFIED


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


# -- from the hops the robot is making ---------------------------------------------------------
@dataclass
class HopRecord:
    """One hop as the robot sampled it (apex to apex): sample times [s], measured positions
    [m] and velocities [m/s] (NaN = not measured), and at each sample the motor force [N] that
    acted over the period that ended there (as ``joint_states`` carries it)."""

    t: np.ndarray  # (n,)
    pos: np.ndarray  # (n, 3)
    vel: np.ndarray  # (n, 3)
    u: np.ndarray  # (n,)


@dataclass
class HopFit:
    """The identified set and whether it may be used: ``identifiable`` False with the
    ``reason`` when a value is not pinned down by the hops (its 95 % half-width beyond
    ``max_relative_ci`` of it) or the model does not explain them."""

    params: HopperParams
    values: dict[str, float]
    ci95: dict[str, float]  # half widths, same units
    relative_ci95: dict[str, float]
    rms_whitened: float  # RMS residual in units of the sensors' noise (1: explained)
    hops: int
    nfev: int
    identifiable: bool
    reason: str


def _window_run(sim, model, x0, forces, period):
    """Positions and velocities at the window's samples from ``x0``, with ``forces[k]`` held
    over period k (the kernel's exact zero-order hold)."""
    x0 = np.asarray(x0, float).copy()
    x0[1] = max(x0[1], 0.0)  # the mover at or below its hardstop
    sim.reset(x0, None, 0.0)
    n = len(forces)
    tr = sim.run(ZeroOrderHold(forces, period), t_end=n * period + 1e-12)
    idx = np.searchsorted(tr.t, np.arange(n + 1) * period + 1e-12, side="right") - 1
    return np.hstack([tr.q[idx], tr.qd[idx]])


def fit_hops(
    nominal: HopperParams,
    hops: list[HopRecord],  # windows of the hops (see hopper_planning.replan.HopCollector)
    noise: tuple[tuple, tuple] = ((2e-5, 2e-6, 2e-5), (2e-3, 2e-4, 2e-3)),
    max_relative_ci: float = 0.1,
    fitted: tuple[str, ...] = FITTED,
    heads: tuple[int, ...] = (20,),
) -> HopFit:
    """Stiffnesses and dampings from actuated hops: each record is a window of the exact
    hybrid simulator with the recorded force held per period, started from its own state (six
    nuisance parameters, from its first sample); the measured positions and velocities, over
    the sensors' noise (``noise``: standard deviations of positions [m], velocities [m/s]), are
    fitted by nonlinear least squares over the values (in log space) and the start states.
    The masses, the geometry and the motor stay the nominal set's. 95 % half-widths from the
    Gauss-Newton covariance.

    In stages: first the windows' first ``heads[0]`` samples, then the first ``heads[1]``, ...,
    then the whole windows, each stage from the values of the one before.
    A stiffness off by 10 % puts a window's oscillation a good part of a period out of phase by
    its end (the cost then has minima a period apart, and a start that far off finds the wrong
    one); over the heads the phase error stays small, and their values start the whole fit
    within the true minimum's basin."""
    fitted = tuple(n for n in fitted if getattr(nominal, n) > 0)  # a spring the robot lacks
    std = np.concatenate([noise[0], noise[1]])
    th = None
    for n in heads:
        cut = [HopRecord(h.t[:n], h.pos[:n], h.vel[:n], h.u[:n]) for h in hops]
        th, _ = _fit_windows(nominal, fitted, cut, std, th, max_nfev=60)
    th, sol = _fit_windows(nominal, fitted, hops, std, th, max_nfev=120)
    nf = len(fitted)
    scale = np.array([getattr(nominal, n) for n in fitted])
    vals = dict(zip(fitted, (scale * np.exp(th[:nf])).tolist(), strict=True))
    J = sol.jac.toarray() if hasattr(sol.jac, "toarray") else sol.jac
    dof = max(1, len(sol.fun) - len(sol.x))
    s2 = float(sol.fun @ sol.fun) / dof
    # (pinv: a start coordinate the hop does not see, the locked mover's y below its stop,
    # is a zero column; it does not widen the values')
    var = np.diag(np.linalg.pinv(J.T @ J) * s2)[:nf]
    rel = {n: 1.96 * float(np.sqrt(max(v, 0.0))) for n, v in zip(fitted, var, strict=True)}
    ci = {n: rel[n] * vals[n] for n in fitted}
    rms = float(np.sqrt(s2))
    wide = [n for n in fitted if not rel[n] <= max_relative_ci]
    reason = ""
    if rms > 3.0:
        reason = f"the model does not explain the hops: residual {rms:.1f} times the noise"
    elif wide:
        reason = (
            "not identifiable from these hops: "
            + ", ".join(f"{n} ±{100 * rel[n]:.0f} %" for n in wide)
            + f" (more than ±{100 * max_relative_ci:.0f} %)"
        )
    elif not sol.success and rms > 1.2:  # (stopped where it explains the hops: converged)
        reason = f"the fit did not converge: {sol.message}"
    return HopFit(
        nominal.replace(**vals), vals, ci, rel, rms, len(hops), int(sol.nfev), not reason, reason
    )


def _fit_windows(nominal, fitted, hops, std, th0, max_nfev):
    """One least-squares fit of the values (log of their ratio to the nominal set's, first
    ``len(fitted)`` entries of ``th``) and of each window's start (its first sample plus an
    offset in units of the noise); from ``th0`` (None: the nominal set and the first samples).
    Returns ``(th, solution)``."""
    from scipy.sparse import lil_matrix

    from hopper_sim.fast import FastSimulator

    period = float(np.median(np.diff(hops[0].t)))
    meas = [np.hstack([h.pos, h.vel]) for h in hops]
    masks = [np.isfinite(m) for m in meas]
    scale = np.array([getattr(nominal, n) for n in fitted])
    nf, nh = len(fitted), len(hops)
    x0s = np.array([np.nan_to_num(m[0]) for m in meas])
    x_scale = np.tile(std, nh)  # start states in units of the noise
    # A hop that starts with its mover within the noise of its hardstop starts locked there
    # (y = y' = 0): fitted freely, a start that moves off the stop by its noise is a free
    # mover, another hybrid path, and the fit's local minimum.
    locked = x0s[:, 1] < 5.0 * std[1]
    x0s[locked, 1] = x0s[locked, 4] = 0.0

    def residuals(th):
        vals = dict(zip(fitted, (scale * np.exp(th[:nf])).tolist(), strict=True))
        starts = x0s + (th[nf:].reshape(nh, 6) * x_scale.reshape(nh, 6))
        starts[locked, 1] = starts[locked, 4] = 0.0
        model = HopperModel(nominal.replace(**vals))
        sim = FastSimulator(model, starts[0])
        out = []
        for h, m, mk, x0 in zip(hops, meas, masks, starts, strict=True):
            try:
                q = _window_run(sim, model, x0, h.u[1:], period)
            except Exception:  # a start the simulator refuses: a large residual
                q = np.full_like(m, 1.0)
            out.append(((q - np.nan_to_num(m)) / std)[mk])
        return np.concatenate(out)

    th0 = np.zeros(nf + 6 * nh) if th0 is None else np.asarray(th0, float)
    # Each residual depends on the values and its own hop's start only.
    rows = [int(mk.sum()) for mk in masks]
    sparsity = lil_matrix((sum(rows), len(th0)), dtype=int)
    r0 = 0
    for j, n in enumerate(rows):
        sparsity[r0 : r0 + n, :nf] = 1
        sparsity[r0 : r0 + n, nf + 6 * j : nf + 6 * j + 6] = 1
        r0 += n
    lo = np.concatenate([np.full(nf, -np.log(5.0)), np.full(6 * nh, -np.inf)])
    hi = np.concatenate([np.full(nf, np.log(5.0)), np.full(6 * nh, np.inf)])
    sol = least_squares(
        residuals, th0, jac_sparsity=sparsity, bounds=(lo, hi), x_scale="jac",
        diff_step=1e-5, max_nfev=max_nfev, method="trf",
    )  # fmt: skip
    return sol.x, sol

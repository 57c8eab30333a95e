"""Exact hybrid integrator of the hopper (ROS-free).

Between events every flow is linear time-invariant (:meth:`HopperModel.affine_flow`) and the
input is piecewise linear on a grid, so the flow over one grid step is an exact matrix
exponential of the augmented state ``X = (q, q', u, du/dt, 1)``:

* full grid steps are propagated in chunks: with ``E = expm(A_bar h)`` the states at the ends
  of K steps are ``E^k X_0`` plus a convolution of the input jumps with ``E^k e_u``, a few
  vectorized numpy operations for the whole chunk;
* every guard (gaps, contact forces, apex momentum) is linear in ``X``; a crossing is found
  from the signs at the step ends, and a grazing double crossing inside a step from the cubic
  Hermite interpolant of the guard (its time derivative is linear in ``X`` too);
* the event time is the root of the guard's Taylor series in time (the series of the exact
  solution: its coefficients are ``r A_bar^m X``, converged to machine precision because the
  step length is at most ``0.5 / spectral radius``), refined by safeguarded Newton;
* impacts use the model's reset maps; the domain after an event is the one whose contact
  forces are consistent (:meth:`HopperModel.consistent_domain`).

Inputs: :class:`ZeroOrderHold` (one force per control period, absolute time) and
:class:`Playback` (a force profile against time since touchdown, reset at every touchdown,
optionally with continuous PD on y toward a reference, folded exactly into the flow).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from hopper_description.model import (
    EVENT_IMPACT,
    EVENT_RELEASE,
    IMPACT_OF,
    RELEASE_OF,
    Domain,
    HopperModel,
    closable_contacts,
    contacts_of,
    domain_of,
)

from . import kernel

NX = 9  # augmented state size
IU, IS, I1 = 6, 7, 8  # indices of u, du/dt and the constant 1
CHUNK = 64  # grid steps propagated at once
TAYLOR_TERMS = kernel.NTAY
CACHE_LENGTHS = 16  # step lengths whose exponential tables a flow keeps
MAX_RHO_H = kernel.MAX_RHO_H  # spectral radius * longest step: the series exact to 1e-20


@dataclass
class Event:
    """A discrete event: time [s], kind, domains, states before/after (q, q')."""

    t: float
    kind: str  # touchdown | liftoff | unlock | lock | bottom_strike | bottom_release | apex
    domain_before: Domain
    domain_after: Domain
    x_minus: np.ndarray
    x_plus: np.ndarray
    energy_loss: float = 0.0  # [J] kinetic energy lost in the impact (analytic)
    hop: int = 0  # touchdowns so far (after this event)


@dataclass
class Trajectory:
    """Samples at grid points and at both sides of every event."""

    t: np.ndarray
    x: np.ndarray  # (N, 6): q, q'
    u: np.ndarray  # (N,) motor force acting at the sample [N]
    domain: np.ndarray  # (N,) Domain values
    events: list[Event] = field(default_factory=list)

    @property
    def q(self) -> np.ndarray:
        return self.x[:, :3]

    @property
    def qd(self) -> np.ndarray:
        return self.x[:, 3:]

    def events_of(self, kind: str) -> list[Event]:
        return [e for e in self.events if e.kind == kind]


# ---------------------------------------------------------------------------------------------
# inputs
class ZeroOrderHold:
    """One force per control period from t = 0 (``forces[k]`` on ``[k h, (k+1) h)``), 0 after."""

    def __init__(self, forces, period: float):
        self.forces = np.asarray(forces, dtype=float)
        self.period = float(period)

    def grid(self, t_td):
        return 0.0, self.period

    def values(self, t_td, idx: np.ndarray):
        u = np.zeros(len(idx))
        ok = (idx >= 0) & (idx < len(self.forces))
        u[ok] = self.forces[idx[ok]]
        zeros = np.zeros(len(idx))
        return u, zeros, zeros, zeros


class Playback:
    """Open-loop playback of a force profile against time since touchdown (time reset).

    ``forces[i]`` is the force at ``tau = i * step`` after the latest touchdown, linear in
    between, ``after`` (default 0) after the last knot and before the first touchdown. With
    ``kp``/``kd`` > 0 a continuous PD loop on y toward ``y_ref``/``yd_ref`` (same knots) runs
    while the profile plays: ``u = u_ff + kp (y_ref - y) + kd (yd_ref - y')``.
    """

    def __init__(self, forces, step: float, y_ref=None, yd_ref=None, kp=0.0, kd=0.0, after=0.0):
        self.after = float(after)  # force outside the profile (e.g. a hold on the hardstop)
        self.forces = np.asarray(forces, dtype=float)
        self.step = float(step)
        n = len(self.forces)
        self.y_ref = np.zeros(n) if y_ref is None else np.asarray(y_ref, float)
        self.yd_ref = np.zeros(n) if yd_ref is None else np.asarray(yd_ref, float)
        self.kp, self.kd = float(kp), float(kd)
        # The PD terms of the reference act like a feedforward force: fold them in.
        self._ff = self.forces + self.kp * self.y_ref + self.kd * self.yd_ref

    @classmethod
    def from_function(cls, f, duration: float, step: float, **kw) -> Playback:
        n = max(1, round(duration / step))
        return cls([f(i * step) for i in range(n + 1)], duration / n, **kw)

    @property
    def duration(self) -> float:
        return (len(self.forces) - 1) * self.step

    def grid(self, t_td):
        return (0.0 if t_td is None else t_td), self.step

    def values(self, t_td, idx: np.ndarray):
        n = len(self._ff)
        active = (idx >= 0) & (idx < n - 1) & (t_td is not None)
        u = np.full(len(idx), self.after)
        s = np.zeros(len(idx))
        i = idx[active]
        u[active] = self._ff[i]
        s[active] = (self._ff[i + 1] - self._ff[i]) / self.step
        kp = np.where(active, self.kp, 0.0)
        kd = np.where(active, self.kd, 0.0)
        return u, s, kp, kd


# ---------------------------------------------------------------------------------------------
class _Flow:
    """Augmented linear flow of one domain (and PD gains) with its guards and caches."""

    def __init__(self, model: HopperModel, domain: Domain, kp: float, kd: float):
        Ab, Lb = model.augmented_flow(domain, kp, kd)
        A = Ab[:6, :6]
        self.A_bar = Ab
        self.domain = domain
        self.kp, self.kd = kp, kd
        rows, kinds = [], []
        active = contacts_of(domain)
        for c in closable_contacts(domain):
            rows.append(model.contacts[c].gap_row())  # the gap, linear in X
            kinds.append(IMPACT_OF[c])
        for i, c in enumerate(active):
            rows.append(Lb[i])
            kinds.append(RELEASE_OF[c])
        if not domain.stance:
            r = np.zeros(NX)
            r[3:6] = model.M[0]
            rows.append(r)
            kinds.append("apex")
        self.R = np.array(rows)
        self.Rd = self.R @ Ab
        self.Rdd = self.Rd @ Ab
        self.kinds = kinds
        self.kinds_arr = np.array(kinds)
        # Zero tolerance per guard: 1e-9 N for forces, 1e-12 m (or kg m/s) for the others.
        self.tol = np.array([1e-9 if k in EVENT_RELEASE else 1e-12 for k in kinds])
        self.release = [i for i, k in enumerate(kinds) if k in EVENT_RELEASE]
        self.impact = [i for i, k in enumerate(kinds) if k in EVENT_IMPACT]
        self.is_release = np.array([k in EVENT_RELEASE for k in kinds])
        self.is_impact = np.array([k in EVENT_IMPACT for k in kinds])
        self.is_apex = np.array([k == "apex" for k in kinds])
        self.rho = max(float(np.max(np.abs(np.linalg.eigvals(A)))), 1e-9)
        T = np.empty((TAYLOR_TERMS, NX, NX))
        T[0] = np.eye(NX)
        for m in range(1, TAYLOR_TERMS):
            T[m] = Ab @ T[m - 1] / m
        self.T = T
        self.RT = np.einsum("gi,mij->gmj", self.R, T)  # guard Taylor rows
        # Bounded caches (oldest out): a split step's length differs after each event, so an
        # unbounded table per length (~0.5 MB each) would grow with the number of events.
        self._chunks: OrderedDict[float, tuple] = OrderedDict()
        self._steps: OrderedDict[float, np.ndarray] = OrderedDict()

    @staticmethod
    def _cached(cache: OrderedDict, h: float, make):
        """``make(h)`` kept per step length (least recently used out beyond CACHE_LENGTHS)."""
        key = round(h, 15)
        value = cache.get(key)
        if value is None:
            value = cache[key] = make(h)
            if len(cache) > CACHE_LENGTHS:
                cache.popitem(last=False)
        else:
            cache.move_to_end(key)
        return value

    def step_matrix(self, h: float) -> np.ndarray:
        """expm(A_bar h), cached per step length."""
        return self._cached(self._steps, h, lambda h: scipy.linalg.expm(self.A_bar * h))

    def max_step(self) -> float:
        return MAX_RHO_H / self.rho

    def chunk_tables(self, h: float):
        """Powers E^k (k = 0..CHUNK) and the convolution kernels of u and du/dt jumps."""
        return self._cached(self._chunks, h, self._make_chunk_tables)

    def _make_chunk_tables(self, h: float):
        E = self.step_matrix(h)
        P = np.empty((CHUNK + 1, NX, NX))
        P[0] = np.eye(NX)
        for k in range(1, CHUNK + 1):
            P[k] = E @ P[k - 1]
        # Kernel[k, j] = P[k + 1 - j][:, col] for 1 <= j <= k (jump at the start of step j).
        k_idx, j_idx = np.meshgrid(np.arange(CHUNK), np.arange(CHUNK), indexing="ij")
        lag = k_idx + 1 - j_idx
        mask = (j_idx >= 1) & (j_idx <= k_idx)
        Ku = np.where(mask[..., None], P[np.clip(lag, 0, CHUNK)][..., IU], 0.0)
        Ks = np.where(mask[..., None], P[np.clip(lag, 0, CHUNK)][..., IS], 0.0)
        return P, Ku, Ks

    def state_at(self, X: np.ndarray, tau: float) -> np.ndarray:
        """Exact state after tau seconds (tau <= max_step) from X."""
        return np.tensordot(tau ** np.arange(TAYLOR_TERMS), self.T, 1) @ X


def _split_steps(flow, h, us, ss, chunk):
    """Steps longer than the flow's exact Taylor range split into equal ones (the same input,
    continued): ``(h, us, ss, chunk)``."""
    hmax = flow.max_step()
    if h > hmax * (1 + 1e-12):
        m = math.ceil(h / hmax - 1e-9)
        hs = h / m
        us = (us[:, None] + ss[:, None] * hs * np.arange(m)[None, :]).ravel()
        ss = np.repeat(ss, m)
        h = hs
        chunk = True
    return h, us, ss, chunk


def _propagate(flow, X0, h, us, ss, chunk):
    """The states at the start (``Xs``) and end (``Xe``) of each of the ``K`` steps from
    ``X0`` with the input ``us``, ``ss`` (a chunk of up to CHUNK steps, or one)."""
    K = len(us)
    if chunk:
        P, Ku, Ks = flow.chunk_tables(h)
        K = min(K, CHUNK)
        du = np.zeros(K)
        dsl = np.zeros(K)
        du[1:] = us[1:K] - (us[: K - 1] + ss[: K - 1] * h)
        dsl[1:] = ss[1:K] - ss[: K - 1]
        Xe = P[1 : K + 1] @ X0
        if np.any(du) or np.any(dsl):
            Xe += np.einsum("kjc,j->kc", Ku[:K, :K], du) + np.einsum("kjc,j->kc", Ks[:K, :K], dsl)
        Xs = np.empty((K, NX))
        Xs[0] = X0
        Xs[1:] = Xe[:-1]
        Xs[1:, IU] += du[1:]
        Xs[1:, IS] += dsl[1:]
    else:
        Xe = flow.state_at(X0, h)[None, :]
        Xs = X0[None, :]
        K = 1
    return Xs, Xe, K


# The scalar primitives of event location are the compiled kernel's (one piece for both paths).
def _root(coef: np.ndarray, lo: float, hi: float) -> float:
    """Root of the polynomial sum coef[m] tau^m in [lo, hi] with p(lo) > 0 >= p(hi):
    Newton's method safeguarded by bisection (:func:`hopper_sim.kernel._root`)."""
    return kernel._root(coef, 0, lo, hi)


def _contact(kind: str | None) -> str | None:
    """The contact an impact or release event belongs to (None for others)."""
    return EVENT_IMPACT.get(kind) or EVENT_RELEASE.get(kind)


def _reentry(coef: np.ndarray, h: float, zero: float) -> float | None:
    """For a guard that starts at zero (``coef``: its Taylor coefficients in time): 0.0 if it
    goes negative at once, else the first time in (0, h] at which it returns to zero after
    turning positive; None if it stays positive (:func:`hopper_sim.kernel._reentry`)."""
    tau = kernel._reentry(coef, h, zero)
    return None if tau < 0 else tau


def _hermite_dip(g0, g1, d0, d1, h):
    """Steps whose cubic Hermite interpolant of a positive guard dips to <= 0 inside."""
    return np.array(
        [kernel._hermite_dip(*v, h) for v in zip(g0, g1, d0, d1, strict=True)], dtype=bool
    )


# ---------------------------------------------------------------------------------------------
class HybridSimulator:
    """Stateful hybrid simulation of one hopper; :meth:`run` for batch, :meth:`advance` for
    one zero-order-hold period at a time (the simulator node)."""

    def __init__(self, model: HopperModel, x0, domain: Domain | None = None, t0: float = 0.0):
        self.model = model
        self._flows: dict[tuple, _Flow] = {}
        # Events kept (None: all, for a batch run's trajectory); a long-running simulator
        # (the node) keeps the newest few only: :meth:`advance` returns each period's own.
        self.max_events: int | None = None
        self.reset(x0, domain, t0)

    def reset(self, x0, domain: Domain | None = None, t0: float = 0.0):
        x0 = np.array(x0, dtype=float)
        m = self.model
        # Snap contacts closed to within 1 nm exactly shut (states from an optimizer or a file).
        x0[:3] = m.project(x0[:3], tol=1e-9)
        if domain is None:
            # A closed contact with a velocity into it is the state just before its plastic
            # impact: apply it (else a locked domain would carry the velocity through the stop).
            gaps, rates = m.gaps(x0[:3]), m.gap_rates(x0[3:])
            closing = [c for c in gaps if gaps[c] <= 1e-9 and rates[c] < -1e-12]
            if closing:
                domain, x0[3:] = m.impact_domain(x0[:3], x0[3:], closing, 0.0)
        self.t = float(t0)
        self.X = np.zeros(NX)
        self.X[:6], self.X[I1] = x0, 1.0
        self.domain = (
            m.consistent_domain(x0[:3], x0[3:], 0.0, tol=1e-9) if domain is None else Domain(domain)
        )
        self.t_touchdown: float | None = None
        self.hops = 0
        self.n_apex = 0
        self._rec: list[tuple] = []
        self.events: list[Event] = []
        self._just_fired: str | None = None
        self._record(self.X, self.domain, self.t)

    def flow(self, domain: Domain, kp: float = 0.0, kd: float = 0.0) -> _Flow:
        key = (domain, kp, kd)
        f = self._flows.get(key)
        if f is None:
            f = self._flows[key] = _Flow(self.model, domain, kp, kd)
        return f

    @property
    def x(self) -> np.ndarray:
        return self.X[:6].copy()

    # -- recording ----------------------------------------------------------------------------
    def _record(self, X, domain, t, kp=0.0, kd=0.0):
        """Record one state (X of shape (9,)) or a block (X of shape (K, 9), t of shape K)."""
        X = np.atleast_2d(X)
        self._rec.append(
            (np.atleast_1d(t), X[:, :6].copy(), X[:, IU] - kp * X[:, 1] - kd * X[:, 4], domain)
        )

    def trajectory(self) -> Trajectory:
        if not self._rec:
            return Trajectory(np.zeros(0), np.zeros((0, 6)), np.zeros(0), np.zeros(0, int))
        t = np.concatenate([r[0] for r in self._rec])
        return Trajectory(
            t,
            np.concatenate([r[1] for r in self._rec]),
            np.concatenate([r[2] for r in self._rec]),
            np.concatenate([np.full(len(r[0]), r[3], dtype=int) for r in self._rec]),
            list(self.events),
        )

    # -- public stepping ----------------------------------------------------------------------
    def advance(self, u: float, period: float, record: bool = True) -> list[Event]:
        """Advance ``period`` seconds with constant motor force ``u`` (zero-order hold)."""
        n_ev = len(self.events)
        if self._fast_period(u, period, record):
            return []
        t_end = self.t + period
        while t_end - self.t > 1e-12:
            length = t_end - self.t
            full = abs(length - period) < 1e-12  # cached exponential of the full period
            if full:
                length = period  # the one cache key of the period, not a float near it
            self._segment(length, np.array([u]), np.zeros(1), 0.0, 0.0, record, chunk=full)
        new = self.events[n_ev:]
        if self.max_events is not None and len(self.events) > self.max_events:
            del self.events[: len(self.events) - self.max_events]
        return new

    def _fast_period(self, u: float, h: float, record: bool) -> bool:
        """One full period with nothing near a guard: a single cached exponential (the common
        case of the simulator node). Returns False to fall back to the event-locating path."""
        if self._just_fired is not None:
            return False  # right after an event the state sits on a guard
        # With the new input in X0 the release guards (contact forces) already include it: a
        # contact the new force would release at once has Gs <= tol and takes the event path.
        flow = self.flow(self.domain)
        E = flow.step_matrix(h)
        X0 = self.X
        X0[IU], X0[IS] = u, 0.0
        Xe = E @ X0
        Gs, Ge = flow.R @ X0, flow.R @ Xe
        # A falling robot's apex guard (momentum below zero) is not armed: it cannot cross.
        idle = flow.is_apex & (Gs < -flow.tol)
        if not (np.all((Gs > flow.tol) | idle) and np.all((Ge > 0) | idle)):
            return False
        Ds, De = flow.Rd @ X0, flow.Rd @ Xe
        cand = (Ds < 0) & (De > 0) & ~idle
        if cand.any() and _hermite_dip(Gs[cand], Ge[cand], Ds[cand], De[cand], h).any():
            return False
        self.X = Xe
        self.t += h
        if record:
            self._record(Xe, self.domain, self.t)
        return True

    def run(self, inputs, t_end: float, max_apex: int | None = None, record: bool = True):
        """Simulate until ``t_end`` [s] or the ``max_apex``-th apex; returns the trajectory."""
        passes, mark = 0, self.t  # progress check: 10^4 passes must move time by 1 us
        while t_end - self.t > 1e-12:
            passes += 1
            if passes % 10_000 == 0:
                if self.t - mark < 1e-6:
                    self._stall(t_end)
                mark = self.t
            if max_apex is not None and self.n_apex >= max_apex:
                break
            origin, h = inputs.grid(self.t_touchdown)
            pos = (self.t - origin) / h
            i0 = math.floor(pos + 1e-9)
            off = self.t - (origin + i0 * h)
            if off > 1e-12:  # off the grid after an event: finish the current grid step
                u, s, kp, kd = inputs.values(self.t_touchdown, np.array([i0]))
                u = u + s * off
                length = min(h - off, t_end - self.t)
                self._segment(length, u, s, kp[0], kd[0], record, max_apex)
                continue
            n = min(CHUNK, max(1, math.floor((t_end - self.t) / h + 1e-9)))
            if (t_end - self.t) < h - 1e-12:
                u, s, kp, kd = inputs.values(self.t_touchdown, np.array([i0]))
                self._segment(t_end - self.t, u, s, kp[0], kd[0], record, max_apex)
                continue
            u, s, kp, kd = inputs.values(self.t_touchdown, np.arange(i0, i0 + n))
            same = (kp == kp[0]) & (kd == kd[0])
            n = int(np.argmin(same)) if not same.all() else n
            self._segment(h, u[:n], s[:n], kp[0], kd[0], record, max_apex, chunk=True)
        return self.trajectory()

    def _stall(self, t_end):
        raise RuntimeError(
            f"no progress at t = {self.t:.12f} s (to {t_end} s): 10000 passes moved time by "
            "less than 1 us"
        )

    # -- core ---------------------------------------------------------------------------------
    def _segment(self, h, us, ss, kp, kd, record, max_apex=None, chunk=False):
        """Propagate len(us) steps of length h from the current state; stop at the first event.

        Steps longer than the flow's exact Taylor range are split (same input, continued).
        """
        flow = self.flow(self.domain, kp, kd)
        h, us, ss, chunk = _split_steps(flow, h, us, ss, chunk)
        X0 = self.X.copy()
        X0[IU], X0[IS] = us[0], ss[0]
        if self._contact_changes_at_start(flow, X0, kp, kd, record, max_apex):
            return
        Xs, Xe, K = _propagate(flow, X0, h, us, ss, chunk)
        Gs, Ge = Xs @ flow.R.T, Xe @ flow.R.T
        cross, jump, reentry = self._crossings(flow, Xs, Xe, Gs, Ge, h, K)
        steps_with = np.flatnonzero(cross.any(axis=1) | jump.any(axis=1))
        k_ev = int(steps_with[0]) if len(steps_with) else K
        # Accept the steps before the event.
        if record and k_ev:
            self._record(Xe[:k_ev], self.domain, self.t + h * np.arange(1, k_ev + 1), kp, kd)
        self.t += h * k_ev
        if k_ev == K:
            self.X = Xe[K - 1].copy()
            return
        if jump[k_ev].any():
            g_idx = int(np.flatnonzero(jump[k_ev])[0])
            self._fire(flow, g_idx, Xs[k_ev], kp, kd, record, max_apex)
            return
        self._event_in_step(flow, k_ev, cross, reentry, Xs, Xe, Gs, Ge, h, kp, kd, record, max_apex)

    def _contact_changes_at_start(self, flow, X0, kp, kd, record, max_apex) -> bool:
        """A contact that the new input releases or presses at once, before the state moves:
        fired (True), or nothing to do (False)."""
        # A new input can make a contact force tensile at once: release before moving on.
        g_rel = flow.R[flow.release] @ X0
        if len(g_rel) and g_rel.min() < -1e-9:
            self._fire(flow, flow.release[int(np.argmin(g_rel))], X0, kp, kd, record, max_apex)
            return True
        # ... or press a contact that touches at rest (gap and gap velocity zero): close it.
        if len(flow.impact):
            g = flow.R[flow.impact] @ X0
            gd = flow.Rd[flow.impact] @ X0
            gdd = flow.Rdd[flow.impact] @ X0
            closing = (np.abs(g) <= 1e-9) & (np.abs(gd) <= 1e-9) & (gdd < -1e-9)
            released = _contact(self._just_fired) if self._just_fired in EVENT_RELEASE else None
            if released is not None:  # not the contact that just released (its force was 0)
                closing &= np.array([_contact(flow.kinds[i]) != released for i in flow.impact])
            if closing.any():
                u_now = X0[IU] - kp * X0[1] - kd * X0[4]
                new = self.model.consistent_domain(X0[:3], X0[3:6], u_now, tol=1e-12)
                if new != self.domain:
                    kind = flow.kinds[flow.impact[int(np.flatnonzero(closing)[0])]]
                    self.events.append(
                        Event(
                            self.t,
                            kind,
                            self.domain,
                            new,
                            X0[:6].copy(),
                            X0[:6].copy(),
                            0.0,
                            self.hops,
                        )
                    )
                    self._check_progress()
                    if record:
                        self._record(X0, new, self.t, kp, kd)
                    self.domain = new
                    self._just_fired = kind
                    return True
        return False

    def _crossings(self, flow, Xs, Xe, Gs, Ge, h, K):
        """The guards that cross within each step (``cross``), jump across zero at a grid
        point (``jump``), and the re-entry times of guards that sit at zero (``reentry``)."""
        Ds, De = Xs @ flow.Rd.T, Xe @ flow.Rd.T
        # A guard is armed while positive, or at zero and decreasing (a contact force that
        # starts at exactly zero and turns tensile at once), except the guard that just fired.
        armed = Gs > flow.tol
        at_zero = (np.abs(Gs[0]) <= flow.tol) & (Ds[0] < 0) & flow.is_release
        just_fired, self._just_fired = self._just_fired, None
        if just_fired is not None:
            at_zero &= flow.kinds_arr != just_fired
        # A contact that already closed and released at this very instant stays as it is for
        # this step: where both would follow at once (a force at zero falling while the free
        # gap closes, a degenerate point of the complementarity problem) it would otherwise
        # chatter without time advancing.
        now = [_contact(e.kind) for e in self.events[-4:] if e.t == self.t]
        chatter = {c for c in now if c is not None and now.count(c) >= 2}
        if chatter:
            at_zero &= np.array([_contact(k) not in chatter for k in flow.kinds])
        armed[0] |= at_zero
        cross = armed & (Ge <= 0)
        cand = armed & (Ge > 0) & (Ds < 0) & (De > 0)
        if cand.any():
            ci = np.nonzero(cand)
            cross[ci] = _hermite_dip(Gs[ci], Ge[ci], Ds[ci], De[ci], h)
        # A gap or contact force that sits at zero (a contact just released or closed, an
        # impact that left the ground open) is not armed by its sign, yet it may turn positive
        # and come back within the step (a force reversing each period): find its first
        # return to zero after it left it.
        reentry = {}
        for g_idx in np.flatnonzero((np.abs(Gs[0]) <= flow.tol) & ~armed[0]):
            if flow.kinds[g_idx] == "apex":
                continue
            tau = _reentry(flow.RT[g_idx] @ Xs[0], h, flow.tol[g_idx])
            if tau is None or (tau == 0.0 and _contact(flow.kinds[g_idx]) in chatter):
                continue  # no instant reversal of a contact that chatters (no Zeno loop)
            reentry[int(g_idx)] = tau
            cross[0, g_idx] = True
        # Jump crossings at grid points (a force guard jumping with u).
        jump = np.zeros_like(cross)
        if K > 1:
            jump[1:] = (Ge[:-1] > 0) & (Gs[1:] <= 0)
            # A gap that left zero by less than its tolerance in the first step (a contact
            # released while the other forces already turn to press it back) is not armed by
            # its sign; a gap of an open contact must never end a step below zero.
            cross[1:] |= flow.is_impact & ~armed[1:] & (Ge[1:] < -flow.tol)
        return cross, jump, reentry

    def _event_in_step(
        self, flow, k_ev, cross, reentry, Xs, Xe, Gs, Ge, h, kp, kd, record, max_apex
    ):
        """The earliest event inside step ``k_ev``, fired; or the step accepted when the
        interpolant's alarm was false."""
        best_tau, best_g = None, None
        for g_idx in np.flatnonzero(cross[k_ev]):
            coef = flow.RT[g_idx] @ Xs[k_ev]
            if k_ev == 0 and g_idx in reentry:
                tau = reentry[g_idx]
            elif Gs[k_ev, g_idx] <= 0:
                tau = 0.0
            elif Ge[k_ev, g_idx] <= 0:
                tau = _root(coef, 0.0, h)
            else:  # grazing dip: bracket on a fine grid, confirm exactly
                tau = kernel._scan_root(coef, 0, h)
                if tau < 0:
                    continue
            if best_tau is None or tau < best_tau:
                best_tau, best_g = tau, int(g_idx)
        if best_tau is None:  # false alarm of the interpolant: accept the step
            self.t += h
            self.X = Xe[k_ev].copy()
            if record:
                self._record(Xe[k_ev], self.domain, self.t, kp, kd)
            return
        Xev = flow.state_at(Xs[k_ev], best_tau)
        self.t += best_tau
        self._fire(flow, best_g, Xev, kp, kd, record, max_apex)

    def _check_progress(self):
        """Fail loudly instead of looping if events pile up without time advancing."""
        ev = self.events
        if len(ev) >= 50 and ev[-50].t == self.t:
            kinds = sorted({e.kind for e in ev[-50:]})
            raise RuntimeError(f"50 events at t = {self.t:.9f} s without progress: {kinds}")
        if len(ev) >= 500 and ev[-1].t - ev[-500].t < 1e-6:
            kinds = sorted({e.kind for e in ev[-500:]})
            raise RuntimeError(f"500 events within 1 us at t = {self.t:.9f} s (Zeno): {kinds}")

    def _fire(self, flow: _Flow, g_idx: int, Xev: np.ndarray, kp, kd, record, max_apex):
        """Apply the event of guard g_idx at state Xev (time self.t)."""
        kind = flow.kinds[g_idx]
        m = self.model
        X = Xev.copy()
        u_now = X[IU] - kp * X[1] - kd * X[4]
        before = self.domain
        x_minus = X[:6].copy()
        loss = 0.0
        if record:
            self._record(X, before, self.t, kp, kd)
        if kind in EVENT_IMPACT:
            c = EVENT_IMPACT[kind]
            m.contacts[c].project(X)  # exactly shut
            closing = (*contacts_of(before), c)
            q, qd = X[:3], X[3:6]
            after, qd_plus = m.impact_domain(q, qd, closing, u_now)
            loss = m.kinetic_energy(qd) - m.kinetic_energy(qd_plus)
            X[3:6] = qd_plus
            if kind == "touchdown":
                self.hops += 1
                self.t_touchdown = self.t
        elif kind in EVENT_RELEASE:
            c = EVENT_RELEASE[kind]
            after = domain_of(set(contacts_of(before)) - {c})
        else:  # apex: recorded, no change of domain
            after = before
            if kind == "apex":
                self.n_apex += 1
        self.domain = after
        self.X = X
        self._just_fired = kind
        self.events.append(
            Event(self.t, kind, before, after, x_minus, X[:6].copy(), loss, self.hops)
        )
        self._check_progress()
        if record and (after != before or kind in EVENT_IMPACT):
            self._record(X, after, self.t, kp, kd)


# ---------------------------------------------------------------------------------------------
def apex_state(model: HopperModel, clearance: float) -> np.ndarray:
    """Rest state at an apex of the given foot clearance [m]: springs relaxed, all at rest."""
    p = model.params
    return np.array([clearance + p.l_leg, 0.0, 0.0, 0.0, 0.0, 0.0])


def simulate(model: HopperModel, x0, inputs, t_end: float, domain=None, max_apex=None):
    """Batch simulation from ``x0`` (q, q') with the given input; returns a Trajectory."""
    sim = HybridSimulator(model, x0, domain)
    return sim.run(inputs, t_end, max_apex=max_apex)

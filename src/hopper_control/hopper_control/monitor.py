"""Poincare monitor, ROS-free: the apex return map estimated from measured hops.

At every apex the section state ``s_k`` (by default the apex body height ``z_b``; optionally
more coordinates) is recorded. Over a sliding window of consecutive pairs the affine map
``s_{k+1} = J s_k + c`` is fitted by least squares; the fixed point is ``(I - J)^-1 c``.

Conditioning: near the fixed point consecutive apexes barely differ, so the regressor
``[s_k, 1]`` becomes rank deficient. The estimate is reported valid only when the window's
spread in every section coordinate exceeds ``min_spread`` and the regressor's condition number
stays below ``max_condition``; the transient after the start (an initial apex off the target)
and small deliberate perturbations (the simulator's Perturb service) provide that spread. A
small ridge term keeps the solve finite meanwhile.

Noise: a spread that is only sensor noise passes those two tests and still says nothing about
the map (a fit of noise on noise gives any slope; on a robot that hops on its cycle the apex
estimates scatter by a few tenths of a millimetre). So the fit also reports its standard error,
the largest of the Jacobian's entries in spread-scaled coordinates (``D^-1 J D``, D the
spread: dimensionless, and its eigenvalues are those of J), from the residuals of the fit; the
estimate is valid only while that stays below ``max_standard_error``.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from hopper_description.metrics import HopWork
from hopper_description.model import STATE_NAMES
from hopper_description.model import S as IDX

KICK_MATCH = 0.02  # [s] a perturbation this close to an apex was applied at that apex
# Coordinates a section may use (z_b' is fixed by the zero momentum of the apex), and the
# controller's own state that a regulated loop adds: the apex regulator's integral before its
# update at the apex (given to :meth:`PoincareMonitor.on_apex` with ``extra``).
STATE_COORDINATES = ("z_b", "y", "delta", "yd", "deltad")
REGULATOR = "regulator_integral"
SECTION_COORDINATES = (*STATE_COORDINATES, REGULATOR)
# Defaults of the validity rule (the monitor node's parameters start from them).
MIN_SPREAD = 2e-4  # [m] apex spread in every section coordinate
MAX_STANDARD_ERROR = 0.1  # of the spread-scaled Jacobian's entries (dimensionless)


@dataclass
class MonitorReport:
    hop_index: int
    section_state: np.ndarray
    fixed_point: np.ndarray
    jacobian: np.ndarray
    eigenvalues: np.ndarray
    max_modulus: float
    valid: bool
    condition_number: float
    standard_error: float
    samples_used: int
    apex_height: float
    apex_clearance: float
    apex_error: float
    energy: float
    energy_change: float
    peak_force: float
    mechanical_work: float


class PoincareMonitor:
    def __init__(
        self,
        target_clearance: float,
        window: int = 12,
        min_spread: float = MIN_SPREAD,
        max_condition: float = 1e6,
        max_standard_error: float = MAX_STANDARD_ERROR,
        section: tuple[str, ...] = ("z_b",),
    ):
        bad = [n for n in section if n not in SECTION_COORDINATES]
        if bad or not section:
            raise ValueError(
                f"parameter 'section': {bad or section!r} not in {list(SECTION_COORDINATES)}"
            )
        self.section = tuple(section)
        self.target = target_clearance
        self.window = window
        self.min_spread = min_spread
        self.max_condition = max_condition
        self.max_standard_error = max_standard_error
        self.samples: deque = deque(maxlen=window + 1)
        self.kicked: deque = deque(maxlen=window + 1)  # the state was kicked at that apex
        self.times: deque = deque(maxlen=window + 1)
        self._pending_kicks: list[float] = []
        self._last_energy: float | None = None
        self.work = HopWork()
        self.last: MonitorReport | None = None

    def on_sample(self, u: float, yd: float, dt: float):
        """Per control period: accumulate the hop's peak force and mechanical work."""
        self.work.add(u, yd, dt)

    def on_perturbation(self, t: float):
        """A deliberate kick of the state at the apex at time ``t`` [s] (a known input): the
        apex pairs that start or end there are not samples of the map (taken as ones, the
        kick enters the fit as noise on the regressor and biases the estimate toward zero)."""
        if self.times and abs(self.times[-1] - t) <= KICK_MATCH:
            self.kicked[-1] = True
        else:
            self._pending_kicks.append(t)

    def on_apex(
        self,
        hop_index: int,
        x,
        clearance: float,
        energy: float,
        t: float = float("nan"),
        extra: dict | None = None,
        work: tuple[float, float] | None = None,
    ) -> MonitorReport:
        """At an apex: ``x`` the (6,) state, ``clearance`` the foot clearance [m], ``energy``
        the mechanical energy [J], ``t`` its time [s] (to match perturbations), ``extra`` the
        section's coordinates that are not the robot's state (the regulator's integral),
        ``work`` the hop's (peak force [N], mechanical work [J]) when closed elsewhere (the
        estimator's hop message; else what :meth:`on_sample` accumulated)."""
        x = np.asarray(x, float)
        s = np.array(
            [x[STATE_NAMES.index(n)] if n in STATE_COORDINATES else float(extra[n])
             for n in self.section]
        )  # fmt: skip
        apex_height = x[IDX.Z_B]
        kicked = any(abs(k - t) <= KICK_MATCH for k in self._pending_kicks)
        self._pending_kicks = [k for k in self._pending_kicks if k > t + KICK_MATCH]
        self.samples.append(s)
        self.kicked.append(kicked)
        self.times.append(t)
        S = np.array(self.samples)
        n = S.shape[1]
        J = np.full((n, n), np.nan)
        fp = np.full(n, np.nan)
        eig = np.full(n, np.nan, dtype=complex)
        # A kicked apex's recorded state may hold part of the kick (the estimate at the apex
        # sample can already see it): neither pair that touches it samples the map.
        k = np.array(self.kicked, bool)
        start = ~(k[:-1] | k[1:])
        cond, se, valid, used = float("inf"), float("inf"), False, int(start.sum())
        if used >= n + 2:
            X = np.hstack([S[:-1][start], np.ones((used, 1))])
            Y = S[1:][start]
            spread = np.ptp(X[:, :n], axis=0)
            scale = np.maximum(spread, 1e-12)
            Xs = X.copy()
            Xs[:, :n] = (X[:, :n] - X[:, :n].mean(axis=0)) / scale
            cond = float(np.linalg.cond(Xs))
            ridge = 1e-9
            A = np.linalg.solve(X.T @ X + ridge * np.eye(n + 1), X.T @ Y)  # (n+1, n)
            J = A[:n].T
            # Standard errors (used >= n + 2 leaves a residual degree of freedom). The centred
            # columns are orthogonal to the intercept, so the slopes' block of the inverse
            # normal matrix is that of the centred, spread-scaled regressor alone.
            var = np.sum((Y - X @ A) ** 2, axis=0) / (used - n - 1)  # (n,) per output
            try:
                Pc = np.diag(np.linalg.inv(Xs[:, :n].T @ Xs[:, :n]))
                se = float(np.max(np.sqrt(np.outer(var, Pc)) / scale[:, None]))
            except np.linalg.LinAlgError:
                pass
            c = A[n]
            eig = np.linalg.eigvals(J)
            try:
                fp = np.linalg.solve(np.eye(n) - J, c)
            except np.linalg.LinAlgError:
                pass
            valid = bool(
                np.all(spread > self.min_spread)
                and cond < self.max_condition
                and se < self.max_standard_error
            )
        de = 0.0 if self._last_energy is None else energy - self._last_energy
        peak, work = self.work.close() if work is None else work
        self._last_energy = energy
        rep = MonitorReport(
            hop_index=hop_index,
            section_state=s,
            fixed_point=fp,
            jacobian=J,
            eigenvalues=eig,
            max_modulus=float(np.max(np.abs(eig))) if np.all(np.isfinite(eig)) else float("nan"),
            valid=valid,
            condition_number=cond,
            standard_error=se,
            samples_used=max(0, used),
            apex_height=float(apex_height),
            apex_clearance=float(clearance),
            apex_error=float(clearance - self.target),
            energy=float(energy),
            energy_change=float(de),
            peak_force=peak,
            mechanical_work=work,
        )
        self.last = rep
        return rep

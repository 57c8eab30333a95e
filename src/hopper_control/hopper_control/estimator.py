"""Phase (domain) estimator of the hopper, ROS-free: a filter over the hybrid dynamics.

A bank of Kalman filters, one per domain, each with the domain's exact discrete flow (the
model's augmented flow over one control period with the measured motor force). Every period,
each filter predicts from the common estimate (projected onto its domain's contacts, which is
the plastic impact for a newly closed contact), is corrected by the measurement, and scores its
innovation likelihood. The domain with the highest posterior (likelihoods times a sticky
transition prior, plus a physical-consistency check of the contact forces and gaps) wins and its
estimate becomes the common one. This works with every measured subset: with the series spring
measured the foot height is (nearly) observed; without it, the foot's state is inferred from the
body's motion through the model.

Events: touchdown, liftoff, unlock, lock from domain changes (with a minimum dwell, the
hysteresis), apex where the estimated total momentum crosses zero going down in flight.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from hopper_description.model import BOTTOM, GROUND, STOP, Domain, HopperModel, contacts_of

DOMAINS = tuple(Domain)
TENSILE_N = 1.0  # [N] contact forces below -TENSILE_N count against a domain
EVENT_NAMES = ("touchdown", "liftoff", "unlock", "lock", "apex", "bottom_strike", "bottom_release")

# The state of the filter between periods, in two arrays (what a compiled period reads and
# writes), slot by slot. Floats: the estimate, the times of the last touchdown and lift-off,
# of the candidate domain's first win, the momentum of the last period, the last flight
# estimate of the foot (time, height, velocity), the posterior weight of each domain. A time
# or value not known yet is NaN.
F_X, F_T_TOUCHDOWN, F_T_LIFTOFF, F_CANDIDATE_T, F_P_PREV = 0, 6, 7, 8, 9
F_FLIGHT_T, F_FLIGHT_Z, F_FLIGHT_V, F_WEIGHTS = 10, 11, 12, 13
# Integers: the domain (its index in DOMAINS), the candidate domain and its wins in a row, the
# hop count, whether the next apex is armed, the domain before the period, its events (bits
# in EVENT_ORDER).
I_DOMAIN, I_CANDIDATE, I_CANDIDATE_COUNT, I_HOP_INDEX, I_APEX_ARMED = 0, 1, 2, 3, 4
I_PREV_DOMAIN, I_EVENTS, I_SIZE = 5, 6, 7
# The period's outputs besides the state.
O_TIME_TO_TOUCHDOWN, O_FOOT_HEIGHT, O_GROUND_FORCE, O_HARDSTOP_FORCE, O_ENERGY, O_SIZE = range(6)
# The configuration's scalars.
C_LOG_STAY, C_LOG_MOVE, C_MIN_FLIGHT, C_PERIOD, C_FOOT_OFFSET, C_MIN_DWELL = range(6)
C_ENERGY_0, C_SIZE = 6, 7
# The columns of a domain's row: stance, locked, at the bottom, its number of contacts, the
# index among them of the ground and of the stop (or the bottom: the same force, the other
# sign), -1 where it has none.
D_STANCE, D_LOCKED, D_BOTTOM, D_CONTACTS, D_GROUND_AT, D_STOP_AT = range(6)
# The events in the order a period reports them (the apex after the domain's change).
EVENT_ORDER = ("touchdown", "liftoff", "unlock", "lock", "bottom_strike", "bottom_release", "apex")
E_TOUCHDOWN, E_LIFTOFF, E_UNLOCK, E_LOCK, E_BOTTOM_STRIKE, E_BOTTOM_RELEASE, E_APEX = range(7)


@dataclass
class EstimatorConfig:
    period: float = 1e-3  # [s] control period
    pos_std: tuple[float, float, float] = (5e-5, 5e-6, 5e-5)  # [m] of z_b, y, delta
    vel_std: tuple[float, float, float] = (5e-3, 5e-4, 5e-3)  # [m/s]
    measured_pos: tuple[bool, bool, bool] = (True, True, True)
    measured_vel: tuple[bool, bool, bool] = (True, True, True)
    accel_std: float = 2.0  # [m/s^2] process noise (unmodelled forces)
    stay_prob: float = 0.98  # prior probability of staying in a domain per period
    min_dwell: int = 1  # periods a new domain must win before it is accepted (hysteresis)
    min_flight: float = 0.03  # [s] a stance sooner than this after a lift-off is the same hop
    predict_periods: int = 8  # how far ahead a touchdown is predicted [periods]


@dataclass(slots=True)
class EstimatorOutput:
    t: float
    domain: Domain
    confidence: float
    x: np.ndarray  # (6,) q, q'
    hop_index: int
    time_since_touchdown: float
    time_to_touchdown: float  # [s] predicted in flight (NaN: in stance, or not within reach)
    foot_height: float
    ground_force: float
    hardstop_force: float
    energy: float
    events: list[tuple[str, Domain, Domain]] = field(default_factory=list)


class _TimeSlot:
    """A time [s] of the filter's float state as an attribute: NaN there reads as None."""

    def __init__(self, slot: int):
        self.slot = slot

    def __get__(self, est, owner=None):
        if est is None:
            return self
        t = est._fs[self.slot]
        return None if math.isnan(t) else float(t)

    def __set__(self, est, t: float | None):
        est._fs[self.slot] = math.nan if t is None else t


class PhaseEstimator:
    """Feed one measurement per control period with :meth:`update`.

    Each domain's filter runs with its steady-state gain (the domains are LTI with fixed
    noise), so a period costs a few small matrix-vector products per domain.
    """

    def __init__(
        self, model: HopperModel, config: EstimatorConfig | None = None, compiled: bool = True
    ):
        """``compiled``: the period compiled (numba); False runs the same source in Python."""
        self.model = model
        self.cfg = cfg = config or EstimatorConfig()
        h = cfg.period
        rows, std = [], []
        for i in range(3):
            if cfg.measured_pos[i]:
                r = np.zeros(6)
                r[i] = 1.0
                rows.append(r)
                std.append(cfg.pos_std[i])
        for i in range(3):
            if cfg.measured_vel[i]:
                r = np.zeros(6)
                r[3 + i] = 1.0
                rows.append(r)
                std.append(cfg.vel_std[i])
        H = self._H = np.array(rows)
        R = np.diag(np.square(std))
        self._mask = np.concatenate([cfg.measured_pos, cfg.measured_vel])
        self._f = {}
        for d in DOMAINS:
            Ab, Lb = model.augmented_flow(d)
            E = scipy.linalg.expm(Ab * h)
            T, t0 = model.domain_projection(d)
            F = E[:6, :6] @ T  # project onto the domain, then flow one period
            g_u = E[:6, 6]
            g_0 = E[:6, 8] + E[:6, :6] @ t0
            Qc = np.zeros((6, 6))
            Qc[3:, 3:] = cfg.accel_std**2 * np.eye(3)
            Q = T @ (E[:6, :6] @ Qc @ E[:6, :6].T * h) @ T.T + 1e-14 * np.eye(6)
            P = np.eye(6) * 1e-6
            for _ in range(400):  # steady-state Riccati iteration
                Pp = F @ P @ F.T + Q
                S = H @ Pp @ H.T + R
                K = Pp @ H.T @ np.linalg.inv(S)
                P = T @ ((np.eye(6) - K @ H) @ Pp) @ T.T
            S_inv = np.linalg.inv(S)
            const = -0.5 * (np.linalg.slogdet(S)[1] + len(std) * math.log(2 * math.pi))
            self._f[d] = (F, g_u, g_0, K, S_inv, const, T, t0, Lb)
        # Stacked over the domains for one vectorized update per period.
        ds = DOMAINS
        self._Fs = np.array([self._f[d][0] for d in ds])
        self._gus = np.array([self._f[d][1] for d in ds])
        self._g0s = np.array([self._f[d][2] for d in ds])
        self._Ks = np.array([self._f[d][3] for d in ds])
        self._Sis = np.array([self._f[d][4] for d in ds])
        self._consts = np.array([self._f[d][5] for d in ds])
        self._Ts = np.array([self._f[d][6] for d in ds])
        self._t0s = np.array([self._f[d][7] for d in ds])
        Lpad = np.zeros((len(ds), 2, 9))
        Lmask = np.zeros((len(ds), 2), bool)
        for i, d in enumerate(ds):
            Lb = self._f[d][8]
            Lpad[i, : len(Lb)] = Lb
            Lmask[i, : len(Lb)] = True
        self._Lpad, self._Lmask = Lpad, Lmask
        # Gaps of ground, stop and bottom as one affine map of q; a contact a domain leaves
        # open is penalized when its gap is closed beyond a tolerance (penetration).
        cs = [model.contacts[c] for c in (GROUND, STOP, BOTTOM)]
        self._gap_rows = np.array([c.row for c in cs]).T
        self._gap_offsets = np.array([c.offset for c in cs])
        self._gap_open = np.array([[c.name not in contacts_of(d) for c in cs] for d in ds])
        self._gap_tol = np.array([2e-3, 2e-4, 2e-4])  # [m]
        self._fuse(H)
        ground = model.contacts[GROUND]
        self._foot_row, self._foot_offset = ground.row, ground.offset
        # Touchdown prediction in flight: the foot's gap after j = 1..J periods of the flight's
        # exact flow with the force held, as rows on (x, u, du/dt, 1) (zero for a stance).
        J = cfg.predict_periods
        self._gap_ahead = np.zeros((len(DOMAINS), J, 9))
        for i, d in enumerate(DOMAINS):
            if d.stance:
                continue
            Ab, _ = model.augmented_flow(d)
            E = scipy.linalg.expm(Ab * h)
            Ej = np.eye(9)
            for j in range(J):
                Ej = E @ Ej
                self._gap_ahead[i, j] = ground.gap_row() @ Ej
        self._tables(model)
        self._period = compiled_period() if compiled else estimator_period
        self.reset()

    def _fuse(self, H: np.ndarray):
        """Every linear step of a period for all domains as one matrix on
        ``v = (x, u, z, 1)``: per domain the updated state (6 rows), the whitened innovation
        (nz rows: its squared norm is the Mahalanobis term of the likelihood), the contact
        forces (2 rows) and the three gaps of the updated state (3 rows)."""
        nd, nz = len(DOMAINS), H.shape[0]
        nv = 6 + 1 + nz + 1
        self._rows = 6 + nz + 2 + 3
        W = np.zeros((nd, self._rows, nv))
        for i in range(nd):
            F, gu, g0, K = self._Fs[i], self._gus[i], self._g0s[i], self._Ks[i]
            T, t0 = self._Ts[i], self._t0s[i]
            pred = np.zeros((6, nv))  # x_pred = F x + g_u u + g_0
            pred[:, :6], pred[:, 6], pred[:, -1] = F, gu, g0
            innov = -H @ pred  # nu = z - H x_pred
            innov[:, 7 : 7 + nz] += np.eye(nz)
            upd = T @ (pred + K @ innov)  # x_upd = T (x_pred + K nu) + t0
            upd[:, -1] += t0
            L = np.linalg.cholesky(self._Sis[i])  # nu^T S^-1 nu = |L^T nu|^2
            Lb = self._Lpad[i]  # lambda = Lb[:, :6] x_upd + Lb[:, 6] u + Lb[:, 8]
            lam = Lb[:, :6] @ upd
            lam[:, 6] += Lb[:, 6]
            lam[:, -1] += Lb[:, 8]
            gaps = self._gap_rows.T @ upd[:3]
            gaps[:, -1] += self._gap_offsets
            # Penalty rows, > 0 where violated: tensile force beyond TENSILE_N in units of it,
            # penetration beyond the tolerance in units of half of it.
            lam_pen = -lam / TENSILE_N
            lam_pen[:, -1] -= 1.0
            tol = self._gap_tol[:, None]
            gap_pen = -gaps / (0.5 * tol)
            gap_pen[:, -1] -= 2.0
            W[i] = np.vstack([upd, L.T @ innov, lam_pen, gap_pen])
        self._W = W.reshape(nd * self._rows, nv)
        # Which penalty rows count: the domain's contact forces, the gaps it leaves open.
        self._pen_mask = np.hstack([self._Lmask, self._gap_open]).astype(float)
        self._v = np.zeros(nv)
        self._v[-1] = 1.0
        self._nz = nz
        self._log_stay = math.log(self.cfg.stay_prob)
        self._log_move = math.log((1 - self.cfg.stay_prob) / (nd - 1))

    def reset(self, x0=None, domain: Domain = Domain.FLIGHT_LOCKED):
        fs, ist = self._fs, self._ist
        fs[:] = 0.0
        ist[:] = 0
        self._started = x0 is not None
        if x0 is not None:
            fs[F_X : F_X + 6] = np.asarray(x0, float)[:6]
        ist[I_DOMAIN] = ist[I_CANDIDATE] = DOMAINS.index(Domain(domain))
        fs[F_CANDIDATE_T] = 0.0
        fs[F_WEIGHTS + ist[I_DOMAIN]] = 1.0
        # None of these yet: NaN (every comparison with it is False, as the rules need)
        fs[F_T_TOUCHDOWN] = fs[F_T_LIFTOFF] = fs[F_P_PREV] = fs[F_FLIGHT_T] = math.nan
        ist[I_APEX_ARMED] = 1  # one apex per flight: re-armed at lift-off

    # -- the state, named ---------------------------------------------------------------------
    @property
    def x(self) -> np.ndarray | None:
        """The estimated state (q, q') [m, m/s] (a view: copy to keep it); None before the
        first sample."""
        return self._fs[F_X : F_X + 6] if self._started else None

    @x.setter
    def x(self, value):
        self._fs[F_X : F_X + 6] = value
        self._started = True

    @property
    def domain(self) -> Domain:
        return DOMAINS[self._ist[I_DOMAIN]]

    @property
    def hop_index(self) -> int:
        return int(self._ist[I_HOP_INDEX])

    # [s] of the last detected touchdown and lift-off, None before the first
    t_touchdown = _TimeSlot(F_T_TOUCHDOWN)
    _t_liftoff = _TimeSlot(F_T_LIFTOFF)

    @property
    def _apex_armed(self) -> bool:
        return bool(self._ist[I_APEX_ARMED])

    @_apex_armed.setter
    def _apex_armed(self, armed: bool):
        self._ist[I_APEX_ARMED] = int(armed)

    # -- main ---------------------------------------------------------------------------------
    def predict(self, u: float):
        """A period without a measurement (a sample lost on the way): propagate the estimate
        through the current domain's flow, so the next update starts at the right time."""
        if not self._started or not math.isfinite(u):
            return
        i = self._ist[I_DOMAIN]
        self.x = self._Fs[i] @ self.x + self._gus[i] * u + self._g0s[i]

    def update(self, t: float, pos, vel, u: float) -> EstimatorOutput:
        """One period: measured positions/velocities (NaN where not measured), and the motor
        force u that acted during the period that just ended."""
        p, v = self._pos, self._vel
        p[:], v[:] = pos, vel
        if not self._started:  # first sample: start from the measurement
            x = np.zeros(6)
            x[self._meas] = np.concatenate([p, v])[self._meas]
            self.x = x
        self._period(
            t, p, v, u, self._meas, self._W, self._consts, self._pen_mask, self._Lpad,
            self._gap_ahead, self._foot_row, self._mom_row, self._energy_Q, self._energy_g,
            self._dom, self._c, self._v, self._res, self._work, self._fs, self._ist, self._out,
        )  # fmt: skip
        return self._output(t)

    def _output(self, t: float) -> EstimatorOutput:
        fs, ist, o = self._fs.tolist(), self._ist.tolist(), self._out.tolist()  # Python numbers
        i = ist[I_DOMAIN]
        d = DOMAINS[i]
        events = []
        bits = ist[I_EVENTS]
        if bits:
            a = DOMAINS[ist[I_PREV_DOMAIN]]
            for k, name in enumerate(EVENT_ORDER):
                if bits >> k & 1:
                    events.append((name, d, d) if k == E_APEX else (name, a, d))
        return EstimatorOutput(
            t,
            d,
            fs[F_WEIGHTS + i],
            self._fs[F_X : F_X + 6].copy(),
            ist[I_HOP_INDEX],
            t - fs[F_T_TOUCHDOWN],  # NaN before the first touchdown
            o[O_TIME_TO_TOUCHDOWN],
            o[O_FOOT_HEIGHT],
            o[O_GROUND_FORCE],
            o[O_HARDSTOP_FORCE],
            o[O_ENERGY],
            events,
        )

    def _tables(self, model: HopperModel):
        """What :func:`estimator_period` reads: each domain's contacts as numbers, the scalars
        of the configuration, and its state and work arrays."""
        cfg = self.cfg
        self._dom = np.zeros((len(DOMAINS), 6), np.int64)
        for i, d in enumerate(DOMAINS):
            cs = contacts_of(d)
            self._dom[i] = (
                d.stance,
                d.locked,
                BOTTOM in cs,
                len(cs),
                cs.index(GROUND) if GROUND in cs else -1,
                cs.index(STOP) if STOP in cs else (cs.index(BOTTOM) if BOTTOM in cs else -1),
            )
        self._c = np.zeros(C_SIZE)
        self._c[C_LOG_STAY], self._c[C_LOG_MOVE] = self._log_stay, self._log_move
        self._c[C_MIN_FLIGHT], self._c[C_PERIOD] = cfg.min_flight, cfg.period
        self._c[C_FOOT_OFFSET], self._c[C_MIN_DWELL] = self._foot_offset, cfg.min_dwell
        self._energy_Q, self._energy_g, self._c[C_ENERGY_0] = model.energy_form
        self._mom_row = np.ascontiguousarray(model.M[0])
        self._meas = np.flatnonzero(self._mask).astype(np.int64)
        self._res = np.zeros(self._W.shape[0])
        self._work = np.zeros(len(DOMAINS) + cfg.predict_periods)
        self._fs = np.zeros(F_WEIGHTS + len(DOMAINS))
        self._ist = np.zeros(I_SIZE, np.int64)
        self._out = np.zeros(O_SIZE)
        self._pos, self._vel = np.zeros(3), np.zeros(3)


class SampleEstimator:
    """The estimator as the robot interface feeds it: one call per received sample.

    * The filter is built at the first sample, for the measured subset it shows (NaN = not
      measured) and starts from its positions.
    * The same sample again (a lockstep resend, within a quarter period) returns the previous
      output without a second filter period (that would put the estimate a period ahead).
    * A gap of 2-100 periods (samples lost in transport) is bridged by prediction with the last
      force; time going back (a simulator reset, a board reboot) starts the filter anew.
    * A NaN motor force is taken as zero.
    """

    def __init__(self, model: HopperModel, config: EstimatorConfig | None = None):
        self.model = model
        self.cfg = config or EstimatorConfig()
        self.est: PhaseEstimator | None = None
        self.last: EstimatorOutput | None = None
        self._t_last: float | None = None
        self.counts = {"samples": 0, "events": 0, "predicted": 0, "resent": 0, "restarts": 0}
        self._built: dict[tuple, PhaseEstimator] = {}  # measured subset -> a filter bank

    def warm(self, measured_pos, measured_vel):
        """Build the filter bank of a measured subset ahead (tens of milliseconds), so that
        the first sample of a robot that measures it costs one period, not the build."""
        key = (tuple(bool(v) for v in measured_pos), tuple(bool(v) for v in measured_vel))
        if key not in self._built:
            cfg = dataclasses.replace(self.cfg, measured_pos=key[0], measured_vel=key[1])
            self._built[key] = PhaseEstimator(self.model, cfg)

    def update(self, t: float, pos, vel, u: float) -> tuple[EstimatorOutput, bool]:
        """(output, repeated): ``repeated`` when the sample was the previous one again."""
        period = self.cfg.period
        if self._t_last is not None and self.last is not None:
            if abs(t - self._t_last) < 0.25 * period:
                self.counts["resent"] += 1
                return self.last, True
            if t < self._t_last:
                self.est, self._t_last = None, None
                self.counts["restarts"] += 1
        pos, vel = np.asarray(pos, float), np.asarray(vel, float)
        if self.est is None:
            key = (
                tuple(bool(v) for v in np.isfinite(pos)),
                tuple(bool(v) for v in np.isfinite(vel)),
            )
            self.warm(*key)
            self.est = self._built[key]  # (reset below: a restart reuses it)
            x0 = np.zeros(6)
            x0[:3] = np.where(np.isfinite(pos), pos, 0.0)
            self.est.reset(x0)
        u = u if math.isfinite(u) else 0.0
        if self._t_last is not None:
            gap = round((t - self._t_last) / period)
            if 2 <= gap <= 100:
                for _ in range(gap - 1):
                    self.est.predict(u)
                self.counts["predicted"] += gap - 1
        self._t_last = t
        out = self.est.update(t, pos, vel, u)
        self.counts["samples"] += 1
        self.counts["events"] += len(out.events)
        self.last = out
        return out, False


# One period of the filter as a plain function of numbers and arrays: the estimator calls it
# compiled (:func:`compiled_period`), a study compiles the touchdown rules below into its loop.
def estimator_period(
    t, pos, vel, u, meas, W, consts, pen_mask, Lpad, gap_ahead, foot_row, mom_row, energy_Q,
    energy_g, dom, c, v, res, work, fs, ist, out,
):  # fmt: skip
    """One period at time ``t`` [s] on the sample (``pos`` [m], ``vel`` [m/s], the measured
    coordinates ``meas`` of the six) and the force ``u`` [N] that acted: every domain's
    filter step (the fused rows ``W`` on ``v = (x, u, z, 1)`` into ``res``), the winning
    domain with its hysteresis and events, the apex, and the outputs (``out``, O_*). The
    state is ``fs`` (F_*) and ``ist`` (I_*); ``work`` holds the likelihoods and the gaps
    ahead. A sample with a NaN keeps the estimate (outputs with zero force)."""
    nd = consts.shape[0]
    rows = W.shape[0] // nd
    nz, nv = meas.shape[0], v.shape[0]
    ist[I_EVENTS] = 0
    ist[I_PREV_DOMAIN] = ist[I_DOMAIN]
    ok = math.isfinite(u)
    for j in range(nz):
        k = meas[j]
        zj = pos[k] if k < 3 else vel[k - 3]
        ok = ok and math.isfinite(zj)
        v[7 + j] = zj
    if ok:
        for i in range(6):
            v[i] = fs[F_X + i]
        v[6] = u
        for r in range(W.shape[0]):
            acc = 0.0
            for j in range(nv):
                acc += W[r, j] * v[j]
            res[r] = acc
        best = _winner(res, rows, nz, consts, pen_mask, c, work, fs, ist)
        _hysteresis(best, t, dom, c, fs, ist)
        d = ist[I_DOMAIN]
        for i in range(6):
            fs[F_X + i] = res[d * rows + i]
        if not dom[d, D_STANCE] and not dom[best, D_STANCE]:  # not while a touchdown is pending
            zf = _dot3(foot_row, fs, F_X) + c[C_FOOT_OFFSET]
            if zf >= 0.0:  # the last flight estimate with the foot still above the ground
                fs[F_FLIGHT_T], fs[F_FLIGHT_Z] = t, zf
                fs[F_FLIGHT_V] = _dot3(foot_row, fs, F_X + 3)
        # Apex: total momentum crosses zero going down, in flight; once per flight (a robot
        # held at rest crosses zero momentum with every noise sample).
        p_now = _dot3(mom_row, fs, F_X + 3)
        if ist[I_APEX_ARMED] and not dom[d, D_STANCE] and fs[F_P_PREV] > 0.0 >= p_now:
            ist[I_EVENTS] |= 1 << E_APEX
            ist[I_APEX_ARMED] = 0
        fs[F_P_PREV] = p_now
    else:
        u = 0.0
    _outputs(t, u, Lpad, gap_ahead, foot_row, energy_Q, energy_g, dom, c, work, fs, ist, out)


def _dot3(row, a, at):
    return row[0] * a[at] + row[1] * a[at + 1] + row[2] * a[at + 2]


def _winner(res, rows, nz, consts, pen_mask, c, work, fs, ist):
    """The domain of the highest posterior (innovation likelihood, the physical-consistency
    penalties, the sticky prior); the domains' weights into ``fs``."""
    nd = consts.shape[0]
    cur = ist[I_DOMAIN]
    best = 0
    for d in range(nd):
        base = d * rows
        s = 0.0
        for j in range(nz):
            s += res[base + 6 + j] * res[base + 6 + j]
        ll = consts[d] - 0.5 * s
        pen = 0.0
        for j in range(pen_mask.shape[1]):
            pen += min(max(res[base + 6 + nz + j], 0.0), 50.0) * pen_mask[d, j]
        ll -= pen
        ll += c[C_LOG_MOVE]
        if d == cur:
            ll += c[C_LOG_STAY] - c[C_LOG_MOVE]
        work[d] = ll
        if ll > work[best]:
            best = d
    total = 0.0
    for d in range(nd):
        w = math.exp(work[d] - work[best])
        fs[F_WEIGHTS + d] = w
        total += w
    for d in range(nd):
        fs[F_WEIGHTS + d] /= total
    return best


def _hysteresis(best, t, dom, c, fs, ist):
    """A new domain must win ``min_dwell`` periods in a row before it is the domain."""
    if best == ist[I_DOMAIN]:
        ist[I_CANDIDATE], ist[I_CANDIDATE_COUNT] = best, 0
        return
    if best == ist[I_CANDIDATE]:
        ist[I_CANDIDATE_COUNT] += 1
    else:
        ist[I_CANDIDATE], ist[I_CANDIDATE_COUNT] = best, 1
        fs[F_CANDIDATE_T] = t
    if ist[I_CANDIDATE_COUNT] >= c[C_MIN_DWELL]:
        _transition(ist[I_DOMAIN], best, t, dom, c, fs, ist)
        ist[I_DOMAIN], ist[I_CANDIDATE_COUNT] = best, 0


def _transition(a, b, t, dom, c, fs, ist):
    """The events of the change from domain ``a`` to ``b`` at ``t`` [s]."""
    ev = 0
    if not dom[a, D_STANCE] and dom[b, D_STANCE]:
        # Back on the ground right after a lift-off (NaN: none yet): the lift-off was the
        # shock of an internal impact, not a flight. Same hop, no time reset.
        if not t - fs[F_T_LIFTOFF] < c[C_MIN_FLIGHT]:
            ist[I_HOP_INDEX] += 1
            # The touchdown happened before the dwell confirmed it: extrapolate the last
            # flight estimate of the foot to the ground, within the periods since then.
            t_td = fs[F_CANDIDATE_T]
            if not math.isnan(fs[F_FLIGHT_T]):
                t_td = touchdown_time(fs[F_FLIGHT_T], fs[F_FLIGHT_Z], fs[F_FLIGHT_V], t, t_td)
            fs[F_T_TOUCHDOWN] = t_td
            ev |= 1 << E_TOUCHDOWN
    if dom[a, D_STANCE] and not dom[b, D_STANCE]:
        fs[F_T_LIFTOFF] = t
        ist[I_APEX_ARMED] = 1
        ev |= 1 << E_LIFTOFF
    if dom[a, D_LOCKED] and not dom[b, D_LOCKED]:
        ev |= 1 << E_UNLOCK
    if not dom[a, D_LOCKED] and dom[b, D_LOCKED]:
        ev |= 1 << E_LOCK
    if not dom[a, D_BOTTOM] and dom[b, D_BOTTOM]:
        ev |= 1 << E_BOTTOM_STRIKE
    if dom[a, D_BOTTOM] and not dom[b, D_BOTTOM]:
        ev |= 1 << E_BOTTOM_RELEASE
    ist[I_EVENTS] |= ev


def _outputs(t, u, Lpad, gap_ahead, foot_row, energy_Q, energy_g, dom, c, work, fs, ist, out):
    """The contact forces, foot height, energy and predicted touchdown of the estimate."""
    d = ist[I_DOMAIN]
    ground, hardstop = 0.0, 0.0
    for r in range(dom[d, D_CONTACTS]):
        lam = Lpad[d, r, 6] * u + Lpad[d, r, 8]
        for i in range(6):
            lam += Lpad[d, r, i] * fs[F_X + i]
        if r == dom[d, D_GROUND_AT]:
            ground = lam
        if r == dom[d, D_STOP_AT]:  # HopState.hardstop_force: < 0 at the lower end
            hardstop = -lam if dom[d, D_BOTTOM] else lam
    out[O_GROUND_FORCE], out[O_HARDSTOP_FORCE] = max(0.0, ground), hardstop
    gap_now = _dot3(foot_row, fs, F_X) + c[C_FOOT_OFFSET]
    out[O_FOOT_HEIGHT] = 0.0 if dom[d, D_STANCE] else max(0.0, gap_now)
    e = c[C_ENERGY_0]
    for i in range(6):
        xi = fs[F_X + i]
        q = 0.0
        for j in range(6):
            q += energy_Q[i, j] * fs[F_X + j]
        e += (0.5 * q + energy_g[i]) * xi
    out[O_ENERGY] = e
    # The touchdown predicted in flight: NaN in stance, and within min_flight of a lift-off
    # (a stance that soon is the same hop: the lift-off was an internal impact's shock, and a
    # touchdown predicted then would restart the profile in the middle of the stance).
    ttd = math.nan
    if not dom[d, D_STANCE] and not t - fs[F_T_LIFTOFF] < c[C_MIN_FLIGHT]:
        nd, J = dom.shape[0], gap_ahead.shape[1]
        for j in range(J):
            g = gap_ahead[d, j, 6] * u + gap_ahead[d, j, 8]
            for i in range(6):
                g += gap_ahead[d, j, i] * fs[F_X + i]
            work[nd + j] = g
        ttd = predicted_touchdown(work[nd : nd + J], gap_now, c[C_PERIOD])
    out[O_TIME_TO_TOUCHDOWN] = ttd


@functools.cache
def compiled_period():
    """:func:`estimator_period` compiled (numba, cached beside this file): the same source,
    its helpers compiled with it."""
    from .compiled import compiled

    subs = {f.__name__: compiled(f) for f in (touchdown_time, predicted_touchdown, _dot3)}
    for f in (_transition, _hysteresis, _winner, _outputs):  # each after what it calls
        subs[f.__name__] = compiled(f, **subs)
    return compiled(estimator_period, cache=True, **subs)


# The two touchdown rules as plain functions of numbers and arrays (a study compiles the same
# functions into its batch loop).
def touchdown_time(tf, zf, vf, t, fallback):
    """When the foot reached the ground [s]: the last flight estimate (time ``tf`` [s], foot
    height ``zf`` [m], velocity ``vf`` [m/s]) extrapolated to the ground, within the periods up
    to the sample ``t`` [s] that saw the stance; ``fallback`` [s] when the foot did not fall."""
    if vf < -1e-6:
        return min(max(tf + zf / -vf, tf), t)
    return fallback


def predicted_touchdown(ahead, gap_now, period):
    """[s from now] until the foot's gap, ``gap_now`` [m] now and ``ahead[j]`` after j + 1
    periods, reaches zero (linear between the two periods around it); NaN if not within
    reach."""
    for j in range(len(ahead)):
        if ahead[j] <= 0.0:
            g0 = ahead[j - 1] if j else gap_now
            frac = g0 / (g0 - ahead[j]) if g0 > 0.0 else 0.0
            return (j + frac) * period
    return math.nan

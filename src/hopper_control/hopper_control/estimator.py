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
import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from hopper_description.model import BOTTOM, GROUND, STOP, Domain, HopperModel, contacts_of

DOMAINS = tuple(Domain)
TENSILE_N = 1.0  # [N] contact forces below -TENSILE_N count against a domain
EVENT_NAMES = ("touchdown", "liftoff", "unlock", "lock", "apex", "bottom_strike", "bottom_release")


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


@dataclass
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


class PhaseEstimator:
    """Feed one measurement per control period with :meth:`update`.

    Each domain's filter runs with its steady-state gain (the domains are LTI with fixed
    noise), so a period costs a few small matrix-vector products per domain.
    """

    def __init__(self, model: HopperModel, config: EstimatorConfig | None = None):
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
        # exact flow with the force held, as rows on (x, u, du/dt, 1).
        J = cfg.predict_periods
        self._gap_ahead = {}
        for d in DOMAINS:
            if d.stance:
                continue
            Ab, _ = model.augmented_flow(d)
            E = scipy.linalg.expm(Ab * h)
            rows, Ej = [], np.eye(9)
            for _ in range(J):
                Ej = E @ Ej
                rows.append(ground.gap_row() @ Ej)
            self._gap_ahead[d] = np.array(rows)
        self._X9 = np.zeros(9)
        self._X9[8] = 1.0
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
        self.x = None if x0 is None else np.asarray(x0, float).copy()
        self.domain = Domain(domain)
        self._candidate, self._candidate_count = self.domain, 0
        self._candidate_t = 0.0
        self._weights = np.array([1.0 if d == self.domain else 0.0 for d in DOMAINS])
        self.hop_index = 0
        self.t_touchdown: float | None = None
        self._p_prev: float | None = None
        self._apex_armed = True  # one apex per flight: re-armed at lift-off
        self._t_liftoff: float | None = None
        self._flight_prev: tuple[float, float, float] | None = None  # t, foot height, velocity

    @property
    def prob(self) -> dict[Domain, float]:
        """Posterior weight of each domain at the last update."""
        return dict(zip(DOMAINS, self._weights.tolist(), strict=True))

    # -- main ---------------------------------------------------------------------------------
    def predict(self, u: float):
        """A period without a measurement (a sample lost on the way): propagate the estimate
        through the current domain's flow, so the next update starts at the right time."""
        if self.x is None or not math.isfinite(u):
            return
        i = DOMAINS.index(self.domain)
        self.x = self._Fs[i] @ self.x + self._gus[i] * u + self._g0s[i]

    def update(self, t: float, pos, vel, u: float) -> EstimatorOutput:
        """One period: measured positions/velocities (NaN where not measured), and the motor
        force u that acted during the period that just ended."""
        z = np.concatenate([np.asarray(pos, float), np.asarray(vel, float)])[self._mask]
        if self.x is None:  # first sample: start from the measurement
            x = np.zeros(6)
            x[np.flatnonzero(self._mask)] = z
            self.x = x
        if not np.all(np.isfinite(z)) or not math.isfinite(u):
            return self._output(t, 0.0, [])  # a bad sample: keep the estimate, no update
        v, nz = self._v, self._nz
        v[:6], v[6], v[7 : 7 + nz] = self.x, u, z
        out = (self._W @ v).reshape(len(DOMAINS), self._rows)
        xu = out[:, :6]
        innov = out[:, 6 : 6 + nz]
        ll = self._consts - 0.5 * np.einsum("di,di->d", innov, innov)
        ll -= (np.clip(out[:, 6 + nz :], 0.0, 50.0) * self._pen_mask).sum(1)
        cur = DOMAINS.index(self.domain)
        ll += self._log_move
        ll[cur] += self._log_stay - self._log_move
        ib = int(np.argmax(ll))
        best = DOMAINS[ib]
        w = np.exp(ll - ll[ib])
        self._weights = w / w.sum()
        # Hysteresis: a new domain must win min_dwell periods in a row.
        events = []
        if best != self.domain:
            if best == self._candidate:
                self._candidate_count += 1
            else:
                self._candidate, self._candidate_count, self._candidate_t = best, 1, t
            if self._candidate_count >= self.cfg.min_dwell:
                events = self._transition(self.domain, best, t)
                self.domain = best
                self._candidate_count = 0
        else:
            self._candidate, self._candidate_count = best, 0
        self.x = xu[DOMAINS.index(self.domain)].copy()
        if not self.domain.stance and not best.stance:  # not while a touchdown is pending
            zf = float(self._foot_row @ self.x[:3]) + self._foot_offset
            if zf >= 0.0:  # the last flight estimate with the foot still above the ground
                self._flight_prev = (t, zf, float(self._foot_row @ self.x[3:]))
        # Apex: total momentum crosses zero going down, in flight.
        p_now = self.model.momentum(self.x[3:])
        if (
            self._apex_armed
            and not self.domain.stance
            and self._p_prev is not None
            and self._p_prev > 0 >= p_now
        ):
            # Once per flight: a robot held at rest crosses zero momentum with every noise sample.
            events.append(("apex", self.domain, self.domain))
            self._apex_armed = False
        self._p_prev = p_now
        return self._output(t, u, events)

    def _transition(self, a: Domain, b: Domain, t: float):
        ev = []
        if (
            not a.stance
            and b.stance
            and self._t_liftoff is not None
            and (t - self._t_liftoff < self.cfg.min_flight)
        ):
            # Back on the ground right after a lift-off: the lift-off was the shock of an
            # internal impact, not a flight. Same hop, no time reset.
            pass
        elif not a.stance and b.stance:
            self.hop_index += 1
            # The touchdown happened before the dwell confirmed it: extrapolate the last
            # flight estimate of the foot to the ground, within the periods since then.
            t_td = self._candidate_t
            if self._flight_prev is not None:
                t_td = touchdown_time(*self._flight_prev, t, t_td)
            self.t_touchdown = t_td
            ev.append(("touchdown", a, b))
        if a.stance and not b.stance:
            self._t_liftoff = t
            self._apex_armed = True
            ev.append(("liftoff", a, b))
        if a.locked and not b.locked:
            ev.append(("unlock", a, b))
        if not a.locked and b.locked:
            ev.append(("lock", a, b))
        a_bottom = BOTTOM in contacts_of(a)
        b_bottom = BOTTOM in contacts_of(b)
        if not a_bottom and b_bottom:
            ev.append(("bottom_strike", a, b))
        if a_bottom and not b_bottom:
            ev.append(("bottom_release", a, b))
        return ev

    def _time_to_touchdown(self, t: float, u: float) -> float:
        """When the foot will reach the ground [s from now], from the current flight estimate
        and the force held; NaN in stance, beyond the prediction horizon, or within
        ``min_flight`` of the lift-off (a stance that soon is the same hop: the lift-off was an
        internal impact's shock, and a touchdown predicted then would restart the profile in
        the middle of the stance)."""
        rows = self._gap_ahead.get(self.domain)
        if rows is None or (
            self._t_liftoff is not None and t - self._t_liftoff < self.cfg.min_flight
        ):
            return math.nan
        X = self._X9
        X[:6], X[6] = self.x, u
        gap_now = float(self._foot_row @ self.x[:3]) + self._foot_offset
        return predicted_touchdown(rows @ X, gap_now, self.cfg.period)

    def _output(self, t, u, events) -> EstimatorOutput:
        m, x, d = self.model, self.x, self.domain
        Lb = self._f[d][8]
        lam = Lb[:, :6] @ x + Lb[:, 6] * u + Lb[:, 8] if len(Lb) else []
        f = dict(zip(contacts_of(d), lam, strict=True))
        if BOTTOM in f:
            f[STOP] = -f.pop(BOTTOM)  # HopState.hardstop_force: < 0 at the lower end
        return EstimatorOutput(
            t=t,
            time_to_touchdown=self._time_to_touchdown(t, u),
            domain=d,
            confidence=float(self._weights[DOMAINS.index(d)]),
            x=x.copy(),
            hop_index=self.hop_index,
            time_since_touchdown=(t - self.t_touchdown)
            if self.t_touchdown is not None
            else math.nan,
            foot_height=0.0
            if d.stance
            else max(0.0, float(self._foot_row @ x[:3]) + self._foot_offset),
            ground_force=max(0.0, float(f.get(GROUND, 0.0))),
            hardstop_force=float(f.get(STOP, 0.0)),
            energy=m.total_energy(x),
            events=events,
        )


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

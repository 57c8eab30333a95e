"""The fast path of the exact integrator: :class:`FastSimulator` runs zero-order-hold periods in
the compiled :mod:`hopper_sim.kernel` (the Python integrator it extends takes every other
input); :func:`simulate_batch` advances many robots with different parameters together on
every core (ROS-free).

The tables the kernel steps with are built here from the model and from the Python
integrator's own flows (guard rows, Taylor matrices, exponentials), so both paths integrate
the same equations; a test holds their trajectories together.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg

from hopper_description.model import (
    CONTACTS,
    EVENT_IMPACT,
    EVENT_RELEASE,
    IMPACT_OF,
    RELEASE_OF,
    Domain,
    HopperModel,
    contacts_of,
    domain_of,
)

from . import kernel
from .hybrid import NX, Event, HybridSimulator, ZeroOrderHold, _Flow

_CID = {c: i for i, c in enumerate(CONTACTS)}  # ground 0, stop 1, bottom 2
KIND_CODE = {IMPACT_OF[c]: i for c, i in _CID.items()}
KIND_CODE.update({RELEASE_OF[c]: 3 + i for c, i in _CID.items()})
KIND_CODE["apex"] = kernel.APEX
KIND_NAME = {v: k for k, v in KIND_CODE.items()}
_BUF_SAMPLES, _BUF_EVENTS = 4096, 256


def tables(model: HopperModel, period: float, flows=None) -> tuple:
    """The kernel's tables of one parameter set at one control period [s] (field order of
    :mod:`hopper_sim.kernel`). ``flows``: the Python integrator's flows to reuse."""
    flows = flows if flows is not None else {}

    def flow(d):
        key = (d, 0.0, 0.0)
        if key not in flows:
            flows[key] = _Flow(model, d, 0.0, 0.0)
        return flows[key]

    e_full = np.zeros((6, NX, NX))
    e_sub = np.zeros((6, NX, NX))
    msub = np.zeros(6, np.int64)
    # per term and column of X, the column's entries in the rows of q' and a pad (the rows of
    # q follow from them; u, du/dt and 1 move alone)
    tay = np.zeros((6, kernel.NTAY, NX, 4))
    hmax = np.zeros(6)
    ng = np.zeros(6, np.int64)
    gk = np.full((6, 4), -1, np.int64)
    gr, grd, grdd = (np.zeros((6, 4, NX)) for _ in range(3))
    gtol = np.zeros((6, 4))
    corder = np.full((6, 2), -1, np.int64)
    nact = np.zeros(6, np.int64)
    lrows = np.zeros((6, 2, NX))
    gacc = np.zeros((6, 3, NX))
    delta = np.zeros((6, 3, 3))
    crow = np.array([model.contacts[c].row for c in CONTACTS], float)
    for d in Domain:
        i = d.value - 1
        f = flow(d)
        e_full[i] = f.step_matrix(period)
        hmax[i] = f.max_step()
        m = max(1, math.ceil(period / hmax[i] - 1e-9)) if period > hmax[i] * (1 + 1e-12) else 1
        msub[i] = m
        e_sub[i] = e_full[i] if m == 1 else scipy.linalg.expm(f.A_bar * (period / m))
        tay[i, :, :, :3] = f.T[:, 3:6].transpose(0, 2, 1)
        n = len(f.kinds)
        ng[i] = n
        gk[i, :n] = [KIND_CODE[k] for k in f.kinds]
        gr[i, :n], grd[i, :n], grdd[i, :n] = f.R, f.Rd, f.Rdd
        gtol[i, :n] = f.tol
        act = contacts_of(d)
        nact[i] = len(act)
        corder[i, : len(act)] = [_CID[c] for c in act]
        _Ab, Lb = model.augmented_flow(d)
        lrows[i, : len(act)] = Lb
        gacc[i] = crow @ f.A_bar[3:6]
        delta[i] = model.reset_map(np.eye(3), d)
    m2d = np.zeros(8, np.int64)
    imp = np.zeros((8, 3, 3))
    for mask in range(8):
        cs = [c for c in CONTACTS if mask >> _CID[c] & 1]
        if mask & 6 == 6:
            continue
        m2d[mask] = domain_of(cs).value
        if cs:
            J = model.contact_jacobian(cs)
            rows = -np.linalg.solve(J @ model.Minv @ J.T, J)  # impulse = rows @ q'
            for r, c in zip(rows, cs, strict=True):
                imp[mask, _CID[c]] = r
    coff = np.array([model.contacts[c].offset for c in CONTACTS], float)
    cproj = np.array([model.contacts[c].projected for c in CONTACTS], np.int64)
    return (
        e_full, e_sub, msub, tay, hmax, ng, gk, gr, grd, grdd, gtol, corder, nact,
        m2d, crow, coff, cproj, lrows, gacc, imp, delta, model.M.copy(),
    )  # fmt: skip


class FastSimulator(HybridSimulator):
    """:class:`HybridSimulator` whose zero-order-hold periods (:meth:`advance`,
    :meth:`run` with a :class:`ZeroOrderHold`) run in the compiled kernel. The state lives in
    the kernel's arrays; the Python path (every other input, :meth:`reset`) reads and writes
    the same arrays through properties."""

    def __init__(self, model: HopperModel, x0, domain: Domain | None = None, t0: float = 0.0):
        self._Xa = np.zeros(NX)
        self._fs, self._ist = kernel.new_state(float(t0), 1)
        self._rt = np.full(4, math.nan)
        self._rc = np.full(4, -1, np.int64)
        self._work = np.zeros((kernel.WORK_ROWS, kernel.NTAY))
        self._ev_f = np.zeros((_BUF_EVENTS, 14))
        self._ev_i = np.zeros((_BUF_EVENTS, 4), np.int64)
        self._tables: dict[float, tuple] = {}
        super().__init__(model, x0, domain, t0)

    # -- state shared with the Python path ---------------------------------------------------
    @property
    def X(self):
        return self._Xa

    @X.setter
    def X(self, value):
        self._Xa[:] = value

    @property
    def t(self):
        return float(self._fs[kernel.F_T])

    @t.setter
    def t(self, value):
        self._fs[kernel.F_T] = value

    @property
    def t_touchdown(self):
        v = self._fs[kernel.F_TOUCHDOWN]
        return None if math.isnan(v) else float(v)

    @t_touchdown.setter
    def t_touchdown(self, value):
        self._fs[kernel.F_TOUCHDOWN] = math.nan if value is None else value

    @property
    def domain(self):
        return Domain(int(self._ist[kernel.I_DOMAIN]))

    @domain.setter
    def domain(self, value):
        self._ist[kernel.I_DOMAIN] = int(value)

    @property
    def hops(self):
        return int(self._ist[kernel.I_TOUCHDOWNS])

    @hops.setter
    def hops(self, value):
        self._ist[kernel.I_TOUCHDOWNS] = value

    @property
    def n_apex(self):
        return int(self._ist[kernel.I_APEXES])

    @n_apex.setter
    def n_apex(self, value):
        self._ist[kernel.I_APEXES] = value

    @property
    def _just_fired(self):
        code = int(self._ist[kernel.I_FIRED])
        return None if code < 0 else KIND_NAME[code]

    @_just_fired.setter
    def _just_fired(self, kind):
        self._ist[kernel.I_FIRED] = -1 if kind is None else KIND_CODE[kind]

    def reset(self, x0, domain: Domain | None = None, t0: float = 0.0):
        super().reset(x0, domain, t0)
        self._sync_recent()

    def _sync_recent(self):
        """The kernel's memory of the last four events from the event list."""
        self._rt[:] = math.nan
        self._rc[:] = -1
        for i, e in enumerate(self.events[-4:][::-1]):
            c = EVENT_IMPACT.get(e.kind) or EVENT_RELEASE.get(e.kind)
            self._rt[3 - i] = e.t
            self._rc[3 - i] = -1 if c is None else _CID[c]

    def tables_for(self, period: float) -> tuple:
        tb = self._tables.get(period)
        if tb is None:
            tb = tuple(a[None] for a in tables(self.model, period, self._flows))
            tb = self._tables[period] = (tb, kernel.hot_table(tb))
        return tb

    def prepare(self, period: float) -> None:
        """Build the tables of ``period`` [s] and load the compiled kernel now (from numba's
        cache, about 0.15 s once per process), on a scratch copy of the state: a real-time
        loop must not pay it at its first period."""
        tb, hot = self.tables_for(period)
        kernel.advance(
            tb, hot, 0, 0.0, period, self._Xa.copy(), self._fs.copy(), self._ist.copy(),
            self._rt.copy(), self._rc.copy(), self._ev_f.copy(), self._ev_i.copy(), _NO_REC,
            False, self._work.copy(), -1,
        )  # fmt: skip

    # -- stepping ---------------------------------------------------------------------------
    def advance(self, u: float, period: float, record: bool = True) -> list[Event]:
        n_ev = len(self.events)
        tb, hot = self.tables_for(period)
        rec = _buffers(64) if record else _NO_REC
        self._ist[kernel.I_SAMPLES] = self._ist[kernel.I_EVENTS] = 0
        status = kernel.advance(
            tb, hot, 0, float(u), period, self._Xa, self._fs, self._ist, self._rt, self._rc,
            self._ev_f, self._ev_i, rec, record, self._work, -1,
        )  # fmt: skip
        self._collect(rec, record)
        if status == kernel.STALL:
            self._stall(self.t + period)
        new = self.events[n_ev:]
        if self.max_events is not None and len(self.events) > self.max_events:
            del self.events[: len(self.events) - self.max_events]
        return new

    def run(self, inputs, t_end: float, max_apex: int | None = None, record: bool = True):
        """As :meth:`HybridSimulator.run`; a zero-order hold from a grid point for whole
        periods runs in the kernel."""
        if not (isinstance(inputs, ZeroOrderHold) and record):
            return super().run(inputs, t_end, max_apex, record)
        h = inputs.period
        k0, n = self.t / h, (t_end - self.t) / h
        if abs(k0 - round(k0)) > 1e-9 or abs(n - round(n)) > 1e-9:
            return super().run(inputs, t_end, max_apex, record)
        k0, n = round(k0), round(n)
        forces = np.zeros(n)
        have = inputs.forces[k0 : k0 + n]
        forces[: len(have)] = have
        tb, hot = self.tables_for(h)
        m_apex = -1 if max_apex is None else int(max_apex)
        self._ist[kernel.I_PERIODS] = 0
        while True:
            rec = _buffers(_BUF_SAMPLES)
            self._ist[kernel.I_SAMPLES] = self._ist[kernel.I_EVENTS] = 0
            status = kernel.run_zoh(
                tb, hot, forces, h, self._Xa, self._fs, self._ist, self._rt, self._rc,
                self._ev_f, self._ev_i, rec, self._work, m_apex,
            )  # fmt: skip
            self._collect(rec, True)
            if status == kernel.FULL:
                continue
            if status == kernel.STALL:
                self._stall(t_end)
            break
        return self.trajectory()

    def _collect(self, rec, record):
        """Events and samples the kernel wrote, into the Python integrator's lists."""
        ne = int(self._ist[kernel.I_EVENTS])
        for j in range(ne):
            f, i = self._ev_f[j], self._ev_i[j]
            self.events.append(
                Event(
                    float(f[0]),
                    KIND_NAME[int(i[0])],
                    Domain(int(i[1])),
                    Domain(int(i[2])),
                    f[2:8].copy(),
                    f[8:14].copy(),
                    float(f[1]),
                    int(i[3]),
                )
            )
        ns = int(self._ist[kernel.I_SAMPLES])
        if record and ns:
            self._rec.append((rec[0][:ns].copy(), rec[1][:ns].copy(), rec[2][:ns].copy(),
                              rec[3][:ns].copy()))  # fmt: skip


def _buffers(n):
    return (np.empty(n), np.empty((n, 6)), np.empty(n), np.empty(n, np.int64))


_NO_REC = _buffers(1)


def simulate_batch(models, x0s, forces, period: float, max_apex: int = -1, threads=None):
    """Advance N robots (their models, states ``x0s`` (N, 6) and held forces ``forces`` (N, n),
    or (n,) or (1, n) for all of them, per period) together on every core, without recording.

    Returns ``(x, t, domain, hops, apex_z, status)``: final states (N, 6), times [s], domains,
    touchdowns, the body height at each apex (N, max_apex; NaN where none) and the kernel's
    status per robot (0 ok, 3 stalled).
    """
    import numba

    tbs = stacked_tables(models, period)
    return run_stacked(tbs, x0s, forces, period, max_apex, threads or numba.get_num_threads())


def stacked_tables(models, period: float) -> tuple:
    """Tables of many parameter sets, stacked along a leading robot axis, and their hot
    table (the last field)."""
    per = [tables(m, period) for m in models]
    tbs = tuple(np.ascontiguousarray(np.stack([p[f] for p in per])) for f in range(kernel.N_FIELDS))
    return (*tbs, kernel.hot_table(tbs))


def run_stacked(tbs, x0s, forces, period, max_apex=-1, blocks=2):
    """:func:`simulate_batch` on tables from :func:`stacked_tables` (the first ``len(x0s)``
    robots of them)."""
    *tb, hot = tbs
    tb = tuple(tb)
    x0s = np.asarray(x0s, float).reshape(-1, 6)
    N = len(x0s)  # the first N robots of the tables
    if N > hot.shape[0]:
        raise ValueError(f"x0s: {N} states for {hot.shape[0]} robots' tables")
    F = np.asarray(forces, float)
    F = np.ascontiguousarray(F.reshape(-1, F.shape[-1]))
    if len(F) not in (1, N):  # one row for all robots, or one per robot
        raise ValueError(f"forces: {len(F)} rows for {N} robots")
    X = np.zeros((N, NX))
    fs0, ist0 = kernel.new_state(0.0, 0)  # domain 0: the kernel finds the consistent one
    fs, ist = np.tile(fs0, (N, 1)), np.tile(ist0, (N, 1))
    X[:, :6], X[:, 8] = x0s, 1.0
    apex_z = np.full((N, max(max_apex, 1)), math.nan)
    status = kernel.run_batch(tb, hot, F, period, X, fs, ist, max_apex, apex_z, blocks)
    return (
        X[:, :6].copy(),
        fs[:, kernel.F_T].copy(),
        ist[:, kernel.I_DOMAIN].copy(),
        ist[:, kernel.I_TOUCHDOWNS].copy(),
        apex_z,
        status,
    )


__all__ = ["FastSimulator", "run_stacked", "simulate_batch", "stacked_tables", "tables"]


def warm() -> None:
    """Compile the kernel's entry points into numba's cache (the set-up calls it once, so the
    first simulator node does not compile while a graph waits for it)."""
    from hopper_description.parameters import default_params

    from .hybrid import apex_state

    model = HopperModel(default_params("double"))
    x0 = apex_state(model, 0.05)
    sim = FastSimulator(model, x0)
    sim.run(ZeroOrderHold(np.zeros(300), 1e-3), 0.3)
    for record in (False, True):
        sim.advance(0.0, 1e-3, record=record)
    # the Python path's event location uses the kernel's scalar primitives
    HybridSimulator(model, x0).run(ZeroOrderHold(np.full(300, -40.0), 1e-3), 0.3)
    simulate_batch([model, model], [x0, x0], np.zeros(200), 1e-3, max_apex=1)


if __name__ == "__main__":
    warm()

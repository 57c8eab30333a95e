"""Where the batch's time goes: its fast periods against its event periods, on one core.

The same 1000 robots as ``bench_simulator.py`` (stiffnesses, dampings and masses within 10 %
of the shipped set, from the 0.3 m apex) run three ways: 20 periods and 250 periods of the
hop's forces (flight: no event but the first period's), and the whole hop to its apex
(12 events). The difference of the first two gives a fast period's cost per robot; the hop
less its fast periods and the 20-period run's fixed part gives an event period's. Beside it,
the default robot's event periods of the same hop run alone, one after another in turn, from
their recorded states (their tables and branches warm). Medians of the repeats; one JSON line.

    python bench/bench_batch_parts.py [--repeats 7]
"""

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as bench_simulator.py

import numba
import numpy as np
from numba import njit

from hopper_description.model import HopperModel
from hopper_description.parameters import default_params
from hopper_sim import kernel
from hopper_sim.fast import _NO_REC, FastSimulator, run_stacked, stacked_tables
from hopper_sim.hybrid import apex_state

sys.path.insert(0, str(Path(__file__).parent))
from bench_simulator import PERIOD, batch_models, hop_forces


# The kernel's flags (no reference counts; see kernel.COMPILED), so that the inlined event period
# is the code the batch's lanes run.
@njit(fastmath=kernel.FMA, _nrt=False)
def _alone(tb, U, X0, FS, IST, RT, RC, h, ev_f, ev_i, rec, work, state, reps):
    """The recorded event periods, each from its state, in turn, ``reps`` in all (``state``:
    the buffers they run in)."""
    X, fs, ist, rt, rc = state
    acc = 0.0
    for r in range(reps):
        s = r % len(U)
        for i in range(kernel.NX):
            X[i] = X0[s, i]
        for i in range(3):
            fs[i] = FS[s, i]
        for i in range(7):
            ist[i] = IST[s, i]
        for i in range(4):
            rt[i], rc[i] = RT[s, i], RC[s, i]
        ist[5] = 0
        kernel._event_period_inline(
            tb, 0, U[s], h, X, fs, ist, rt, rc, ev_f, ev_i, rec, False, work, -1
        )
        acc += X[0]
    return acc


def event_periods_alone(model, forces, repeats):
    """ns per event period of the default robot's hop, its event periods run alone in turn."""
    sim = FastSimulator(model, apex_state(model, 0.3))
    tb, hot = sim.tables_for(PERIOD)
    snaps = []
    for u in forces:
        X, fs, ist = sim._Xa.copy(), sim._fs.copy(), sim._ist.copy()
        if not kernel._fast_period(hot, 0, float(u), PERIOD, X, fs, ist, np.zeros(kernel.NX)):
            snaps.append((float(u), sim._Xa.copy(), sim._fs.copy(), sim._ist.copy(),
                          sim._rt.copy(), sim._rc.copy()))  # fmt: skip
        sim.advance(u, PERIOD, record=False)
        if sim.n_apex >= 1:
            break
    args = [np.array([s[i] for s in snaps]) for i in range(6)]
    bufs = (np.zeros((8, 14)), np.zeros((8, 4), np.int64), _NO_REC,
            np.zeros((kernel.WORK_ROWS, kernel.NTAY)),
            tuple(a[0].copy() for a in args[1:]))  # fmt: skip
    reps = 20000 * len(snaps)
    _alone(tb, *args, PERIOD, *bufs, 10)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        _alone(tb, *args, PERIOD, *bufs, reps)
        times.append((time.perf_counter() - t0) / reps)
    return len(snaps), statistics.median(times) * 1e9


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=7)
    a = ap.parse_args()
    model = HopperModel(default_params("double"))
    forces = hop_forces(0.75)
    models = batch_models(model.params, 1000, np.random.default_rng(0))
    x0s = [apex_state(m, 0.3) for m in models]
    tbs = stacked_tables(models, PERIOD)
    numba.set_num_threads(1)
    run_stacked(tbs, x0s[:2], forces, PERIOD, 1, blocks=1)  # compile outside the timing
    runs = {"20": (forces[:20], -1), "250": (forces[:250], -1), "hop": (forces, 1)}
    us = {k: [] for k in runs}
    periods = 0
    for _ in range(a.repeats):  # the three runs take turns: they see the same machine
        for k, (F, max_apex) in runs.items():
            t0 = time.perf_counter()
            out = run_stacked(tbs, x0s, F, PERIOD, max_apex=max_apex, blocks=1)
            us[k].append((time.perf_counter() - t0) / len(x0s) * 1e6)
            if k == "hop":
                periods = round(float(np.median(out[1])) / PERIOD)
    t20, t250, hop = (statistics.median(us[k]) for k in runs)
    fast_ns = (t250 - t20) / 230 * 1e3
    events = 12  # the hop's, the first period's among them (in the 20-period run too)
    event_us = (hop - t20 - (periods - 20) * fast_ns * 1e-3) / (events - 1)
    n_alone, alone_ns = event_periods_alone(model, forces, a.repeats)
    fast_share = periods * fast_ns * 1e-3 / hop
    print(f"one core, 1000 robots, per robot: 20 periods {t20:.1f} us, 250 periods {t250:.1f} us, "
          f"the hop ({periods} periods, {events} events) {hop:.1f} us")  # fmt: skip
    print(
        f"fast period {fast_ns:.1f} ns ({100 * fast_share:.0f} % of the hop); event period "
        f"{event_us * 1e3:.0f} ns in the batch, {alone_ns:.0f} ns alone ({n_alone} of them)"
    )
    figures = {
        "robot_us_20_periods": round(t20, 2),
        "robot_us_250_periods": round(t250, 2),
        "robot_us_hop": round(hop, 2),
        "hop_periods": periods,
        "fast_period_ns": round(fast_ns, 1),
        "fast_periods_share_of_hop": round(fast_share, 3),
        "event_period_ns_in_batch": round(event_us * 1e3),
        "event_period_ns_alone": round(alone_ns),
        "repeats": a.repeats,
    }
    print(json.dumps(figures))


if __name__ == "__main__":
    main()

"""Benchmark of the exact hybrid integrator against scipy's solve_ivp with event functions.

One 0.3 m hop of the default double-spring robot with 1 kHz zero-order-hold input (a 200 N,
50 ms half-sine after touchdown, sampled per period), from apex to the next apex. Both solvers
are measured in the same run; the reference runs DOP853 at rtol 1e-10, atol 1e-12 with one
solve_ivp call per control period and domain. Prints a table, then one JSON line.

    python bench/bench_simulator.py [--repeats 7]
"""

import argparse
import json
import statistics
import time

import numpy as np

from hopper_description.model import HopperModel
from hopper_description.parameters import default_params
from hopper_sim.hybrid import HybridSimulator, ZeroOrderHold, apex_state
from hopper_sim.reference import reference_simulate

PERIOD = 1e-3
T_TOUCHDOWN = 0.2527  # first touchdown from a 0.3 m apex (s), to place the pulse


def hop_forces(duration):
    t = np.arange(0.0, duration, PERIOD)
    tau = t - T_TOUCHDOWN
    return np.where((tau >= 0) & (tau < 0.05), 200.0 * np.sin(np.pi * tau / 0.05), 0.0)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=7)
    a = ap.parse_args()
    model = HopperModel(default_params("double"))
    x0 = apex_state(model, 0.3)
    duration = 0.75
    forces = hop_forces(duration)
    sim = HybridSimulator(model, x0)

    def exact():
        sim.reset(x0)
        return sim.run(ZeroOrderHold(forces, PERIOD), duration, max_apex=1)

    t0 = time.perf_counter()
    tr = exact()
    cold = time.perf_counter() - t0
    t_hop = tr.t[-1]
    exact_times, ref_times = [], []
    for _ in range(a.repeats):
        t0 = time.perf_counter()
        tr = exact()
        exact_times.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        _ts, xs, _evs = reference_simulate(model, x0, forces, PERIOD, t_hop, rtol=1e-10, atol=1e-12)
        ref_times.append(time.perf_counter() - t0)
    te, tref = statistics.median(exact_times), statistics.median(ref_times)
    err = float(np.abs(tr.x[-1, :3] - xs[-1, :3]).max())
    figures = {
        "hop_duration_s": round(t_hop, 6),
        "events": len(tr.events),
        "exact_wall_ms_median": round(te * 1e3, 3),
        "exact_wall_ms_cold": round(cold * 1e3, 3),
        "exact_realtime_factor": round(t_hop / te, 1),
        "solve_ivp_wall_ms_median": round(tref * 1e3, 3),
        "solve_ivp_realtime_factor": round(t_hop / tref, 2),
        "speedup_vs_solve_ivp": round(tref / te, 1),
        "final_position_difference_m": err,
        "repeats": a.repeats,
    }
    print(f"one {t_hop:.3f} s hop (apex to apex), {len(tr.events)} events, 1 kHz ZOH input")
    print(f"{'solver':<28}{'median ms':>12}{'x real time':>14}")
    print(f"{'exact (hopper_sim.hybrid)':<28}{te * 1e3:>12.2f}{t_hop / te:>14.0f}")
    print(f"{'solve_ivp DOP853 + events':<28}{tref * 1e3:>12.2f}{t_hop / tref:>14.1f}")
    print(f"speed-up {tref / te:.1f}x; final positions differ by {err:.2e} m")
    print(json.dumps(figures))


if __name__ == "__main__":
    main()

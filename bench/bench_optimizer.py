"""Benchmark of the trajectory optimizer: wall time per solve and for the whole Table I
(two models x five clearances, as `reproduce` solves them: deterministic guess plus
continuation from the neighbour, keeping the cheaper). Median of several repeats; the baseline
in the same run is one solve from the deterministic guess alone. Prints a table, then one JSON
line.

    python bench/bench_optimizer.py [--repeats 3]
"""

import argparse
import contextlib
import io
import json
import statistics
import time

from hopper_description.model import HopperModel
from hopper_description.parameters import default_params
from hopper_planning.optimizer import solve_hop
from hopper_planning.reproduce import CLEARANCES, solve_series


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    models = {m: HopperModel(default_params(m)) for m in ("single", "double")}
    table_times, per_solve = [], {}
    for _ in range(a.repeats):
        t0 = time.perf_counter()
        with contextlib.redirect_stdout(io.StringIO()):
            series = {m: solve_series(models[m]) for m in models}
        table_times.append(time.perf_counter() - t0)
        for m, s in series.items():
            for h, hop in s.items():
                per_solve.setdefault(f"{m}_{h:.1f}", []).append(hop.solver["wall_s"])
    single_guess = []
    for _ in range(a.repeats):
        t0 = time.perf_counter()
        solve_hop(models["double"], 0.3)
        single_guess.append(time.perf_counter() - t0)
    med = {k: statistics.median(v) for k, v in per_solve.items()}
    print(f"{'solve':<14}{'median s':>10}")
    for k, v in med.items():
        print(f"{k:<14}{v:>10.3f}")
    tt = statistics.median(table_times)
    base = statistics.median(single_guess)
    print(
        f"whole table (10 problems, {2 * len(CLEARANCES)} - 20 solves with multi-start): "
        f"{tt:.2f} s median of {a.repeats}"
    )
    print(
        f"baseline: one double 0.3 m solve from the deterministic guess {base:.3f} s; "
        f"table / baseline = {tt / base:.1f}"
    )
    print(
        json.dumps(
            {
                "table_s_median": round(tt, 3),
                "table_s_all": [round(t, 3) for t in table_times],
                "single_solve_s_median": round(base, 4),
                "table_over_single": round(tt / base, 2),
                "per_solve_s_median": {k: round(v, 4) for k, v in med.items()},
            }
        )
    )


if __name__ == "__main__":
    main()

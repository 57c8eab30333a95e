"""The control chain per sample: the estimator and the controller of one period, the code the
robot's loop runs (``ControlChain.update``), timed on every sample of ``--samples`` periods of
the double-spring robot hopping at 0.3 m under the apex regulator (the default sensors' noise,
the simulator stepping between the calls but not timed). Reports the mean, p50, p99 and max
of the chain and of its two parts, then one JSON line with ``chain_us_mean`` and
``chain_us_p99``.

    python bench/bench_chain.py [--samples 10000] [--runs 3]
"""

from __future__ import annotations

import argparse
import gc
import json
import time

import numpy as np

from hopper_control.controller import ControllerConfig
from hopper_description.model import HopperModel
from hopper_description.parameters import default_params
from hopper_planning.closed_loop import NodeLoop, trajectory_of
from hopper_planning.optimizer import solve_best
from hopper_sim.sensors import SensorConfig


def timed_run(model, traj, samples: int, parts: bool) -> dict[str, np.ndarray]:
    """[µs] per call of the chain (``parts``: of its estimator and of its controller, whose
    timing then adds to the chain's), over ``samples`` periods of one loop (the first hop,
    which warms every path, left out)."""
    nl = NodeLoop(
        model, traj, controller=ControllerConfig(apex_regulation=True), sensors=SensorConfig()
    )
    chain = nl.chain
    clock = time.perf_counter_ns
    times = {"estimator": [], "controller": []} if parts else {"chain": []}

    def timed(name, fn):
        out = times[name]

        def call(*a, **kw):
            t0 = clock()
            r = fn(*a, **kw)
            out.append(clock() - t0)
            return r

        return call

    if parts:
        chain.estimator.update = timed("estimator", chain.estimator.update)
        chain.controller.command = timed("controller", chain.controller.command)
    else:
        chain.update = timed("chain", chain.update)
    nl.next_apex()  # warm: the first hop
    for v in times.values():
        v.clear()
    gc.collect()
    while len(next(iter(times.values()))) < samples:
        nl.next_apex()
    return {k: np.array(v[:samples]) / 1e3 for k, v in times.items()}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=10_000)
    ap.add_argument("--runs", type=int, default=3)
    a = ap.parse_args()
    model = HopperModel(default_params("double"))
    traj = trajectory_of(solve_best(model, 0.3), model)
    runs = [
        {**timed_run(model, traj, a.samples, False), **timed_run(model, traj, a.samples, True)}
        for _ in range(a.runs)
    ]
    result = {}
    print(f"{a.samples} samples per run, {a.runs} runs; medians over the runs [µs]")
    print("(the parts timed in runs of their own: their timing would add to the chain's)")
    print(f"{'':12s} {'mean':>8s} {'p50':>8s} {'p99':>8s} {'max':>9s}")
    for part in ("chain", "estimator", "controller"):
        row = {
            "mean": float(np.median([r[part].mean() for r in runs])),
            "p50": float(np.median([np.percentile(r[part], 50) for r in runs])),
            "p99": float(np.median([np.percentile(r[part], 99) for r in runs])),
            "max": float(np.median([r[part].max() for r in runs])),
        }
        print(
            f"{part:12s} {row['mean']:8.1f} {row['p50']:8.1f} {row['p99']:8.1f} {row['max']:9.1f}"
        )
        for k, v in row.items():
            result[f"{part}_us_{k}"] = round(v, 2)
    print(json.dumps(result))


if __name__ == "__main__":
    main()

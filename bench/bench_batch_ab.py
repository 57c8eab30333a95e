"""The batch mode of this tree against the batch mode of an earlier revision, in one process.

The machine's speed drifts between runs by up to 2x, more than most kernel changes move it;
two builds timed in turn in the same process see the same drift, so their ratio holds. The
revision's ``hopper_sim`` package is extracted from git into a temporary directory under
another name (its imports rewritten to it), with its own tables and numba cache; both batches
run the same 1000 robots (stiffnesses, dampings and masses within 10 % of the shipped set, as
in ``bench_simulator.py``) through the same hop, in alternating calls, on one core and on both.
Prints the figures of each build and the median of the per-pair ratios, then one JSON line.

    python bench/bench_batch_ab.py --base REV [--repeats 11] [--batch 1000]
"""

import argparse
import importlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as bench_simulator.py

import numpy as np

from hopper_description.parameters import default_params
from hopper_sim import fast
from hopper_sim.hybrid import apex_state

sys.path.insert(0, str(Path(__file__).parent))
from bench_simulator import PERIOD, batch_models, hop_forces

BASE = "hopper_sim_base"  # the revision's package, under this name


def import_revision(rev: str, where: Path):
    """``hopper_sim`` of git revision ``rev`` as the package BASE (its own modules only)."""
    root = subprocess.run(
        ["git", "rev-parse", "--show-toplevel"], capture_output=True, text=True, check=True
    ).stdout.strip()
    pkg = "src/hopper_sim/hopper_sim"
    files = subprocess.run(
        ["git", "ls-tree", "--name-only", f"{rev}:{pkg}"],
        cwd=root, capture_output=True, text=True, check=True,
    ).stdout.split()  # fmt: skip
    (where / BASE).mkdir()
    for name in files:
        if name.endswith(".py"):
            text = subprocess.run(
                ["git", "show", f"{rev}:{pkg}/{name}"],
                cwd=root, capture_output=True, text=True, check=True,
            ).stdout  # fmt: skip
            text = text.replace("from hopper_sim", f"from {BASE}").replace(
                "import hopper_sim", f"import {BASE}"
            )
            (where / BASE / name).write_text(text)
    sys.path.insert(0, str(where))
    return importlib.import_module(f"{BASE}.fast")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--base", required=True, help="git revision to compare against")
    ap.add_argument("--repeats", type=int, default=11)
    ap.add_argument("--batch", type=int, default=1000)
    a = ap.parse_args()
    models = batch_models(default_params("double"), a.batch, np.random.default_rng(0))
    x0s = [apex_state(m, 0.3) for m in models]
    forces = hop_forces(0.75)
    with tempfile.TemporaryDirectory() as tmp:
        old = import_revision(a.base, Path(tmp))
        builds = {"base": old, "this": fast}
        tables = {k: m.stacked_tables(models, PERIOD) for k, m in builds.items()}
        out = {}
        for k, m in builds.items():  # compile, and the answer of each
            out[k] = m.run_stacked(tables[k], x0s, forces, PERIOD, max_apex=1)
        sim_s = float(out["this"][1].sum())
        figures = {
            "base": a.base,
            "batch_robots": a.batch,
            "final_state_difference_m": float(np.abs(out["this"][0] - out["base"][0]).max()),
        }
        for blocks in (1, 2):
            times = {k: [] for k in builds}
            for _ in range(a.repeats):
                for k, m in builds.items():
                    t0 = time.perf_counter()
                    m.run_stacked(tables[k], x0s, forces, PERIOD, max_apex=1, blocks=blocks)
                    times[k].append(time.perf_counter() - t0)
            ratio = float(np.median(np.array(times["base"]) / np.array(times["this"])))
            for k in builds:
                rate = sim_s / float(np.median(times[k]))
                figures[f"{k}_{blocks}_cores_simulated_s_per_wall_s"] = round(rate, 1)
                print(f"{k:<5} {blocks} core(s): {rate:9.0f} simulated s per wall s (median)")
            figures[f"speedup_{blocks}_cores"] = round(ratio, 3)
            print(
                f"      {blocks} core(s): this / base = {ratio:.2f} (median of {a.repeats} pairs)"
            )
    print(json.dumps(figures))


if __name__ == "__main__":
    main()

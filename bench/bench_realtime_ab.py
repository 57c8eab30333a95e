"""The real-time loop of this tree against an earlier revision's, in alternating runs, under
the stall injector.

Whether a 1 kHz loop holds on a shared machine depends on the machine's moment as much as on
the loop: the same build gives 0 % or 5 % unanswered periods an hour apart. Runs of the two
builds in turn, each under the same seeded stalls (``stall_injector.py``: each CPU taken away
for 0.2-4 ms about every 12 ms), see the same moments. The revision is checked out into a
temporary git worktree beside this one and built there (``scripts/setup.sh``, with this tree's
virtual environment). Each pair runs the hardware backend against the board emulator, open
loop at 0.3 m; prints each run, the medians of each build, then one JSON line.

    python bench/bench_realtime_ab.py --base REV [--pairs 4] [--hops 20] [--no-stalls]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from bench_realtime import CONFIGS, ROOT, bringup, ensure_default_trajectory, figures

KEYS = ("unanswered_fraction", "apex_min_m", "apex_mean_m", "board_late_fraction")


def build_revision(rev: str, where: Path) -> Path:
    """A worktree of ``rev`` at ``where``, built with this tree's virtual environment."""
    subprocess.run(
        ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(where), rev],
        check=True,
        capture_output=True,
    )
    (where / ".venv").symlink_to(ROOT / ".venv")
    subprocess.run(["bash", "scripts/setup.sh"], cwd=where, check=True, capture_output=True)
    return where


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--base", required=True, help="git revision to compare against")
    ap.add_argument("--pairs", type=int, default=4)
    ap.add_argument("--hops", type=int, default=20)
    ap.add_argument("--no-stalls", action="store_true", help="without the stall injector")
    a = ap.parse_args()
    ensure_default_trajectory()
    tmp = Path(tempfile.mkdtemp(prefix="hopper-base-")) / "ws"
    try:
        print(f"building {a.base} in {tmp}", flush=True)
        roots = {"base": build_revision(a.base, tmp), "this": ROOT}
        runs = {"base": [], "this": []}
        args = CONFIGS["realtime_hardware_open_loop"]
        for i in range(a.pairs):
            for name, root in roots.items():
                port = 27400 + 20 * i + (10 if name == "this" else 0)
                f = figures(bringup(args, a.hops, port, not a.no_stalls, root, seed=i))
                runs[name].append(f)
                print(
                    f"pair {i + 1} {name:<4}: unanswered {100 * f['unanswered_fraction']:.2f} %, "
                    f"apex min {f['apex_min_m']:.4f} mean {f['apex_mean_m']:.4f} m, board late "
                    f"{100 * f['board_late_fraction']:.2f} %",
                    flush=True,
                )
    finally:
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tmp)], capture_output=True
        )
    medians = {n: {k: statistics.median(r[k] for r in rs) for k in KEYS} for n, rs in runs.items()}
    for n, m in medians.items():
        print(
            f"median {n:<4}: unanswered {100 * m['unanswered_fraction']:.2f} %, apex min "
            f"{m['apex_min_m']:.4f} m, mean {m['apex_mean_m']:.4f} m, board late "
            f"{100 * m['board_late_fraction']:.2f} %"
        )
    print(
        json.dumps(
            {
                "base": a.base,
                "pairs": a.pairs,
                "hops": a.hops,
                "stalls": not a.no_stalls,
                "median": medians,
                "runs": runs,
            }
        )
    )


if __name__ == "__main__":
    main()

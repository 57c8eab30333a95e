"""``optimize``: the trajectory files a controller plays, made before a graph starts.

    optimize --model double --clearance 0.3 [--clearance 0.4 ...] [--out DIR]
    optimize --params robot.yaml --clearance 0.2 --out DIR [--force]

For each clearance the best hop over the model's cycles is solved (CasADi + IPOPT) and written
as ``<model>_<clearance>.npz`` (:func:`hopper_control.trajectory_file.trajectory_path`). A file
that exists and was made for the same parameters is kept. The controller node only loads files:
no optimization ever runs inside a node.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hopper_control.trajectory_file import (
    TrajectoryFileError,
    default_trajectory_dir,
    load_trajectory,
    save_trajectory,
    trajectory_path,
)
from hopper_description.model import HopperModel
from hopper_description.parameters import ParameterError, default_params, load_params

from .optimizer import OptimizationError, solve_best


def ensure_trajectory(directory, model: HopperModel, clearance: float, log=print, force=False):
    """The trajectory file for the model and clearance, optimized and saved if missing, made for
    other parameters, or ``force``."""
    path = trajectory_path(directory, model.params.model, clearance)
    if path.exists() and not force:
        try:
            load_trajectory(path, model.params)
            return path
        except TrajectoryFileError as e:
            log(f"{e}: optimizing again")
    Path(directory).mkdir(parents=True, exist_ok=True)
    hop = solve_best(model, clearance)
    save_trajectory(path, hop, model)
    log(f"optimized {hop.summary()} -> {path}")
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="optimize", description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", choices=("double", "single"), default="double")
    ap.add_argument("--params", type=Path, help="YAML parameter file (overrides --model)")
    ap.add_argument(
        "--clearance", type=float, action="append", required=True, help="foot clearance [m]"
    )
    ap.add_argument(
        "--out",
        type=Path,
        default=default_trajectory_dir(),
        help="directory (default: %(default)s)",
    )
    ap.add_argument("--force", action="store_true", help="optimize even if a valid file exists")
    a = ap.parse_args(argv)
    try:
        params = load_params(a.params) if a.params else default_params(a.model)
    except ParameterError as e:
        print(f"optimize: {e}", file=sys.stderr)
        return 2
    model = HopperModel(params)
    for c in a.clearance:
        if not 0.05 <= c <= 0.6:
            print(f"optimize: clearance {c} m outside [0.05, 0.6] m", file=sys.stderr)
            return 2
        try:
            print(ensure_trajectory(a.out, model, c, force=a.force))
        except OptimizationError as e:
            print(f"optimize: clearance {c} m: {e}", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""``study``: many optimizations and simulations at once, on Dask.

    study design --out out/design                       # the default grid, 2 local workers
    study design --config my_grid.yaml --out DIR --workers 4
    study design --out DIR --scheduler tcp://10.0.0.5:8786   # a running Dask cluster
    study robustness --out out/robustness               # the Monte Carlo, 10^4 robots each
    study calibrate --out out/calibrate                 # the fit to the paper's Table I

The study expands its grid into tasks, runs them on a ``dask.distributed`` cluster (a
``LocalCluster`` of worker processes unless ``--scheduler`` names one), shows progress (a bar on
a terminal, a line per task otherwise), keeps each finished task in ``DIR/tasks/`` by the hash
of its content (run it again: only what is missing runs), and writes ``DIR/results.csv``, the
figures and ``DIR/report.md``. A failing task records its error; the study goes on.

``--config``: YAML with the study's ``grid`` (design: ``ratio``, ``clearance`` [m];
robustness: ``robot``, ``control``, ``chunk``, ``samples``) or, for the calibration, its
``settings`` (``samples``, ``iterations``, ``fit``, ``clearances``, ``eigen``, ``seed``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from . import calibrate_study, design_study, robustness_study
from .study_runner import StudyIncomplete, expand_grid, run_tasks, write_table

STUDIES = {
    "design": design_study,
    "robustness": robustness_study,
    "calibrate": calibrate_study,
}


def load_config(path: Path | None, study) -> dict:
    """The study's grid (a grid study) or settings (a driven one), updated from the file."""
    key = "settings" if hasattr(study, "drive") else "grid"
    default = study.DEFAULT_SETTINGS if key == "settings" else study.DEFAULT_GRID
    cfg = {key: dict(default)}
    if path is None:
        return cfg
    from hopper_description.bounded_io import UnsafeFileError, load_yaml_file

    try:
        data = load_yaml_file(path, what="study config") or {}
    except UnsafeFileError as e:
        raise SystemExit(f"study: cannot read --config {e}") from None
    if not isinstance(data, dict) or set(data) - {key}:
        raise SystemExit(f"study: --config {path}: expected a mapping with '{key}'")
    given = data.get(key, {})
    unknown = set(given) - set(default)
    if unknown:
        raise SystemExit(f"study: {key} names {sorted(unknown)} unknown; known {list(default)}")
    cfg[key].update(given)
    return cfg


INCOMPLETE = 3  # exit code: some tasks have no result (lost worker or scheduler); rerun


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="study", description=__doc__.split("\n\n")[0])
    ap.add_argument("kind", choices=sorted(STUDIES))
    ap.add_argument("--config", type=Path, help="YAML: the grid (default: the study's own)")
    ap.add_argument("--out", type=Path, required=True, help="output directory (resumable)")
    ap.add_argument("--scheduler", help="address of a running Dask scheduler")
    ap.add_argument("--workers", type=int, default=2, help="local worker processes")
    a = ap.parse_args(argv)
    study = STUDIES[a.kind]
    cfg = load_config(a.config, study)
    a.out.mkdir(parents=True, exist_ok=True)

    def log(msg):
        print(msg, flush=True)

    try:
        if "settings" in cfg:
            rows = study.drive(cfg["settings"], a.out, a.scheduler, a.workers, log)
        else:
            try:
                tasks = expand_grid(cfg["grid"])
            except ValueError as e:
                raise SystemExit(f"study: {e}") from None
            rows = run_tasks(
                a.kind, study.VERSION, tasks, study.run_point, a.out, a.scheduler, a.workers, log
            )
    except StudyIncomplete as e:
        print(e, file=sys.stderr, flush=True)
        return INCOMPLETE
    write_table(rows, a.out / "results.csv")
    figs = study.figures(rows, a.out)
    (a.out / "report.md").write_text(study.report(rows, a.out, figs))
    (a.out / "answer.json").write_text(json.dumps(study.answer(rows), indent=1))
    failed = sum(1 for r in rows if not r["ok"])
    log(f"study {a.kind}: {len(rows)} tasks, {failed} failed -> {a.out / 'report.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

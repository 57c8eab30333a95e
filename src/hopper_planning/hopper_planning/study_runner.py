"""A study as many small tasks on a Dask cluster: expanded from a grid, cached by content,
resumed after an interruption, failures recorded.

Each task is a mapping of plain values (a grid point). Its key is the SHA-256 of the study's
name, its code version and the task, so a finished task is found again in ``<out>/tasks/``
(one JSON file each, written whole or not at all) and an interrupted study runs only the
missing ones. A task that raises records its error and the study goes on. A task whose worker
or scheduler was lost has no result: it is not stored, the study runs every other task and
then ends with :class:`StudyIncomplete` (a rerun runs the lost ones). The cluster is a
``LocalCluster`` of worker processes by default, or any running scheduler (``address``: SSH,
SLURM, Kubernetes clusters via the Dask deployment packages).
"""

from __future__ import annotations

import csv
import hashlib
import itertools
import json
import os
import sys
import time
import traceback
from collections.abc import Callable
from pathlib import Path

from hopper_description.bounded_io import MAX_SIDE_FILE, read_text_bounded

LOST = "worker lost:"  # the error of a task without a result (stored so by older versions)


class StudyIncomplete(RuntimeError):
    """Tasks that have no result because their worker or the scheduler was lost."""

    def __init__(self, study: str, lost: dict[str, str], total: int):
        self.lost = lost
        first = next(iter(lost.values()))
        super().__init__(
            f"study {study}: {len(lost)} of {total} tasks have no result (worker or scheduler "
            f"lost: {first}); nothing is concluded from part of the grid, run the study again "
            "to run them"
        )


def expand_grid(grid: dict[str, list]) -> list[dict]:
    """Every combination of the grid's values, in order (the last name varies fastest)."""
    names = list(grid)
    for n in names:
        if not isinstance(grid[n], list) or not grid[n]:
            raise ValueError(f"grid '{n}': expected a non-empty list of values, got {grid[n]!r}")
    return [dict(zip(names, vals, strict=True)) for vals in itertools.product(*grid.values())]


SOURCE_PACKAGES = ("hopper_description", "hopper_sim", "hopper_control", "hopper_planning")


def source_digest(packages=SOURCE_PACKAGES) -> str:
    """SHA-256 (20 hex digits) over the Python source of the packages a result is computed
    by: a task key with it is a content key, stale as soon as any of that code changes."""
    import importlib

    h = hashlib.sha256()
    for name in packages:
        root = Path(importlib.import_module(name).__file__).parent
        for f in sorted(root.rglob("*.py")):
            h.update(f.relative_to(root).as_posix().encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:20]


def task_key(study: str, version: str, task: dict) -> str:
    blob = json.dumps({"study": study, "version": version, "task": task}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:20]


def guarded(fn: Callable[[dict], dict], task: dict) -> dict:
    """Run one task; an exception becomes the task's recorded error (the study goes on)."""
    t0 = time.perf_counter()
    try:
        result = {"ok": True, **fn(task)}
    except Exception as e:  # a failing task is a result too
        tb = traceback.format_exception_only(type(e), e)[-1].strip()
        result = {"ok": False, "error": tb}
    result["wall_s"] = round(time.perf_counter() - t0, 3)
    return result


class Progress:
    """A bar on a terminal, a line per task otherwise (a log file, CI)."""

    def __init__(self, total: int, done: int, log=print, stream=sys.stderr):
        self.total, self.done, self.stream, self.log = total, done, stream, log
        self.tty = stream.isatty()
        self.t0 = time.monotonic()

    def step(self, label: str, ok: bool):
        self.done += 1
        if self.tty:
            width = 30
            fill = round(width * self.done / max(1, self.total))
            bar = "#" * fill + "." * (width - fill)
            el = time.monotonic() - self.t0
            self.stream.write(f"\r[{bar}] {self.done}/{self.total} {el:6.1f} s {label[:40]:40s}")
            if self.done == self.total:
                self.stream.write("\n")
            self.stream.flush()
        else:
            self.log(f"study: {self.done}/{self.total} {label} {'ok' if ok else 'FAILED'}")


def run_tasks(
    study: str,
    version: str,
    tasks: list[dict],
    fn: Callable[[dict], dict],
    out: Path,
    address: str | None = None,
    workers: int = 2,
    log=print,
    label: Callable[[dict], str] = json.dumps,
) -> list[dict]:
    """Every task's result (cached ones read back), in the order of ``tasks``; each row is the
    task's fields, then ``ok``, the result's fields or ``error``, ``wall_s`` and ``key``;
    ``label``: a task's name in the progress lines."""
    cache = Path(out) / "tasks"
    cache.mkdir(parents=True, exist_ok=True)
    keys = [task_key(study, version, t) for t in tasks]
    results: dict[str, dict] = {}
    for k in keys:
        f = cache / f"{k}.json"
        if f.exists():
            try:  # (UnsafeFileError is a ValueError: a task file grown past 16 MiB)
                res = json.loads(read_text_bounded(f, MAX_SIDE_FILE, "task result"))["result"]
            except (OSError, ValueError, KeyError):
                f.unlink()  # a torn file of an older writer: run the task again
                continue
            if str(res.get("error", "")).startswith(LOST):
                f.unlink()  # not a result (an older version stored it): run it again
                continue
            results[k] = res
    todo = [(k, t) for k, t in zip(keys, tasks, strict=True) if k not in results]
    log(f"study {study}: {len(tasks)} tasks, {len(tasks) - len(todo)} cached, {len(todo)} to run")
    if todo:
        lost = _run_on_dask(
            study, todo, fn, cache, results, address, workers, len(tasks), log, label
        )
        if lost:
            raise StudyIncomplete(study, lost, len(tasks))
    rows = []
    for k, t in zip(keys, tasks, strict=True):
        rows.append({**t, **results[k], "key": k})
    return rows


def _run_on_dask(study, todo, fn, cache, results, address, workers, total, log, label):
    from dask.distributed import Client, LocalCluster, as_completed

    cluster = None
    if address:
        client = Client(address)
    else:
        cluster = LocalCluster(
            n_workers=workers,
            threads_per_worker=1,  # the solvers are single-threaded Python
            processes=True,
            dashboard_address=None,
            silence_logs=40,  # errors only
        )
        client = Client(cluster)
    log(f"study {study}: on {client.scheduler.address} ({len(client.nthreads())} workers)")
    progress = Progress(total, total - len(todo), log)
    lost: dict[str, str] = {}  # key -> why the task has no result
    try:
        futures = {
            client.submit(guarded, fn, t, key=f"{study}-{k}", pure=False): (k, t) for k, t in todo
        }
        for fut in as_completed(futures):
            k, t = futures[fut]
            try:
                res = fut.result()  # guarded: a task's own exception is in its result
            except Exception as e:  # its worker died (killed, out of memory), or the scheduler
                lost[k] = f"{type(e).__name__}: {e}"
                log(f"study: {label(t)} has no result: {LOST} {lost[k]}")
                continue
            results[k] = res
            _write_atomic(cache / f"{k}.json", {"task": t, "result": res})
            progress.step(label(t), res["ok"])
    finally:
        for closing in (client, cluster):
            try:
                if closing is not None:
                    closing.close()
            except Exception as e:  # a scheduler already gone: the results are kept
                log(f"study {study}: closing the cluster: {type(e).__name__}: {e}")
    return lost


def _write_atomic(path: Path, data: dict):
    tmp = path.with_suffix(f".tmp{os.getpid()}")
    tmp.write_text(json.dumps(data, indent=1, default=float))
    os.replace(tmp, path)


def write_table(rows: list[dict], path: Path):
    """One CSV table: the union of the rows' fields (lists as JSON)."""
    fields: list[str] = []
    for r in rows:
        fields += [k for k in r if k not in fields]
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        for r in rows:
            w.writerow(
                {k: json.dumps(v) if isinstance(v, (list, dict)) else v for k, v in r.items()}
            )

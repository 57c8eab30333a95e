"""The study runner's pieces without a cluster: grids, content keys, soft failures, tables."""

import json

import pytest

from hopper_planning.design_study import params_of
from hopper_planning.study_runner import expand_grid, guarded, task_key, write_table


def test_grid_expands_every_combination_in_order():
    tasks = expand_grid({"ratio": [0.0, 1.0], "clearance": [0.1, 0.2, 0.3]})
    assert len(tasks) == 6 and tasks[0] == {"ratio": 0.0, "clearance": 0.1}
    assert tasks[-1] == {"ratio": 1.0, "clearance": 0.3}
    with pytest.raises(ValueError, match="ratio"):
        expand_grid({"ratio": []})


def test_task_keys_follow_the_content_and_the_version():
    a = task_key("design", "1", {"ratio": 1.0, "clearance": 0.3})
    assert a == task_key("design", "1", {"clearance": 0.3, "ratio": 1.0})  # order-free
    assert a != task_key("design", "2", {"ratio": 1.0, "clearance": 0.3})
    assert a != task_key("design", "1", {"ratio": 1.0, "clearance": 0.31})


def test_a_failing_task_records_its_error():
    def boom(task):
        raise ZeroDivisionError(f"at {task['x']}")

    r = guarded(boom, {"x": 3})
    assert r["ok"] is False and r["error"] == "ZeroDivisionError: at 3" and r["wall_s"] >= 0
    assert guarded(lambda t: {"y": 2 * t["x"]}, {"x": 3})["y"] == 6


def test_table_holds_the_union_of_fields(tmp_path):
    rows = [{"a": 1, "ok": True, "c": [1, 2]}, {"a": 2, "ok": False, "error": "e"}]
    write_table(rows, tmp_path / "t.csv")
    import csv

    with open(tmp_path / "t.csv") as f:
        back = list(csv.DictReader(f))
    assert list(back[0]) == ["a", "ok", "c", "error"]
    assert json.loads(back[0]["c"]) == [1, 2] and back[1]["error"] == "e" and back[0]["error"] == ""


def test_the_design_grid_spans_single_to_stiff_parallel_springs():
    assert params_of(0.0).model == "single" and params_of(0.0).c_p == 0.0
    p = params_of(1.5)
    assert p.model == "double" and p.k_p == pytest.approx(1.5 * p.k_s)
    with pytest.raises(ValueError):
        params_of(-1.0)


def _dies_unless_allowed(task):
    """A task whose worker process dies (killed, out of memory) until a marker file exists."""
    import os
    from pathlib import Path

    if task["x"] == 2 and not Path(task["marker"]).exists():
        os._exit(1)
    return {"y": 10 * task["x"]}


def test_a_lost_worker_is_not_a_result_and_is_run_again(tmp_path):
    import dask
    import distributed  # noqa: F401 - its config defaults before the override below

    from hopper_planning.study_runner import LOST, StudyIncomplete, run_tasks

    marker = tmp_path / "allowed"
    tasks = [{"x": x, "marker": str(marker)} for x in (1, 2, 3)]
    out = tmp_path / "study"
    logs = []
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        with pytest.raises(StudyIncomplete, match="1 of 3 tasks have no result"):
            run_tasks("t", "1", tasks, _dies_unless_allowed, out, workers=2, log=logs.append)
    assert any(LOST in m for m in logs), logs
    assert len(list((out / "tasks").glob("*.json"))) == 2  # the lost one is not stored
    # An older version stored a lost worker as a result: that file is not a result either.
    stored = {"task": tasks[1], "result": {"ok": False, "error": f"{LOST} KilledWorker: x"}}
    (out / "tasks" / f"{task_key('t', '1', tasks[1])}.json").write_text(json.dumps(stored))
    marker.touch()
    rows = run_tasks("t", "1", tasks, _dies_unless_allowed, out, workers=2, log=logs.append)
    assert "study t: 3 tasks, 2 cached, 1 to run" in logs
    assert [r["y"] for r in rows] == [10, 20, 30] and all(r["ok"] for r in rows)

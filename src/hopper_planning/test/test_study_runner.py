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

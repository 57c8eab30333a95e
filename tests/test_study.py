"""The study runner on a real Dask LocalCluster of 2 worker processes: a small design sweep
with two points that fail on purpose (an unreachable clearance), killed mid-way and resumed:
the second run computes only what the first did not finish."""

import os
import signal
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
STUDY = ROOT / "install/hopper_planning/lib/hopper_planning/study"


def test_design_study_fails_softly_and_resumes_after_a_kill(ros_env, tmp_path):
    cfg = tmp_path / "grid.yaml"
    cfg.write_text("grid:\n  ratio: [1.1, 1.25]\n  clearance: [0.3, 5.0]\n")
    out = tmp_path / "design"
    cmd = [str(STUDY), "design", "--config", str(cfg), "--out", str(out), "--workers", "2"]
    first = subprocess.Popen(
        cmd, env=ros_env, stdout=subprocess.PIPE, text=True, start_new_session=True
    )
    lines = []
    for line in first.stdout:  # kill the study (and its workers) after its first result
        lines.append(line)
        if line.startswith("study: 1/4"):
            os.killpg(first.pid, signal.SIGKILL)
            break
    first.wait(timeout=60)
    assert any(line.startswith("study: 1/4") for line in lines), lines
    done_before = len(list((out / "tasks").glob("*.json")))
    assert 1 <= done_before < 4 and not (out / "results.csv").exists()

    second = subprocess.run(cmd, env=ros_env, capture_output=True, text=True, timeout=600)
    assert second.returncode == 0, second.stdout[-2000:] + second.stderr[-2000:]
    assert f"4 tasks, {done_before} cached, {4 - done_before} to run" in second.stdout
    rows = (out / "results.csv").read_text().splitlines()
    header = rows[0].split(",")
    table = [dict(zip(header, r.split(",", len(header) - 1), strict=False)) for r in rows[1:]]
    assert len(table) == 4
    ok = {(r["ratio"], r["clearance"]): r["ok"] for r in table}
    assert ok == {
        ("1.1", "0.3"): "True",
        ("1.1", "5.0"): "False",
        ("1.25", "0.3"): "True",
        ("1.25", "5.0"): "False",
    }
    report = (out / "report.md").read_text()
    assert "2 failed" in report and "no cycle converged" in report
    assert (out / "design_heatmaps.png").stat().st_size > 10_000
    # Everything is cached now: a third run computes nothing.
    third = subprocess.run(cmd, env=ros_env, capture_output=True, text=True, timeout=300)
    assert "4 cached, 0 to run" in third.stdout, third.stdout


def test_robustness_study_small_population(ros_env, tmp_path):
    """A small Monte Carlo on 2 workers: 24 robots per robot and controller, 50 hops each. The
    double spring keeps hopping open loop; the single spring mostly does not, and PD helps it;
    the apex regulator holds the double spring's apex within a millimetre where open loop
    settles centimetres off, and leaves the single spring's hop as its PD loop plays it."""
    import json

    cfg = tmp_path / "grid.yaml"
    cfg.write_text(
        "grid:\n  robot: [double, single]\n  control: [open, pd, regulated]\n  chunk: [0]\n"
        "  samples: [24]\n"
    )
    out = tmp_path / "robustness"
    cmd = [str(STUDY), "robustness", "--config", str(cfg), "--out", str(out), "--workers", "2"]
    r = subprocess.run(cmd, env=ros_env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    a = json.loads((out / "answer.json").read_text())
    assert set(a) == {f"{r}_{c}" for r in ("double", "single") for c in ("open", "pd", "regulated")}
    assert all(v["samples"] == 24 for v in a.values())
    assert a["double_open"]["hopping_fraction"] >= 0.9, a
    assert a["single_open"]["hopping_fraction"] <= 0.5, a
    assert a["single_pd"]["hopping_fraction"] > a["single_open"]["hopping_fraction"], a
    assert a["double_open"]["lambda_median"] < 1.0, a
    reg, ol = a["double_regulated"], a["double_open"]
    assert reg["hopping_fraction"] == 1.0, reg
    assert abs(reg["steady_error_mm_median"]) <= 0.5 and reg["steady_error_mm_p90"] <= 2.0, reg
    assert ol["steady_error_mm_p90"] > 10.0, ol
    # from 5 cm low the regulator brings them within 2 mm (the open loop has no such row)
    assert reg["settle_hops_median"] <= 10 and reg["settled_within_10_fraction"] >= 0.9, reg
    assert "settle_hops_median" not in ol
    # the single spring's hop leaves no stroke to regulate with: the same robots as PD
    assert a["single_regulated"]["hopping_fraction"] == a["single_pd"]["hopping_fraction"], a
    report = (out / "report.md").read_text()
    assert "24 | " in report and "keep hopping" in report
    assert (out / "robustness.png").stat().st_size > 10_000


def test_calibration_small_fit_improves_on_the_shipped_set_and_resumes(ros_env, tmp_path):
    """Two fitted quantities at one clearance: the shipped set, a Sobol pair, one
    Levenberg-Marquardt step (its Jacobian and three trials), all on 2 workers; the best is no
    worse than the shipped set, and a rerun computes nothing."""
    import json

    cfg = tmp_path / "cal.yaml"
    cfg.write_text(
        "settings:\n  samples: 2\n  iterations: 1\n  fit: [k_p, c_p]\n"
        "  clearances: [0.3]\n  eigen: false\n"
    )
    out = tmp_path / "calibrate"
    cmd = [str(STUDY), "calibrate", "--config", str(cfg), "--out", str(out), "--workers", "2"]
    r = subprocess.run(cmd, env=ros_env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    a = json.loads((out / "answer.json").read_text())
    assert a["candidates"] == 8, a
    assert a["best_cost"] <= a["shipped_cost"] and set(a["best_theta"]) == {"k_p", "c_p"}
    assert len(a["residuals"]) == 6 and a["eigenvalues_within_0_15"] is None
    report = (out / "report.md").read_text()
    assert "| k_p [N/m] |" in report and "double 0.3 m" in report
    assert (out / "calibration_residuals.png").stat().st_size > 10_000
    again = subprocess.run(cmd, env=ros_env, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and "0 to run" in again.stdout, again.stdout
    assert json.loads((out / "answer.json").read_text())["best_cost"] == a["best_cost"]

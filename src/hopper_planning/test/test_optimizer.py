"""The optimizer on the default parameters: convergence, the paper's shapes, playback agreement,
stability of the return maps, failure reports. Tolerances are stated where they are used."""

import json

import numpy as np
import pytest

from hopper_description.model import HopperModel
from hopper_description.parameters import default_params
from hopper_planning import analysis
from hopper_planning.optimizer import CYCLES, OptimizationError, solve_hop
from hopper_planning.reproduce import CLEARANCES, PD_GAINS, main, solve_series


@pytest.fixture(scope="module")
def models():
    return {m: HopperModel(default_params(m)) for m in ("single", "double")}


@pytest.fixture(scope="module")
def hops(models):
    """All ten solves (two models x five clearances), with continuation."""
    return {m: solve_series(models[m]) for m in models}


def test_all_ten_solves_converge_within_the_force_limit(hops, models):
    for m, series in hops.items():
        assert sorted(series) == list(CLEARANCES)
        for h, hop in series.items():
            assert hop.solver["success"], (m, h, hop.solver)
            assert hop.solver["constraint_violation"] < 1e-7
            assert hop.f_max <= models[m].params.f_peak
            # The apex of the solution has the requested clearance and zero momentum.
            x0 = hop.apex_state
            assert models[m].foot_height(x0[:3]) == pytest.approx(h, abs=1e-9)
            assert models[m].momentum(x0[3:]) == pytest.approx(0.0, abs=1e-9)


def test_double_needs_35_percent_less_peak_force_at_every_clearance(hops):
    for h in CLEARANCES:
        ratio = hops["double"][h].f_max / hops["single"][h].f_max
        assert ratio <= 0.65, (h, ratio)


def test_double_has_twice_the_mechanical_efficiency_at_high_hops(hops, models):
    for h in (0.3, 0.4, 0.5):
        e_d = analysis.efficiency(models["double"], hops["double"][h])
        e_s = analysis.efficiency(models["single"], hops["single"][h])
        assert e_d["eta_mech"] >= 2.0 * e_s["eta_mech"], (h, e_d, e_s)
        for e in (e_d, e_s):
            assert 0 < e["eta_elec"] < 1 and 0 < e["eta_mech"] < 1


def test_playback_in_the_simulator_reproduces_the_next_apex_within_1_mm(hops, models):
    for m, series in hops.items():
        for h, hop in series.items():
            v = analysis.validate(models[m], hop)
            assert v["apex_position_error_m"] < 1e-3, (m, h, v)


def test_return_map_stability_at_0_3_m(hops, models):
    single = analysis.return_map(models["single"], hops["single"][0.3])
    # Not asymptotically stable: a neutral direction (shifting the mover) and worse.
    assert single.max_modulus >= 1.0 - 1e-3, single.eigenvalues
    pd = analysis.return_map(models["single"], hops["single"][0.3], **PD_GAINS)
    assert pd.max_modulus <= 0.6, pd.eigenvalues
    double = analysis.return_map(models["double"], hops["double"][0.3])
    assert double.max_modulus < 1.0, double.eigenvalues
    for rm in (single, pd, double):
        assert rm.fixed_point_residual < 1e-3


def test_cheapest_cycles_are_the_papers(models):
    costs = {}
    for name, (m, _phases, _desc) in CYCLES.items():
        costs[name] = (m, solve_hop(models[m], 0.3, name).cost)
    for m, best in (("double", "double_paper"), ("single", "single")):
        mine = {c: v for c, (mm, v) in costs.items() if mm == m}
        assert min(mine, key=mine.get) == best, mine


def test_unreachable_clearance_reports_failure(models):
    weak = HopperModel(default_params("single").replace(f_peak=60.0, f_continuous=50.0))
    with pytest.raises(OptimizationError) as e:
        solve_hop(weak, 0.5)
    r = e.value.report
    assert not r["success"] and r["status"] and np.isfinite(r["iterations"])
    assert "did not converge" in str(e.value) and "constraint violation" in str(e.value)


def test_reproduce_writes_report_and_results(tmp_path, capsys):
    assert main(["--out", str(tmp_path)]) == 0
    r = json.loads((tmp_path / "results.json").read_text())
    assert set(r["eigenvalues"]) == {"single_open", "single_pd", "double_open"}
    assert set(r["models"]["double"]["table"]) == {"0.1", "0.2", "0.3", "0.4", "0.5"}
    md = (tmp_path / "report.md").read_text()
    assert "250.1" in md and "1.711" in md  # the paper's numbers beside ours
    for f in (
        "fig4a_body_height",
        "fig4b_forces_all_clearances",
        "fig4c_deflections",
        "fig4d_force_comparison",
    ):
        assert (tmp_path / f"{f}.png").stat().st_size > 5000
    assert len(list((tmp_path / "trajectories").glob("*.npz"))) == 10
    assert "[4/4]" in capsys.readouterr().out

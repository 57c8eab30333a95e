"""The optimizer on the default parameters: convergence, the paper's shapes, playback agreement,
stability of the return maps, failure reports. Tolerances are stated where they are used."""

import json

import numpy as np
import pytest

from hopper_control.trajectory_file import load_trajectory, save_trajectory
from hopper_description.model import HopperModel
from hopper_description.parameters import default_params
from hopper_planning import analysis, closed_loop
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


@pytest.fixture(scope="module")
def files(hops, models, tmp_path_factory):
    """The 0.3 m trajectory files as the controller loads them."""
    d = tmp_path_factory.mktemp("traj")
    out = {}
    for m in models:
        save_trajectory(d / f"{m}.npz", hops[m][0.3], models[m])
        out[m] = load_trajectory(d / f"{m}.npz", models[m].params)
    return out


def test_return_maps_of_the_1khz_loop_at_0_3_m(files, models):
    """The paper's verdicts for the loop the nodes run (time reset at the detected touchdown,
    flight pull, zero-order hold), linearized at the loop's own fixed point: single open loop
    unstable, PD on y stable, double stable open loop; each eigenvalue confirmed within 0.1
    (0.2 relative for the unstable one) by the first hop of a run kicked along its
    eigenvector."""
    cases = {
        "single_open": ("single", {}),
        "single_pd": ("single", PD_GAINS),
        "double_open": ("double", {}),
    }
    lam = {}
    for case, (m, gains) in cases.items():
        at_optimum = closed_loop.loop_return_map(models[m], files[m], **gains)
        start, residual = closed_loop.loop_fixed_point(models[m], files[m], at_optimum, **gains)
        rm = closed_loop.loop_return_map(models[m], files[m], **gains, start=start)
        # One hop from the fixed point lands nearer it than from the optimal apex.
        assert residual <= at_optimum.start_residual and residual < 1.5, (case, residual)
        check = closed_loop.error_ratios(models[m], files[m], rm, **gains, hops=2)
        lam[case] = rm.max_modulus
        tol = 0.2 * rm.max_modulus if rm.max_modulus > 1 else 0.1
        assert abs(check["first_hop_ratio"] - rm.max_modulus) < tol, (case, rm, check)
        assert rm.misfit < 0.1, (case, rm)
    assert lam["single_open"] > 1.5 and lam["single_pd"] < 0.6 and lam["double_open"] < 0.9, lam


def test_double_open_loop_decays_as_its_eigenvalue_over_six_hops(files, models):
    """Kicked 3 mm, the double-spring loop's mode decays per hop as its eigenvalue at that
    amplitude (the map's slope grows with the amplitude: a few hundredths from 0.3 to 3 mm);
    over three hops and more the growth agrees within 5 %."""
    rm = closed_loop.loop_return_map(models["double"], files["double"], sizes=(30.0,))
    check = closed_loop.error_ratios(models["double"], files["double"], rm)
    assert check["hops_used"] >= 4 and check["checked"] and check["agrees"], (rm, check)


def test_the_robot_pays_for_the_flight_pull_and_the_least_pull_keeps_it_small(files, models):
    """The efficiency of what the robot does (hold included) beside the paper's definition;
    the least pull holds the same hop as a constant hold for a fraction of its energy."""
    m, tf = models["double"], files["double"]
    paper = analysis.efficiency(m, tf.hop)
    robot = closed_loop.robot_efficiency(m, tf, paper["E_loss_passive_J"])
    constant = closed_loop.robot_efficiency(
        m, closed_loop.with_constant_hold(tf), paper["E_loss_passive_J"]
    )
    assert 0 < robot["E_elec_flight_J"] < 0.25 * constant["E_elec_flight_J"]
    assert constant["eta_elec"] < robot["eta_elec"] < paper["eta_elec"]
    assert robot["eta_mech"] == pytest.approx(paper["eta_mech"], rel=0.05)
    a = closed_loop.steady_apex(m, tf, hops=8)["apex_clearance_m"]
    b = closed_loop.steady_apex(m, closed_loop.with_constant_hold(tf), hops=8)["apex_clearance_m"]
    np.testing.assert_allclose(a, b, atol=2e-4)  # the same hop


def test_the_1khz_loop_holds_the_optimum_within_1_mm(files, models):
    """Lockstep at 1 kHz, noise-free sensors: double open loop and single with PD."""
    for m, gains in (("double", {}), ("single", PD_GAINS)):
        s = closed_loop.steady_apex(models[m], files[m], **gains)
        assert abs(s["steady_m"] - 0.3) < 1e-3, (m, s)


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
    assert main(["--out", str(tmp_path), "--eigen-clearances", "0.3"]) == 0
    r = json.loads((tmp_path / "results.json").read_text())
    ev = r["eigenvalues"]
    assert set(ev) == {"single_open", "single_pd", "double_open", "double_regulated"}
    # the apex regulator makes the double spring's stable loop faster, its integral a coordinate
    reg, open_ = ev["double_regulated"]["0.3"], ev["double_open"]["0.3"]
    assert reg["section"][-1] == "regulator_integral" and reg["apex_regulation"]
    assert reg["max_modulus"] < 0.8 * open_["max_modulus"] < 1.0
    assert set(r["models"]["double"]["table"]) == {"0.1", "0.2", "0.3", "0.4", "0.5"}
    md = (tmp_path / "report.md").read_text()
    assert "250.1" in md and "1.711" in md  # the paper's numbers beside ours
    assert "eta_elec robot" in md and "multi-hop" in md
    row = r["models"]["double"]["table"]["0.3"]
    assert row["robot"]["eta_elec"] < row["eta_elec"]  # the pull in flight costs
    for f in (
        "fig4a_body_height",
        "fig4b_forces_all_clearances",
        "fig4c_deflections",
        "fig4d_force_comparison",
    ):
        assert (tmp_path / f"{f}.png").stat().st_size > 5000
    assert len(list((tmp_path / "trajectories").glob("*.npz"))) == 10
    assert "[4/4]" in capsys.readouterr().out
    # The same code and inputs again: the whole result is found by its content key.
    assert main(["--out", str(tmp_path), "--eigen-clearances", "0.3"]) == 0
    assert "reused" in capsys.readouterr().out
    assert json.loads((tmp_path / "results.json").read_text()) == r
    # A changed input runs again; the return maps it does not touch come from their cache.
    (tmp_path / "report.md").unlink()
    assert main(["--out", str(tmp_path), "--eigen-clearances", "0.3", "0.1"]) == 0
    log = capsys.readouterr().out
    assert "[1/4]" in log and "4 cached, 3 to run" in log, log[-2000:]
    again = json.loads((tmp_path / "results.json").read_text())["eigenvalues"]
    assert again["double_open"]["0.3"] == ev["double_open"]["0.3"]
    assert set(again["double_open"]) == {"0.1", "0.3"}


def test_a_standing_double_spring_robot_climbs_back_to_its_cycle(files, models):
    """The motor was off and the robot came to rest standing (its last touchdown long ago):
    the controller restarts the profile there and the open-loop-stable robot climbs back to
    0.3 m by itself."""
    from hopper_sim.hybrid import HybridSimulator

    m = models["double"]
    sim = HybridSimulator(m, files["double"].apex_state)
    for _ in range(15000):  # zero current: it bounces down to rest
        sim.advance(0.0, 1e-3, record=False)
    assert sim.domain.stance and abs(sim.x[3:]).max() < 1e-3
    loop = closed_loop.NodeLoop(m, files["double"], x0=sim.x)
    loop.chain.estimator.est.t_touchdown = -384.0  # as the estimator reports it then
    apexes = [m.foot_height(loop.next_apex().x[:3]) for _ in range(25)]
    assert apexes[0] < 0.05 and all(np.diff(apexes) > 0), apexes  # climbing
    assert abs(apexes[-1] - 0.3) < 0.005, apexes

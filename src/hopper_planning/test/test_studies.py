"""Pieces of the studies that need no cluster: the calibration's parameter map and residuals,
the robustness population."""

import numpy as np
import pytest

from hopper_description.parameters import default_params
from hopper_planning import calibrate_study, robustness_study
from hopper_planning.reproduce import PAPER_TABLE


def test_the_shipped_set_is_a_point_of_the_calibration_box():
    base = default_params("double")
    theta = calibrate_study.theta_of_params(base)
    double, single = calibrate_study.params_of(theta)
    for k in ("m_body", "m_mover", "m_foot", "k_p", "k_s", "c_b", "c_p", "c_s", "y_stroke"):
        assert getattr(double, k) == pytest.approx(getattr(base, k), rel=1e-12), k
    # the single-spring robot is the same robot without the parallel spring and its damping
    assert single.k_p == 0.0 and single.c_p == 0.0 and single.model == "single"
    assert single.m_mover == double.m_mover and single.k_s == double.k_s
    for k, (lo, hi, _unit) in calibrate_study.BOUNDS.items():
        assert lo <= theta[k] <= hi, k


def test_calibration_residuals_are_relative_to_the_paper():
    r = calibrate_study.evaluate({"theta": {"k_p": 9000.0}, "clearances": [0.3], "eigen": False})
    assert not r["errors"] and set(r["table"]) == {"double_0.3", "single_0.3"}
    f_max, _eta_mech, eta_elec = r["table"]["double_0.3"]
    paper = PAPER_TABLE["double"][0.3]
    assert r["residuals"]["double 0.3 F_max"] == pytest.approx((f_max - paper[0]) / paper[0])
    assert r["residuals"]["double 0.3 eta_elec"] == pytest.approx((eta_elec - paper[2]) / paper[2])
    v = np.array(list(r["residuals"].values()))
    assert r["cost"] == pytest.approx(v @ v) and len(v) == 6


def test_the_robustness_population_stays_in_its_bounds():
    base = default_params("single")
    rng = np.random.default_rng(1)
    for _ in range(200):
        p = robustness_study.sample_params(base, rng)
        for k, e in robustness_study.ERRORS.items():
            ref = getattr(base, k)
            assert abs(getattr(p, k) - ref) <= e * abs(ref) + 1e-15, k
        assert p.k_p == 0.0 and p.c_p == 0.0  # the single-spring robot stays single
    t = {"robot": "double", "control": "open", "chunk": 3}
    assert robustness_study.seed_of(t) == robustness_study.seed_of(dict(t))
    assert robustness_study.seed_of(t) != robustness_study.seed_of({**t, "chunk": 4})


def test_calibration_candidate_with_its_three_return_maps():
    r = calibrate_study.evaluate({"theta": {}, "clearances": [0.3], "eigen": True})
    lam = r["eigenvalues"]
    assert lam["single_open"] > 1.0 > lam["double_open"] and lam["single_pd"] < 1.0, lam
    assert r["residuals"]["|lambda| double_open"] == pytest.approx(
        (lam["double_open"] - 0.803) / 1.5
    )

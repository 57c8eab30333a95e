"""The phase estimator against simulator truth, for every sensor set, without ROS."""

import numpy as np
import pytest

from hopper_control.estimator import EstimatorConfig, PhaseEstimator, SampleEstimator
from hopper_description.model import Domain, HopperModel
from hopper_description.parameters import default_params
from hopper_sim.hybrid import HybridSimulator, apex_state
from hopper_sim.sensors import SENSOR_SETS, SensorConfig, SensorModel

MODEL = HopperModel(default_params("double"))
PERIOD = 1e-3
HOLD = -8.0  # [N] keeps the mover on its stop in flight (as the controller's hold does)


def run(sensor_set: str, seconds: float = 2.0, seed: int = 1):
    """Zero-force hops with the flight hold: truth and estimate per period."""
    sim = HybridSimulator(MODEL, apex_state(MODEL, 0.3))
    sensors = SensorModel(MODEL.params, SensorConfig(sensor_set=sensor_set, seed=seed))
    pos_m, vel_m = SENSOR_SETS[sensor_set]
    est = PhaseEstimator(
        MODEL, EstimatorConfig(period=PERIOD, measured_pos=pos_m, measured_vel=vel_m)
    )
    x0 = sim.x.copy()
    est.reset(x0)
    rows = []
    for k in range(int(seconds / PERIOD)):
        sim.advance(HOLD, PERIOD, record=False)
        pos, vel = sensors.measure(sim.x)
        out = est.update((k + 1) * PERIOD, pos, vel, HOLD)
        rows.append((sim.domain, sim.x.copy(), sim.hops, out))
    return rows


@pytest.mark.parametrize("sensor_set", sorted(SENSOR_SETS))
def test_estimator_tracks_domain_and_state_of_the_simulator(sensor_set):
    rows = run(sensor_set)
    phase = np.mean([d.stance == o.domain.stance for d, _x, _h, o in rows])
    assert phase > 0.98, phase  # flight or stance: what the playback's time reset needs
    agree = np.mean([int(d) == int(o.domain) for d, _x, _h, o in rows])
    # Without velocities the mover held at its stop (D1) and a mover a micrometre below it
    # (D2) look alike in flight: only the contact phase is asked of the positions-only set.
    assert agree > (0.5 if sensor_set == "positions" else 0.97), agree
    err = np.array([np.abs(o.x[:3] - x[:3]).max() for _d, x, _h, o in rows])
    assert np.median(err) < 2e-3, np.median(err)
    # Touchdowns: the estimator's hop count follows the true one within two periods.
    true_td = [i for i in range(1, len(rows)) if rows[i][2] > rows[i - 1][2]]
    est_td = [i for i, r in enumerate(rows) for e in r[3].events if e[0] == "touchdown"]
    assert len(true_td) >= 2 and len(est_td) == len(true_td), (true_td, est_td)
    assert all(0 <= e - t <= 2 for t, e in zip(true_td, est_td, strict=True))
    # One apex event per flight after the first touchdown.
    apexes = [i for i, r in enumerate(rows) for e in r[3].events if e[0] == "apex"]
    assert len(true_td) - 1 <= len(apexes) <= len(true_td) + 1, (apexes, true_td)


def test_time_since_touchdown_resets_at_each_detected_touchdown():
    rows = run("full", seconds=1.5)
    tds = [i for i, r in enumerate(rows) for e in r[3].events if e[0] == "touchdown"]
    assert tds
    for i in tds:
        assert rows[i][3].time_since_touchdown == pytest.approx(0.0, abs=2 * PERIOD)
    assert np.isnan(rows[0][3].time_since_touchdown)


def test_sample_estimator_answers_resends_bridges_gaps_and_restarts():
    se = SampleEstimator(MODEL, EstimatorConfig(period=PERIOD))
    sim = HybridSimulator(MODEL, apex_state(MODEL, 0.3))
    nan3 = np.full(3, np.nan)
    out, rep = se.update(0.0, sim.x[:3], nan3, HOLD)  # positions only: velocities unmeasured
    assert not rep and se.est.cfg.measured_vel == (False, False, False)
    again, rep = se.update(0.0 + 1e-5, sim.x[:3], nan3, HOLD)
    assert rep and again is out and se.counts["resent"] == 1
    for _ in range(5):  # five periods, one sample: four lost in transport
        sim.advance(HOLD, PERIOD, record=False)
    out, rep = se.update(5 * PERIOD, sim.x[:3], nan3, HOLD)
    assert not rep and se.counts["predicted"] == 4
    assert np.abs(out.x[:3] - sim.x[:3]).max() < 1e-3
    se.update(1 * PERIOD, sim.x[:3], nan3, float("nan"))  # time went back: a new filter
    assert se.counts["restarts"] == 1
    assert se.est.domain == Domain.FLIGHT_LOCKED


def test_touchdown_is_predicted_in_flight_to_a_fraction_of_a_period():
    rows = run("full", seconds=1.2)
    true_td = [i for i in range(1, len(rows)) if rows[i][2] > rows[i - 1][2]]
    assert true_td
    for i_td in true_td:
        t_td_true = None
        for i in range(i_td - 6, i_td):  # the periods before the true touchdown
            ttd = rows[i][3].time_to_touchdown
            assert np.isfinite(ttd), (i, i_td)
            predicted = (i + 1) * PERIOD + ttd  # the sample's time + the prediction
            if t_td_true is None:
                t_td_true = predicted
            assert abs(predicted - t_td_true) < 0.05 * PERIOD  # a steady prediction
        assert (i_td) * PERIOD <= t_td_true <= (i_td + 1) * PERIOD + 1e-6
    assert all(np.isnan(r[3].time_to_touchdown) for r in rows if r[3].domain.stance)


def test_no_touchdown_is_predicted_within_min_flight_of_a_lift_off():
    # A lift-off this soon may be an internal impact's shock in a long stance: a touchdown
    # predicted then (the foot is still at the ground) would restart the profile mid-stance.
    rows = run("full", seconds=1.2)
    i_td = next(i for i in range(1, len(rows)) if rows[i][2] > rows[i - 1][2])
    _d, x, _h, out = rows[i_td - 3]  # a flight three periods before a touchdown
    _d, x_next, _h, out_next = rows[i_td - 2]
    assert np.isfinite(out_next.time_to_touchdown)
    for since_liftoff, predicted in ((0.5, False), (1.5, True)):  # [min_flight]
        est = PhaseEstimator(MODEL, EstimatorConfig(period=PERIOD))
        est.reset(x, out.domain)
        est._t_liftoff = out.t - since_liftoff * est.cfg.min_flight
        o = est.update(out_next.t, x_next[:3], x_next[3:], HOLD)
        assert np.isfinite(o.time_to_touchdown) == predicted
        if predicted:
            assert o.time_to_touchdown == pytest.approx(out_next.time_to_touchdown, abs=PERIOD)


def test_the_compiled_period_agrees_with_its_python_source():
    sim = HybridSimulator(MODEL, apex_state(MODEL, 0.3))
    sensors = SensorModel(MODEL.params, SensorConfig(seed=3))
    fast = PhaseEstimator(MODEL, EstimatorConfig(period=PERIOD))
    slow = PhaseEstimator(MODEL, EstimatorConfig(period=PERIOD), compiled=False)
    for est in (fast, slow):
        est.reset(sim.x)
    kinds = set()
    for k in range(700):  # a touchdown, its stance and the lift-off
        sim.advance(HOLD, PERIOD, record=False)
        pos, vel = sensors.measure(sim.x)
        a = fast.update((k + 1) * PERIOD, pos, vel, HOLD)
        b = slow.update((k + 1) * PERIOD, pos, vel, HOLD)
        assert a.domain == b.domain and a.events == b.events and a.hop_index == b.hop_index
        kinds.update(e[0] for e in a.events)
        np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-9)
        for f in ("confidence", "time_since_touchdown", "time_to_touchdown", "foot_height",
                  "ground_force", "hardstop_force", "energy"):  # fmt: skip
            assert getattr(a, f) == pytest.approx(getattr(b, f), abs=1e-9, nan_ok=True), f
    assert {"touchdown", "liftoff"} <= kinds

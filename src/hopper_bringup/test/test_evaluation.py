"""The run evaluation shared by the bringup's watcher and analyze_bag, without ROS."""

import math

import pytest

from hopper_bringup.evaluation import RunEvaluation
from hopper_description.parameters import default_params

PERIOD = 1e-3


def feed(ev: RunEvaluation, hops=4, delay=2, wrong_every=50):
    """Synthetic run: flight 0.4 s (D1), stance 0.1 s (D3); the estimate lags the true
    touchdown by ``delay`` periods and is wrong once every ``wrong_every`` samples."""
    k, n = 0, 0
    for hop in range(hops):
        for phase, dur in ((1, 0.4), (3, 0.1)):
            for _ in range(round(dur / PERIOD)):
                t = k * PERIOD
                true_hop = hop + (phase == 3)
                ev.truth(t, phase, true_hop, 0.3 + 0.01 * hop if phase == 1 else 0.0)
                est = phase
                in_stance = phase == 3 and (k - round((hop * 0.5 + 0.4) / PERIOD)) < delay
                if in_stance:
                    est = 1  # the touchdown is seen late
                if n % wrong_every == 1 and phase == 1:
                    est = 2
                ev.estimate(t, est, u=100.0 if phase == 3 else -5.0, yd=0.2)
                n += 1
                k += 1
            t_event = (k - round(dur / PERIOD)) * PERIOD
            if phase == 3:
                ev.event(t_event + delay * PERIOD, "touchdown", hop + 1)
                ev.event(k * PERIOD, "liftoff", hop + 1)
        ev.event(k * PERIOD + 0.2, "apex", hop + 1, 0.31 + 0.01 * hop, 0.82, 10.0)
    return k


def test_estimator_accuracy_and_touchdown_delay():
    ev = RunEvaluation(0.3, events_from_samples=True)
    k = feed(ev, hops=4, delay=2)
    acc = ev.estimator_accuracy()
    assert acc["samples_compared"] == k
    wrong = 4 * 2 + sum(1 for n in range(k) if n % 50 == 1)  # approximately
    assert acc["domain_agreement"] == pytest.approx(1 - wrong / k, abs=0.01)
    assert acc["touchdown_delay_s_max"] == pytest.approx(2 * PERIOD, abs=1e-9)


def test_per_hop_table_and_target_held():
    ev = RunEvaluation(0.3, switches={2: 0.35}, keep_samples=True, events_from_samples=True)
    feed(ev, hops=4)
    rows = ev.hops(default_params("double"))
    assert [r["hop"] for r in rows] == [1, 2, 3, 4]
    assert [r["target_m"] for r in rows] == [0.3, 0.3, 0.35, 0.35]
    r = rows[1]
    assert r["stance_s"] == pytest.approx(0.1 - 2 * PERIOD, abs=1e-9)
    assert r["peak_force_N"] == 100.0
    # 100 N over 0.1 s and 5 N over 0.4 s at 0.2 m/s, trapezoidal over the samples.
    assert r["mechanical_work_J"] == pytest.approx(100 * 0.2 * 0.1 + 5 * 0.2 * 0.4, rel=0.02)
    assert r["electrical_energy_J"] > r["mechanical_work_J"]
    held = ev.target_held(after_hop=0, tolerance=0.005)
    assert not held["held"]  # hop 3 reaches 0.33 against 0.35
    assert held["max_abs_error_m"] == pytest.approx(0.02, abs=1e-9)
    # A switch starts a transient of its own: hop 3 is left out like the first hop.
    settled = ev.target_held(after_hop=1, tolerance=0.005)
    assert settled["hops_checked"] == 2  # hops 2 and 4: 0.32 - 0.3, 0.34 - 0.35
    assert settled["mean_error_m"] == pytest.approx(0.005, abs=1e-9)
    ev2 = RunEvaluation(0.32, events_from_samples=True)
    feed(ev2, hops=3)
    ok = ev2.target_held(after_hop=0, tolerance=0.0101)
    assert ok["held"] and ok["hops_checked"] == 3


def test_true_apexes_come_from_the_truth_stream():
    ev = RunEvaluation(0.3, events_from_samples=True)
    feed(ev, hops=3)
    rows = ev.hops()
    assert rows[0]["apex_clearance_true_m"] == pytest.approx(0.31)
    assert rows[1]["apex_clearance_true_m"] == pytest.approx(0.32)
    assert rows[2]["apex_clearance_true_m"] is None  # no flight after the last apex
    assert math.isnan(RunEvaluation(0.3).estimator_accuracy()["domain_agreement"])


def test_true_events_give_apexes_and_touchdown_delays_without_samples():
    ev = RunEvaluation(0.3)
    ev.true_event(0.40, "touchdown", 1, 0.0)
    ev.event(0.402, "touchdown", 1)
    ev.true_event(0.70, "apex", 1, 0.305)
    ev.event(0.701, "apex", 1, 0.304, 0.82, 10.0)
    ev.truth(0.5, 3, 1, 0.0)  # a sample: compared, but gives no apex without events
    ev.estimate(0.5, 3)
    (row,) = ev.hops()
    assert row["apex_clearance_true_m"] == 0.305 and row["apex_clearance_est_m"] == 0.304
    acc = ev.estimator_accuracy()
    assert acc["touchdown_delay_s_max"] == pytest.approx(0.002)
    assert acc["domain_agreement"] == 1.0 and acc["samples_compared"] == 1


def test_a_hop_without_recorded_energy_has_no_efficiency():
    import math

    from hopper_bringup.analyze_bag import efficiency

    assert efficiency(1.0, 4.0) == 0.25
    assert all(math.isnan(efficiency(1.0, e)) for e in (0.0, -1e-12, math.nan))

"""The compiled batch loop: the controller's law compiled from its own source gives the same
numbers as the Python controller, and the loop over many robots hops as the offline node loop
(the estimator, the controller chain and the simulator core) does, hop by hop."""

import math

import numpy as np
import pytest

from hopper_control import controller as law
from hopper_control import estimator as est
from hopper_description.actuator import ActuatorLimits
from hopper_description.model import HopperModel
from hopper_description.parameters import default_params
from hopper_planning import batch_loop, robustness_study
from hopper_planning.closed_loop import NodeLoop, trajectory_of
from hopper_planning.optimizer import solve_best


@pytest.fixture(scope="module")
def trajs():
    out = {}
    for name in ("double", "single"):
        model = HopperModel(default_params(name))
        out[name] = (model, trajectory_of(solve_best(model, 0.3), model))
    return out


def test_the_compiled_law_is_the_controllers(trajs):
    model, tf = trajs["double"]
    ctrl = law.PlaybackController(tf, ActuatorLimits(model.params, thermal=False))
    prof = ctrl._profile
    rng = np.random.default_rng(0)
    for _ in range(300):
        tau = rng.choice([math.nan, rng.uniform(-0.01, tf.duration + 0.05)])
        y, yd = rng.uniform(0, 0.03), rng.uniform(-1, 1)
        ttd = rng.choice([math.nan, rng.uniform(0, 0.01)])
        delay, locked = rng.integers(0, 4) * 1e-3, bool(rng.integers(0, 2))
        kp, kd = rng.choice([0.0, 1000.0]), rng.choice([0.0, 60.0])
        scale = rng.choice([1.0, rng.uniform(0.5, 3.0)])
        profile = prof._replace(kp=kp, kd=kd, lock_force=20.0, lock_duration=0.01, scale=scale)
        args = (tau, y, yd, ttd, delay, 1e-3, locked, profile)
        assert batch_loop._playback_command(*args) == pytest.approx(
            law.playback_command(*args), abs=1e-12
        )
        r = (tau, bool(rng.integers(0, 2)), rng.uniform(0, 1), tf.duration, 0.5)
        assert batch_loop._since_restart(*r) == pytest.approx(law.since_restart(*r), nan_ok=True)
        g = (rng.choice([math.nan, rng.uniform(-0.1, 0.1)]), rng.uniform(-0.5, 0.5),
             rng.uniform(0, 1), rng.uniform(0, 1), ctrl.per_metre, 0.5, ctrl.scale_max)  # fmt: skip
        assert batch_loop._regulate_apex(*g) == pytest.approx(law.regulate_apex(*g))
    ahead = np.array([0.02, 0.01, -0.005, -0.02])
    assert batch_loop._predicted_touchdown(ahead, 0.03, 1e-3) == est.predicted_touchdown(
        ahead, 0.03, 1e-3
    )


@pytest.mark.parametrize("name,gains,delay,tol", [
    ("double", {}, 0, 1e-6),
    ("double", {}, 2, 1e-6),
    ("single", {"kp": 1000.0, "kd": 60.0}, 0, 1e-4),
])  # fmt: skip
def test_the_batch_loop_hops_as_the_node_loop(trajs, name, gains, delay, tol):
    """Noise-free: the same apexes as NodeLoop over 12 hops (the estimator's filter sees the
    true state there; the single-spring robot's PD makes it more sensitive)."""
    model, tf = trajs[name]
    nl = NodeLoop(model, tf, delay=delay, **gains)
    ref = np.array([model.foot_height(nl.next_apex().x[:3]) for _ in range(12)])
    apex, status = batch_loop.run_loops([model] * 3, tf, delays=delay, hops=12, **gains)
    assert (status == 0).all()
    np.testing.assert_allclose(apex, np.broadcast_to(ref, apex.shape), atol=tol)
    assert abs(ref[-1] - 0.3) < 1e-3


def test_noise_and_delay_per_robot_and_a_robot_that_cannot_hop(trajs):
    model, tf = trajs["double"]
    heavy = HopperModel(model.params.replace(m_body=8.0))  # the profile barely lifts it
    apex, status = batch_loop.run_loops(
        [model, model, heavy], tf, delays=[0, 3, 0], noise=(2e-5, 2e-3), hops=50
    )
    per = robustness_study.summarize(apex, status)
    assert list(per["hopping"]) == [True, True, False], apex[:, :5]
    assert abs(per["steady_error_m"][0]) < 2e-3 and per["spread_m"][0] < 1e-3
    again, _ = batch_loop.run_loops([model], tf, delays=3, noise=(2e-5, 2e-3), hops=50, seeds=[1])
    np.testing.assert_array_equal(again[0], apex[1])  # seeded: the same noise, the same run
    with pytest.raises(ValueError, match="0 to 3"):
        batch_loop.run_loops([model], tf, delays=4, hops=1)


def test_eigenvalue_estimate_of_a_known_transient():
    for lam in (0.3, 0.7, -0.5):
        apex = 0.3 + 0.01 * lam ** np.arange(30)
        assert robustness_study.eigen_estimate(apex) == pytest.approx(abs(lam), abs=1e-9)
    assert math.isnan(robustness_study.eigen_estimate(np.full(30, 0.3)))


def mismatched(model):
    """The robot of the graph's mismatch tests: every damping ×1.5, the series spring ×0.9."""
    p = model.params
    return HopperModel(
        p.replace(c_b=1.5 * p.c_b, c_p=1.5 * p.c_p, c_s=1.5 * p.c_s, k_s=0.9 * p.k_s)
    )


def test_the_regulator_holds_the_apex_of_a_robot_whose_model_is_wrong(trajs):
    """The chain the nodes run (estimator, controller, simulator core), noise-free: the
    mismatched double spring settles 7 cm low open loop and within 2 mm from hop 15 with the
    regulator; the compiled batch loop runs the same regulator to the same apexes."""
    model, tf = trajs["double"]
    robot = mismatched(model)
    on = law.ControllerConfig(apex_regulation=True)
    nl = NodeLoop(robot, tf, believed=model, controller=on)
    ref = np.array([robot.foot_height(nl.next_apex().x[:3]) for _ in range(30)])
    assert np.abs(ref[14:] - 0.3).max() < 2e-3, ref
    scale = nl.chain.controller.scale
    assert 1.3 < scale < nl.chain.controller.scale_max  # the mismatch needs a stronger stance
    apex, status = batch_loop.run_loops(
        [robot], tf, hops=30, regulated=True, traj_params=model.params
    )
    assert status[0] == 0
    np.testing.assert_allclose(apex[0], ref, atol=2e-4)
    open_loop, _ = batch_loop.run_loops([robot], tf, hops=30, traj_params=model.params)
    assert open_loop[0, -1] < 0.3 - 0.05  # what the regulator corrects

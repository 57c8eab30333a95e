"""Re-planning from the hops: the robot as built, hopping in the loop the nodes run with the
model's trajectory, is identified from the windows of its hops, its hop re-optimized for the
identified set, and that hop costs what the true robot's optimum costs; a fit the hops do not
pin down is refused with the reason."""

import pytest

from hopper_control.controller import ControllerConfig
from hopper_description.model import HopperModel
from hopper_description.parameters import config_dir, default_params, load_params
from hopper_planning.closed_loop import NodeLoop, settled_hop_energy, trajectory_of
from hopper_planning.identification import fit_hops
from hopper_planning.optimizer import solve_best
from hopper_planning.replan import HopCollector, replan
from hopper_sim.sensors import SensorConfig

REGULATED = ControllerConfig(apex_regulation=True)


@pytest.fixture(scope="module")
def robot():
    """The model, the robot as built, the model's 0.3 m hop, and 4 hops' windows (after 5: the
    regulator has settled, the hops barely differ, and a single-stage fit from the model's
    values finds a minimum with k_s 60 % low)."""
    model = HopperModel(default_params("double"))
    built = HopperModel(load_params(config_dir() / "double_spring_as_built.yaml"))
    tf = trajectory_of(solve_best(model, 0.3), model)
    nl = NodeLoop(built, tf, believed=model, controller=REGULATED, sensors=SensorConfig())
    col = HopCollector(hops=4, skip=5)
    while not col.done:
        samples = []
        nl.next_apex(samples=samples)
        col.take(samples)
    return model, built, tf, col


def energy_per_hop(robot: HopperModel, traj, believed) -> float:
    """Electrical energy [J] of one hop of the loop once it has settled."""
    return settled_hop_energy(robot, traj, believed=believed, controller=REGULATED)[0]


def test_the_robot_is_identified_and_its_replanned_hop_costs_its_optimum(robot, tmp_path):
    model, built, tf, col = robot
    assert len(col.windows) >= 8 and col.dropped == 0
    fit, path = replan(model.params, col.windows, 0.3, tmp_path)
    assert fit.identifiable, fit.reason
    for k in ("c_b", "c_p", "c_s"):
        assert fit.values[k] == pytest.approx(getattr(built.params, k), rel=0.1), k
        assert fit.ci95[k] < 0.1 * fit.values[k]
    for k in ("k_p", "k_s"):
        assert fit.values[k] == pytest.approx(getattr(built.params, k), rel=0.02), k
    assert 0.5 < fit.rms_whitened < 2.0  # the residual is the sensors' noise
    # the re-planned hop on the true robot against the true robot's own optimum
    from hopper_control.trajectory_file import load_trajectory

    replanned = load_trajectory(path, fit.params)
    best = trajectory_of(solve_best(built, 0.3), built)
    e_best = energy_per_hop(built, best, built)
    e_replanned = energy_per_hop(built, replanned, HopperModel(fit.params))
    e_regulated = energy_per_hop(built, tf, model)  # the model's hop, scaled by the regulator
    assert abs(e_replanned / e_best - 1.0) < 0.02, (e_replanned, e_best)
    assert e_regulated > 1.2 * e_best, (e_regulated, e_best)  # what re-planning saves


def test_a_fit_the_hops_do_not_pin_down_is_refused_with_the_reason(robot, tmp_path):
    model, _built, _tf, col = robot
    windows = col.windows[:3]
    fit, path = replan(model.params, windows, 0.3, tmp_path, max_relative_ci=1e-9)
    assert path is None and not fit.identifiable
    assert "not identifiable" in fit.reason and "c_b ±" in fit.reason
    # sensors claimed ten times better than they are: the model cannot explain the hops
    quiet = ((2e-6, 2e-7, 2e-6), (2e-4, 2e-5, 2e-4))
    fit = fit_hops(model.params, windows, noise=quiet)
    assert not fit.identifiable and "does not explain" in fit.reason, fit.reason
    assert not list(tmp_path.iterdir())  # nothing was written for a refused fit


def test_a_fit_in_a_wrong_minimum_is_refused_not_switched_to(robot):
    """Without the short heads first, the whole windows from the model's values end in a
    minimum the hops reject (k_s far off, residuals hundreds of times the noise): refused."""
    model, built, _tf, col = robot
    fit = fit_hops(model.params, col.windows, heads=())
    assert not fit.identifiable and "does not explain" in fit.reason, fit.reason
    assert abs(fit.values["k_s"] / built.params.k_s - 1.0) > 0.1

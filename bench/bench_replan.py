"""Re-planning on the robot as built (``double_spring_as_built.yaml``: dampings x1.5, k_s x0.9)
while the model is the shipped double spring, in the loop the nodes run (offline, the default
sensors' noise): the stiffnesses and dampings identified from ``--hops`` hops' windows after
``--skip`` hops, then the electrical energy per settled hop [J] of three loops on the true
robot: its own optimal hop, the model's hop under the apex regulator, and the hop re-planned
for the identified set. Prints a table, then one JSON line.

    python bench/bench_replan.py [--hops 5] [--skip 2]
"""

import argparse
import json
import time

from hopper_control.controller import ControllerConfig
from hopper_control.trajectory_file import load_trajectory
from hopper_description.model import HopperModel
from hopper_description.parameters import config_dir, default_params, load_params
from hopper_planning.closed_loop import NodeLoop, settled_hop_energy, trajectory_of
from hopper_planning.optimizer import solve_best
from hopper_planning.replan import HopCollector, replan
from hopper_sim.sensors import SensorConfig

REGULATED = ControllerConfig(apex_regulation=True)


def energy_per_hop(robot, traj, believed):
    """Electrical energy [J] of one settled hop of the regulated loop, and its apex [m]."""
    return settled_hop_energy(robot, traj, believed=believed, controller=REGULATED)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--hops", type=int, default=5)
    ap.add_argument("--skip", type=int, default=2)
    ap.add_argument("--clearance", type=float, default=0.3)
    ap.add_argument("--out", default="/tmp/bench_replan")
    a = ap.parse_args()
    model = HopperModel(default_params("double"))
    built = HopperModel(load_params(config_dir() / "double_spring_as_built.yaml"))
    tf = trajectory_of(solve_best(model, a.clearance), model)
    nl = NodeLoop(built, tf, believed=model, controller=REGULATED, sensors=SensorConfig())
    col = HopCollector(hops=a.hops, skip=a.skip)
    while not col.done:
        samples = []
        nl.next_apex(samples=samples)
        col.take(samples)
    t0 = time.perf_counter()
    fit, path = replan(model.params, col.windows, a.clearance, a.out)
    wall = time.perf_counter() - t0
    print(f"{len(col.windows)} windows of {a.hops} hops, fit and re-plan {wall:.1f} s, "
          f"residual {fit.rms_whitened:.2f} x noise, {fit.reason or 'identifiable'}")  # fmt: skip
    print("| value | model | identified ± 95 % | true | error |")
    print("|---|---|---|---|---|")
    errors = {}
    for k, v in fit.values.items():
        true = getattr(built.params, k)
        errors[k] = v / true - 1.0
        print(f"| {k} | {getattr(model.params, k):.4g} | {v:.6g} ± {fit.ci95[k]:.2g} | "
              f"{true:.4g} | {100 * errors[k]:+.3f} % |")  # fmt: skip
    out = {"fit_s": wall, "identifiable": fit.identifiable, "relative_error": errors}
    if path is not None:
        best = trajectory_of(solve_best(built, a.clearance), built)
        e_best, h_best = energy_per_hop(built, best, built)
        e_reg, h_reg = energy_per_hop(built, tf, model)
        e_new, h_new = energy_per_hop(built, load_trajectory(path, fit.params),
                                      HopperModel(fit.params))  # fmt: skip
        print("| hop on the true robot | J per hop | against its optimum | apex [m] |")
        print("|---|---|---|---|")
        for name, e, h in (("its own optimum", e_best, h_best),
                           ("the model's hop, regulated", e_reg, h_reg),
                           ("re-planned for the identified set", e_new, h_new)):  # fmt: skip
            print(f"| {name} | {e:.3f} | {100 * (e / e_best - 1):+.1f} % | {h:.4f} |")
        out |= {"energy_optimum_j": e_best, "energy_regulated_j": e_reg,
                "energy_replanned_j": e_new}  # fmt: skip
    print(json.dumps(out))


if __name__ == "__main__":
    main()

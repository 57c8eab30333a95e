"""``playback``: play an optimal trajectory file back open loop in the hybrid simulator.

Starts at the trajectory's optimal apex (or a perturbed one), plays the force against time
since touchdown with a time reset at every touchdown (optionally with PD on y), for a number of
hops; prints a per-hop table of apex clearances and writes the simulator's outputs
(trajectory.npz/.csv, events.csv, simulation.png) plus ``hops.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from hopper_control.trajectory_file import TrajectoryFileError, load_trajectory
from hopper_description.model import HopperModel
from hopper_description.parameters import ParameterError, default_params, load_params
from hopper_sim.hybrid import HybridSimulator
from hopper_sim.simulate import plot, write_outputs

from .analysis import playback_for


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="playback", description=__doc__.split("\n\n")[0])
    ap.add_argument("--trajectory", type=Path, required=True, help="trajectory file (.npz)")
    ap.add_argument("--params", type=Path, help="YAML parameters (default: the file's model)")
    ap.add_argument("--hops", type=int, default=20, help="number of hops (apexes)")
    ap.add_argument("--kp", type=float, default=0.0, help="PD on y: stiffness [N/m]")
    ap.add_argument("--kd", type=float, default=0.0, help="PD on y: damping [N s/m]")
    ap.add_argument("--perturb", type=float, default=0.0, help="initial apex height error [m]")
    ap.add_argument("--out", type=Path, default=Path("out/playback"))
    a = ap.parse_args(argv)
    try:
        head = load_trajectory(a.trajectory)
        params = load_params(a.params) if a.params else default_params(head.model)
        tf = load_trajectory(a.trajectory, params)
    except (ParameterError, TrajectoryFileError) as e:
        print(f"playback: {e}", file=sys.stderr)
        return 2
    if not 1 <= a.hops <= 10000 or a.kp < 0 or a.kd < 0:
        print("playback: --hops in [1, 10000], --kp and --kd >= 0", file=sys.stderr)
        return 2
    model = HopperModel(params)
    pb, tau_apex = playback_for(model, tf.hop, a.kp, a.kd)
    x0 = tf.apex_state.copy()
    x0[0] += a.perturb
    sim = HybridSimulator(model, x0)
    sim.t_touchdown = -tau_apex
    sim.run(pb, t_end=2.0 * a.hops, max_apex=a.hops)
    tr = sim.trajectory()
    apexes = [model.foot_height(e.x_minus[:3]) for e in tr.events_of("apex")]
    write_outputs(a.out, model, tr)
    title = f"{tf.model}-spring, open-loop playback of {a.trajectory.name}" + (
        f", PD kp={a.kp:g} kd={a.kd:g}" if a.kp or a.kd else ""
    )
    plot(a.out / "simulation.png", model, tr, title)
    rows = [
        {"hop": i + 1, "apex_clearance_m": h, "error_m": h - tf.clearance}
        for i, h in enumerate(apexes)
    ]
    (a.out / "hops.json").write_text(
        json.dumps({"target_clearance_m": tf.clearance, "hops": rows}, indent=1)
    )
    print(f"{'hop':>4} {'apex clearance [m]':>20} {'error [mm]':>12}")
    for r in rows:
        print(f"{r['hop']:>4} {r['apex_clearance_m']:>20.4f} {1e3 * r['error_m']:>12.3f}")
    err = np.abs([r["error_m"] for r in rows[-5:]]).max() if rows else float("nan")
    print(
        f"playback: {tf.model}-spring at {tf.clearance:.2f} m, {len(rows)} hops, last-5 max "
        f"apex error {1e3 * err:.2f} mm; wrote {a.out}/simulation.png, hops.json"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())

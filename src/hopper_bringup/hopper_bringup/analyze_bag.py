"""``analyze_bag``: per-hop metrics and plots from a recorded bag.

    analyze_bag --bag runs/bag1 --out runs/report [--trajectory trajectories/double_0.30.npz]

Reads hop_events, hop_state, joint_states, robot_parameters and ground_truth when recorded (the
same works for a bag of the real robot, which has none) through the run evaluation the bringup
uses and writes ``hops.csv`` and ``hops.md`` (apex height and clearance,
touchdown and lift-off times, stance duration, peak force, mechanical and electrical energy per
hop; the electrical efficiency of what the robot did, ``eta_elec`` over all of the hop's force
(flight hold and lock pulse included), beside ``eta_elec_stance`` over its stance force alone,
the paper's definition; both against the loss of a zero-force hop from the previous apex),
``phase_portrait.png`` (z_b' against z_b over all hops, the optimal trajectory overlaid
when given, as the paper's Fig. 6) and ``force_deflection.png``. A bad or truncated bag gives a
clear error and exit code 2.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import Reader

from hopper_description.model import HopperModel
from hopper_planning import analysis
from hopper_ros.ros_conversions import EVENT_KINDS, params_from_msg
from hopper_sim.hybrid import apex_state

from .evaluation import RunEvaluation
from .record import hopper_typestore, reindex

NAN = float("nan")


class BagError(RuntimeError):
    pass


def stamp(h) -> float:
    return h.stamp.sec + 1e-9 * h.stamp.nanosec


def read_bag(path: Path) -> dict:
    path = Path(path)
    if path.is_dir() and not (path / "metadata.yaml").exists() and list(path.glob("*.mcap")):
        # A recorder killed without warning: finish the bag first (record --reindex).
        try:
            counts = reindex(path)
        except (OSError, ValueError) as e:
            raise BagError(f"{path}: incomplete bag that cannot be reindexed ({e})") from e
        print(f"analyze_bag: {path} was not finished: reindexed, {sum(counts.values())} messages")
    ts = hopper_typestore()
    wanted = {
        "/hop_events",
        "/hop_state",
        "/joint_states",
        "/robot_parameters",
        "/ground_truth",
        "/ground_truth/events",
    }
    data = {k: [] for k in wanted}
    try:
        with Reader(path) as rd:
            conns = [c for c in rd.connections if c.topic in wanted]
            if not any(c.topic == "/hop_state" for c in conns):
                raise BagError(
                    f"{path}: no /hop_state in the bag (topics: "
                    f"{sorted(c.topic for c in rd.connections)})"
                )
            for c, _t, raw in rd.messages(connections=conns):
                data[c.topic].append(ts.deserialize_cdr(raw, c.msgtype))
    except BagError:
        raise
    except Exception as e:
        raise BagError(f"{path}: not a readable rosbag2 bag ({type(e).__name__}: {e})") from e
    return data


def per_hop(data: dict) -> list[dict]:
    """The run's evaluation from the bag: one row per hop with a touchdown before its apex."""
    par = data["/robot_parameters"][-1] if data["/robot_parameters"] else None
    true_events = data["/ground_truth/events"]
    ev = RunEvaluation(float("nan"), keep_samples=True, events_from_samples=not true_events)
    for m in true_events:
        kind = EVENT_KINDS.get(m.event, "unknown")
        ev.true_event(stamp(m.header), kind, m.hop_index, m.state.foot_height)
    for m in sorted(data["/ground_truth"], key=lambda m: stamp(m.header)):
        ev.truth(stamp(m.header), m.domain, m.hop_index, m.foot_height)
    for m in data["/hop_state"]:
        ev.estimate(stamp(m.header), m.domain, m.actuator_force, m.qd[1])
    for m in data["/hop_events"]:
        s = m.state
        kind = EVENT_KINDS.get(m.event, "unknown")
        ev.event(stamp(m.header), kind, m.hop_index, s.foot_height, s.q[0], s.energy)
    rows = []
    prev_clearance = NAN
    for r in ev.hops(par):
        if r["hop"] == 0 or math.isnan(r["touchdown_s"]):
            prev_clearance = r["apex_clearance_est_m"]
            continue
        row = {
            "hop": r["hop"],
            "apex_time_s": r["t_s"],
            "apex_height_m": r["apex_height_est_m"],
            "apex_clearance_m": r["apex_clearance_est_m"],
            "touchdown_s": r["touchdown_s"],
            "liftoff_s": r["liftoff_s"],
            "stance_s": r["stance_s"],
            "peak_force_N": r["peak_force_N"],
            "E_mech_J": r["mechanical_work_J"],
        }
        if "electrical_energy_J" in r:
            loss = _passive_loss(par, prev_clearance)
            row["E_elec_J"] = r["electrical_energy_J"]
            row["E_elec_stance_J"] = r["electrical_energy_stance_J"]
            row["eta_elec"] = efficiency(loss, r["electrical_energy_J"])
            row["eta_elec_stance"] = efficiency(loss, r["electrical_energy_stance_J"])
        if r["apex_clearance_true_m"] is not None:
            row["apex_clearance_true_m"] = r["apex_clearance_true_m"]
        rows.append(row)
        prev_clearance = r["apex_clearance_est_m"]
    return rows


def efficiency(loss: float, energy: float) -> float:
    """``loss / energy``, NaN when the hop's recorded energy is not positive (a hop whose
    samples a real-time recorder missed, a robot that stood, a board without velocities)."""
    return loss / energy if math.isfinite(energy) and energy > 0.0 else NAN


_LOSS: dict = {}  # (parameter hash, clearance [mm]) -> passive loss [J]


def _passive_loss(par, clearance: float) -> float:
    """The energy [J] a zero-force hop from the previous apex (the mover on its stop) loses:
    the reference of the efficiencies (NaN without parameters or a previous apex)."""
    if par is None or not math.isfinite(clearance) or clearance <= 0.0:
        return NAN
    key = (par.parameter_hash, round(1e3 * clearance))
    if key not in _LOSS:
        model = HopperModel(params_from_msg(par))
        _LOSS[key] = analysis.passive_loss(model, apex_state(model, key[1] * 1e-3))
    return _LOSS[key]


def write_tables(rows, out: Path):
    keys = list(rows[0]) if rows else ["hop"]
    with open(out / "hops.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    for r in rows:
        lines.append("| " + " | ".join(f"{r.get(k, float('nan')):.4g}" for k in keys) + " |")
    (out / "hops.md").write_text("\n".join(lines) + "\n")


def plots(data, out: Path, trajectory: Path | None):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    hs = sorted(data["/hop_state"], key=lambda m: stamp(m.header))
    t = np.array([stamp(m.header) for m in hs])
    q = np.array([m.q for m in hs])
    qd = np.array([m.qd for m in hs])
    u = np.array([m.actuator_force for m in hs])
    fig, ax = plt.subplots(figsize=(6, 4.5))
    ax.plot(q[:, 0], qd[:, 0], lw=0.5, alpha=0.5, color="tab:blue", label="recorded hops")
    if trajectory is not None:
        from hopper_control.trajectory_file import load_trajectory
        from hopper_description.model import HopperModel
        from hopper_description.parameters import default_params

        tf = load_trajectory(trajectory)
        model = HopperModel(default_params(tf.model))
        _t, x, _u, _d = tf.hop.dense(model)
        ax.plot(x[:, 0], x[:, 3], color="k", lw=2, label="optimal")
    ax.set(xlabel="$z_b$ [m]", ylabel=r"$\dot z_b$ [m/s]", title="phase portrait of $z_b$")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "phase_portrait.png", dpi=110)
    plt.close(fig)
    fig, axes = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
    axes[0].plot(t, u, lw=0.6)
    axes[0].set_ylabel("motor force [N]")
    axes[1].plot(t, 1e3 * q[:, 1], lw=0.6, label="y")
    axes[1].plot(t, 1e3 * q[:, 2], lw=0.6, label=r"$\delta$")
    axes[1].set(ylabel="deflection [mm]", xlabel="time [s]")
    axes[1].legend()
    fig.tight_layout()
    fig.savefig(out / "force_deflection.png", dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="analyze_bag", description=__doc__.split("\n\n")[0])
    ap.add_argument("--bag", type=Path, required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--trajectory", type=Path, help="optimal trajectory to overlay")
    a = ap.parse_args(argv)
    try:
        data = read_bag(a.bag)
    except BagError as e:
        print(f"analyze_bag: {e}", file=sys.stderr)
        return 2
    a.out.mkdir(parents=True, exist_ok=True)
    rows = per_hop(data)
    write_tables(rows, a.out)
    plots(data, a.out, a.trajectory)
    print(
        f"analyze_bag: {len(rows)} hops; wrote {a.out}/hops.csv, hops.md, phase_portrait.png, "
        f"force_deflection.png"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""``simulate``: run the hybrid simulator from a parameter file and an initial apex height.

Writes the trajectory (``trajectory.npz`` and ``trajectory.csv``), the events
(``events.csv``) and a plot (``simulation.png``: body height, spring deflections, motor force,
domains shaded), and prints a one-line summary.

The input is either zero force (a drop test) or a half-sine test pulse played back open loop
after every touchdown (time reset). The pulse is a hand-made excitation to watch the robot hop,
not the optimal force profile of the trajectory optimizer.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import numpy as np

from hopper_description.model import GROUND, Domain, HopperModel
from hopper_description.parameters import ParameterError, default_params, load_params
from hopper_sim.hybrid import Playback, Trajectory, ZeroOrderHold, apex_state, simulate

DOMAIN_COLORS = {1: "#dbe9f6", 2: "#f6e6db", 3: "#dcf1d8", 4: "#efdcf1", 5: "#f3f3c8", 6: "#f6d2d2"}


def write_outputs(out: Path, model: HopperModel, tr: Trajectory) -> None:
    out.mkdir(parents=True, exist_ok=True)
    ev = tr.events
    np.savez_compressed(
        out / "trajectory.npz",
        t=tr.t,
        q=tr.q,
        qd=tr.qd,
        u=tr.u,
        domain=tr.domain,
        event_t=np.array([e.t for e in ev]),
        event_kind=np.array([e.kind for e in ev]),
        event_x_minus=np.array([e.x_minus for e in ev]).reshape(-1, 6),
        event_x_plus=np.array([e.x_plus for e in ev]).reshape(-1, 6),
        parameter_hash=model.params.hash,
        model=model.params.model,
    )
    with open(out / "trajectory.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            ["t_s", "z_b_m", "y_m", "delta_m", "zd_b_mps", "yd_mps", "deltad_mps", "u_N", "domain"]
        )
        for t, x, u, d in zip(tr.t, tr.x, tr.u, tr.domain, strict=True):
            w.writerow([f"{t:.9f}", *(f"{v:.9g}" for v in x), f"{u:.6g}", int(d)])
    with open(out / "events.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t_s", "kind", "domain_before", "domain_after", "hop", "energy_loss_J"])
        for e in ev:
            w.writerow(
                [
                    f"{e.t:.9f}",
                    e.kind,
                    int(e.domain_before),
                    int(e.domain_after),
                    e.hop,
                    f"{e.energy_loss:.6g}",
                ]
            )


def plot(path: Path, model: HopperModel, tr: Trajectory, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(10, 7.5), sharex=True)
    foot = model.contacts[GROUND].gap_series(tr.q)
    axes[0].plot(tr.t, tr.q[:, 0], label="body height $z_b$")
    axes[0].plot(tr.t, foot, label="foot height", lw=0.8)
    axes[0].set_ylabel("m")
    axes[1].plot(tr.t, 1e3 * tr.q[:, 1], label="parallel spring $y$")
    axes[1].plot(tr.t, 1e3 * tr.q[:, 2], label=r"series spring $\delta$")
    axes[1].set_ylabel("mm")
    axes[2].plot(tr.t, tr.u, label="motor force $u$", color="k", lw=0.8)
    axes[2].set_ylabel("N")
    axes[2].set_xlabel("time [s]")
    # Shade the domains.
    change = np.flatnonzero(np.diff(tr.domain)) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [len(tr.t) - 1]])
    for ax in axes:
        for s, e in zip(starts, ends, strict=True):
            ax.axvspan(tr.t[s], tr.t[e], color=DOMAIN_COLORS[int(tr.domain[s])], lw=0)
        ax.legend(loc="upper right", fontsize=8)
        ax.grid(alpha=0.3)
    handles = [
        plt.Rectangle((0, 0), 1, 1, color=DOMAIN_COLORS[d.value], label=f"D{d.value} {d.label}")
        for d in Domain
    ]
    fig.legend(handles=handles, loc="lower center", ncol=6, fontsize=7)
    fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="simulate", description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--model",
        choices=("double", "single"),
        default="double",
        help="shipped parameter set (default: double)",
    )
    ap.add_argument("--params", type=Path, help="YAML parameter file (overrides --model)")
    ap.add_argument("--apex", type=float, default=0.3, help="initial apex foot clearance [m]")
    ap.add_argument("--duration", type=float, default=3.0, help="simulated time [s]")
    ap.add_argument(
        "--pulse",
        type=float,
        default=200.0,
        help="half-sine force amplitude after each touchdown [N]; 0: drop test",
    )
    ap.add_argument("--pulse-duration", type=float, default=0.05, help="pulse length [s]")
    ap.add_argument("--period", type=float, default=1e-3, help="input grid step [s]")
    ap.add_argument("--out", type=Path, default=Path("out/simulate"), help="output directory")
    a = ap.parse_args(argv)
    try:
        params = load_params(a.params) if a.params else default_params(a.model)
    except ParameterError as e:
        print(f"simulate: {e}", file=sys.stderr)
        return 2
    for name, v, lo, hi in (
        ("--apex", a.apex, 0.0, 2.0),
        ("--duration", a.duration, 1e-3, 600),
        ("--pulse-duration", a.pulse_duration, 1e-3, 1.0),
        ("--period", a.period, 1e-5, 0.1),
    ):
        if not lo < v <= hi:
            print(f"simulate: {name} = {v} outside ({lo}, {hi}]", file=sys.stderr)
            return 2
    if abs(a.pulse) > params.f_peak:
        print(f"simulate: --pulse {a.pulse} N exceeds f_peak = {params.f_peak} N", file=sys.stderr)
        return 2
    model = HopperModel(params)
    if a.pulse:
        amp, dur = a.pulse, a.pulse_duration
        inputs = Playback.from_function(lambda tau: amp * np.sin(np.pi * tau / dur), dur, a.period)
    else:
        inputs = ZeroOrderHold([], a.period)
    t0 = time.perf_counter()
    tr = simulate(model, apex_state(model, a.apex), inputs, a.duration)
    wall = time.perf_counter() - t0
    write_outputs(a.out, model, tr)
    label = f"{a.pulse:g} N x {a.pulse_duration * 1e3:g} ms pulse" if a.pulse else "zero force"
    plot(a.out / "simulation.png", model, tr, f"{params.model}-spring hopper, {label}")
    apexes = [model.foot_height(e.x_minus[:3]) for e in tr.events_of("apex")]
    counts = {k: len(tr.events_of(k)) for k in ("touchdown", "liftoff", "lock", "unlock")}
    print(
        f"simulate: {params.model}-spring, {label}, {a.duration:g} s simulated in "
        f"{wall * 1e3:.0f} ms ({a.duration / wall:.0f}x real time); "
        f"{counts['touchdown']} hops, apex clearance {a.apex:.3f} -> "
        f"{apexes[-1] if apexes else float('nan'):.3f} m; "
        f"events {counts}; wrote {a.out}/simulation.png, trajectory.npz/.csv, events.csv"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())

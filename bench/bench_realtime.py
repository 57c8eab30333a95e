"""Real time at 1 kHz: does the robot hold its hop when the loop runs against the clock?

Runs the bringup (double-spring robot, 0.3 m) in several configurations, each ``--runs`` times,
and reports medians over the runs:

1. baseline: the simulator in lockstep over topics (deterministic) and the hardware backend
   in lockstep (the emulator steps when its answer came): the apexes the loop should hold;
2. the simulator in real time, the control chain in its process (default of real time);
3. the hardware backend in real time against the board emulator on the same two cores, the
   chain in the bridge's process, open loop and with PD on y;
4. the simulator in real time over topics (every node its own process, answers two periods
   late by schedule);
5. the control-loop host in lockstep (as fast as it goes, all topics published);
6. the hardware backend of 3. again while ``bench/stall_injector.py`` takes each CPU away for
   0.2-4 ms about every 12 ms at SCHED_FIFO 99 (a virtual CPU descheduled by its host): how
   the loop rides out stalls it cannot prevent, against 3. in the same run.

Per run: mean, min and max of the true apex over hops 5..N and the difference of the mean to
its lockstep baseline; the robot loop's late periods (its start more than a quarter period
late), periods without their answer (late or missing commands, at the simulator or board);
the board's sample-to-answer latency p99 against the configured actuation delay; the CPU share
of each process; the speed of lockstep runs (simulated / wall time). One JSON line at the end.

    python bench/bench_realtime.py [--hops 50] [--runs 3]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from stall_injector import Injected

ROOT = Path(__file__).resolve().parents[1]
BRINGUP = Path("install/hopper_bringup/lib/hopper_bringup/bringup")  # in a workspace
TRAJ = ROOT / "out/trajectories"


def bringup(
    args: list[str],
    hops: int,
    port_base: int,
    stalls: bool = False,
    root: Path = ROOT,
    seed: int | None = None,
    mean_gap: float = 0.01,
) -> dict:
    """One bringup run's summary; ``stalls``: with the stall injector running throughout (its
    own figures under "stalls"), seeded with ``seed`` (default ``port_base``), a stall every
    ``mean_gap`` [s] on average; ``root``: the workspace whose bringup runs."""
    if not stalls:
        return _bringup(args, hops, port_base, root)
    with Injected(port_base if seed is None else seed, mean_gap) as injected:
        s = _bringup(args, hops, port_base, root)
    s["stalls"] = injected.figures
    return s


def _bringup(args: list[str], hops: int, port_base: int, root: Path) -> dict:
    out = Path(tempfile.mkdtemp()) / "run.json"
    cmd = [str(root / BRINGUP), "--hops", str(hops), "--trajectory-dir", str(TRAJ)]
    cmd += ["--json", str(out)]
    if "hardware" in args:
        cmd += ["--board-port", str(port_base), "--bridge-port", str(port_base + 1)]
    env = dict(os.environ, ROS_DOMAIN_ID=str(160 + os.getpid() % 40))
    subprocess.run([*cmd, *args], env=env, capture_output=True, timeout=60 + 3 * hops)
    return json.loads(out.read_text())


def figures(s: dict, first_hop: int = 5) -> dict:
    true = [h["apex_clearance_true_m"] for h in s["hops"] if h["hop"] >= first_hop]
    true = [v for v in true if v is not None]
    diag = s["diagnostics"]
    robot = diag.get("hopper_sim: simulator") or diag.get("hopper_bridge: link") or {}
    v = robot.get("values", {})
    periods = int(v.get("periods", 0) or 0)
    board = s.get("board") or {}
    behind = 0
    if board:  # the board's schedule: late and missing answers over its periods
        unanswered = int(board.get("cmd_late", 0)) + int(board.get("cmd_missing", 0))
        behind = board.get("cmd_late_board_behind", 0) + board.get("cmd_missing_board_behind", 0)
        sched_periods = int(board.get("periods", 1))
    else:
        unanswered = int(v.get("cmd_late", 0)) + int(v.get("cmd_missing", 0))
        sched_periods = max(periods, 1)
    sim_t = max((h["t_s"] for h in s["hops"]), default=0.0)
    lockstep = s.get("mode") == "lockstep" and not board
    return {
        "apex_mean_m": statistics.fmean(true) if true else float("nan"),
        "apex_min_m": min(true) if true else float("nan"),
        "apex_max_m": max(true) if true else float("nan"),
        "hops": len(true),
        "late_periods_fraction": int(v.get("late_periods", 0) or 0) / max(periods, 1),
        "unanswered_fraction": unanswered / sched_periods,
        # Unanswered while the emulated board itself was behind its schedule (shared cores).
        "unanswered_board_behind_fraction": behind / sched_periods,
        "board_late_fraction": (board.get("late_periods", 0) or 0) / sched_periods,
        "board_latency_p99_ms": board.get("latency_p99_ms"),
        "board_late_periods": board.get("late_periods"),
        "actuation_delay_ms": s.get("actuation_periods", 0) * 1.0,
        "loop_compute_mean_us": float(v.get("compute_mean_us", "nan")),
        "cpu_share": s.get("cpu_share", {}),
        # Simulated over wall time in lockstep (the simulator's stamps); a run against the
        # clock (real time, or a board: its stamps are the wall clock's) runs at 1.
        "speed_x_realtime": sim_t / s["wall_s"] if lockstep else 1.0,
        "ok": s["ok"],
        **(
            {"stall_taken_fraction": statistics.fmean(c["taken_fraction"] for c in st["cpus"])}
            if (st := s.get("stalls"))
            else {}
        ),
    }


def median_of(runs: list[dict]) -> dict:
    out = {}
    for k, v in runs[0].items():
        vals = [r[k] for r in runs]
        if (
            isinstance(v, float | int)
            and not isinstance(v, bool)
            and all(x is not None for x in vals)
        ):
            out[k] = statistics.median(vals)
        elif isinstance(v, dict):
            out[k] = {p: statistics.median(r[k].get(p, 0.0) for r in runs) for p in v}
        else:
            out[k] = vals
    return out


PD_ON_Y = ("--pd", "--kp", "3000", "--kd", "60")  # the PD configurations' gains [N/m], [N s/m]
CONFIGS = {
    "lockstep_sim": ["--mode", "lockstep", "--sensor-set", "positions", "--no-evaluate"],
    "lockstep_hardware": ["--backend", "hardware", "--emulator-args=--lockstep"],
    "lockstep_hardware_pd": ["--backend", "hardware", "--emulator-args=--lockstep", *PD_ON_Y],
    "realtime_sim_chained": ["--mode", "realtime", "--sensor-set", "positions"],
    "realtime_hardware_open_loop": ["--backend", "hardware"],
    "realtime_hardware_pd": ["--backend", "hardware", *PD_ON_Y],
    "realtime_sim_topics": ["--mode", "realtime", "--loop", "topics"],
    "lockstep_host_chained": ["--mode", "lockstep", "--loop", "chained", "--no-evaluate"],
}
# Configurations run again under the stall injector, beside their run without it.
STALLED = ("realtime_hardware_open_loop", "realtime_hardware_pd")


def ensure_default_trajectory() -> None:
    """The double-spring robot's 0.3 m trajectory in TRAJ (optimized once)."""
    sys.path.insert(0, str(ROOT / "src"))
    from hopper_description.model import HopperModel
    from hopper_description.parameters import default_params
    from hopper_planning.optimize import ensure_trajectory

    ensure_trajectory(TRAJ, HopperModel(default_params("double")), 0.3, log=lambda s: None)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--hops", type=int, default=50)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--only", nargs="*", help="configurations to run (default: all)")
    ap.add_argument(
        "--stall-mean-gap",
        type=float,
        default=0.01,
        help="mean time between stalls [s] of the stalled runs (default 0.01: a sixth of each "
        "CPU; 0.0039: about 35 %%)",
    )
    a = ap.parse_args()
    ensure_default_trajectory()
    results = {}
    plan = [(name, args, False) for name, args in CONFIGS.items()]
    plan += [(f"{name}_stalls", CONFIGS[name], True) for name in STALLED]
    for i, (name, args, stalls) in enumerate(plan):
        if a.only and name not in a.only:
            continue
        ports = (27100 + 10 * i + 2 * r for r in range(a.runs))
        runs = [
            figures(bringup(args, a.hops, port, stalls, mean_gap=a.stall_mean_gap))
            for port in ports
        ]
        results[name] = median_of(runs)
        m = results[name]
        print(
            f"{name:<30} apex {m['apex_mean_m']:.4f} m [{m['apex_min_m']:.4f}, "
            f"{m['apex_max_m']:.4f}], late {100 * m['late_periods_fraction']:.2f} %, "
            f"unanswered {100 * m['unanswered_fraction']:.3f} % "
            f"(+{100 * m['unanswered_board_behind_fraction']:.3f} % board behind), "
            f"x{m['speed_x_realtime']:.2f} real time",
            flush=True,
        )
    for rt, base in (
        ("realtime_sim_chained", "lockstep_sim"),
        ("realtime_hardware_open_loop", "lockstep_hardware"),
        ("realtime_hardware_pd", "lockstep_hardware_pd"),
        ("realtime_sim_topics", "lockstep_sim"),
        ("realtime_hardware_open_loop_stalls", "lockstep_hardware"),
        ("realtime_hardware_pd_stalls", "lockstep_hardware_pd"),
    ):
        if rt in results and base in results:
            d = results[rt]["apex_mean_m"] - results[base]["apex_mean_m"]
            results[rt]["apex_mean_minus_lockstep_m"] = d
            print(f"{rt:<30} mean apex - {base}: {1e3 * d:+.2f} mm")
    print(json.dumps({"hops": a.hops, "runs": a.runs, "results": results}))


if __name__ == "__main__":
    main()

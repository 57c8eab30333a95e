"""Soak: does every node's memory stay flat over a long run?

Runs the bringup (double-spring robot, 0.3 m, lockstep, every node its own process) for
``--hops`` hops and samples the resident set size (VmRSS) of each of its processes every
``--every`` seconds from /proc. Per node: the RSS after the warm-up (the first ``--warmup``
seconds), at the end, the largest after the warm-up and the growth (end minus warm-up). One
JSON line at the end.

    python bench/bench_soak.py [--hops 1000] [--every 5] [--warmup 60]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BRINGUP = ROOT / "install/hopper_bringup/lib/hopper_bringup/bringup"
TRAJ = ROOT / "out/trajectories"
ROLES = ("sim_node", "estimator_node", "controller_node", "monitor_node", "bridge_node")


def children(pid: int) -> list[int]:
    """Every descendant process of ``pid`` (from /proc)."""
    parent: dict[int, int] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
                parent[int(d.name)] = int(stat.rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                pass
    out, frontier = [], [pid]
    while frontier:
        p = frontier.pop()
        kids = [c for c, pp in parent.items() if pp == p]
        out += kids
        frontier += kids
    return out


def rss_mb(pid: int) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def role_of(pid: int) -> str | None:
    try:
        cmd = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return None
    for part in cmd:
        name = Path(part.decode(errors="replace")).name
        if name in ROLES:
            return name
    return None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="bench_soak", description=__doc__.split("\n\n")[0])
    ap.add_argument("--hops", type=int, default=1000)
    ap.add_argument("--every", type=float, default=5.0, help="sampling period [s]")
    ap.add_argument("--warmup", type=float, default=60.0, help="warm-up [s]")
    a = ap.parse_args(argv)
    env = dict(os.environ, ROS_DOMAIN_ID=str(150 + os.getpid() % 50))
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    with tempfile.TemporaryDirectory() as tmp:
        summary = Path(tmp) / "summary.json"
        cmd = [str(BRINGUP), "--hops", str(a.hops), "--trajectory-dir", str(TRAJ)]
        cmd += ["--json", str(summary), "--timeout", str(10 * a.hops)]
        p = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        t0 = time.monotonic()
        series: dict[str, list[tuple[float, float]]] = {}
        while p.poll() is None:
            time.sleep(a.every)
            t = time.monotonic() - t0
            for pid in children(p.pid):
                role, rss = role_of(pid), rss_mb(pid)
                if role and rss is not None:
                    series.setdefault(role, []).append((t, rss))
            own = rss_mb(p.pid)
            if own is not None:
                series.setdefault("bringup", []).append((t, own))
            print(
                f"{t:7.0f} s  "
                + "  ".join(f"{r} {s[-1][1]:.1f} MB" for r, s in sorted(series.items())),
                flush=True,
            )
        ok = p.returncode == 0
        run = json.loads(summary.read_text()) if summary.exists() else {}
    hops = len(run.get("hops", []))
    print(f"\n{'process':<16} {'after warm-up':>14} {'end':>8} {'max':>8} {'growth':>8}  [MB]")
    figures = {}
    for role, s in sorted(series.items()):
        after = [v for t, v in s if t >= a.warmup] or [s[-1][1]]
        base, end = after[0], after[-1]
        figures[role] = {
            "rss_after_warmup_mb": round(base, 1),
            "rss_end_mb": round(end, 1),
            "rss_max_mb": round(max(after), 1),
            "growth_mb": round(end - base, 1),
        }
        f = figures[role]
        print(
            f"{role:<16} {f['rss_after_warmup_mb']:>14.1f} {f['rss_end_mb']:>8.1f} "
            f"{f['rss_max_mb']:>8.1f} {f['growth_mb']:>8.1f}"
        )
    out = {"hops": hops, "ok": ok, "wall_s": round(time.monotonic() - t0, 1), "rss": figures}
    print(json.dumps(out))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())

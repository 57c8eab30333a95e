"""Soak: does every node's memory stay flat over a long run, and do the loop and the bag
survive it?

Runs the bringup (double-spring robot, 0.3 m; lockstep with every node its own process, or
with ``--realtime`` the real-time graph of the control-loop host) for ``--hops`` hops, with
``--record`` a recorder attached and with ``--stall`` the stall injector taking each CPU away
(bench/stall_injector.py), and samples the resident set size (VmRSS) of each of its processes
every ``--every`` seconds from /proc. Per process: the RSS after the warm-up (the first
``--warmup`` seconds), at the end, the largest after the warm-up, the growth (end minus
warm-up) and its rate per hour. Then whether the loop lived (no loop death, every hop done)
and, with ``--record``, whether the bag reads back (an independent MCAP reader, message
counts against the recorder's). One JSON line at the end.

    python bench/bench_soak.py [--hops 1000] [--realtime] [--record] [--stall]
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
ROLES = (
    "sim_node",
    "estimator_node",
    "controller_node",
    "monitor_node",
    "bridge_node",
    "composed",
    "record",
    "hardware_emulator",
)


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


def bag_counts(bag: Path) -> dict[str, int]:
    """Messages per topic as an independent MCAP reader sees them."""
    from mcap.reader import make_reader

    counts: dict[str, int] = {}
    for f in sorted(bag.glob("*.mcap")):
        with open(f, "rb") as fh:
            for _schema, channel, _message in make_reader(fh).iter_messages():
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return counts


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="bench_soak", description=__doc__.split("\n\n")[0])
    ap.add_argument("--hops", type=int, default=1000)
    ap.add_argument("--every", type=float, default=5.0, help="sampling period [s]")
    ap.add_argument("--warmup", type=float, default=60.0, help="warm-up [s]")
    ap.add_argument("--realtime", action="store_true", help="the real-time graph")
    ap.add_argument("--record", action="store_true", help="a recorder attached")
    ap.add_argument("--stall", action="store_true", help="under the stall injector")
    a = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT / "bench"))
    from stall_injector import Injected

    env = dict(os.environ, ROS_DOMAIN_ID=str(150 + os.getpid() % 50))
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    with tempfile.TemporaryDirectory() as tmp:
        summary = Path(tmp) / "summary.json"
        bag = Path(tmp) / "bag"
        cmd = [str(BRINGUP), "--hops", str(a.hops), "--trajectory-dir", str(TRAJ)]
        cmd += ["--json", str(summary), "--timeout", str(10 * a.hops)]
        cmd += ["--mode", "realtime"] if a.realtime else []
        cmd += ["--record", str(bag)] if a.record else []
        injector = Injected() if a.stall else None
        if injector is not None:
            injector.__enter__()
            if injector.refused:
                print(f"bench_soak: no stalls: {injector.refused}", file=sys.stderr)
        p = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        t0 = time.monotonic()
        series: dict[str, list[tuple[float, float]]] = {}
        try:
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
        finally:
            if injector is not None:
                injector.__exit__(None, None, None)
        stderr = p.stderr.read().decode(errors="replace")
        ok = p.returncode == 0
        run = json.loads(summary.read_text()) if summary.exists() else {}
        bag_ok = None
        if a.record:
            counts_file = Path(f"{bag}.counts.json")
            recorded = json.loads(counts_file.read_text()) if counts_file.exists() else {}
            try:
                read = bag_counts(bag)
                bag_ok = bool(read) and all(
                    read.get(k if k.startswith("/") else "/" + k, 0) == v
                    for k, v in recorded.get("counts", recorded).items()
                    if isinstance(v, int)
                )
            except Exception as e:  # an unreadable bag is the finding
                print(f"bench_soak: the bag does not read: {e}", file=sys.stderr)
                bag_ok = False
    hops = len(run.get("hops", []))
    wall = time.monotonic() - t0
    print(f"\n{'process':<18} {'after warm-up':>14} {'end':>8} {'max':>8} {'growth':>8} {'/h':>7}")
    figures = {}
    for role, s in sorted(series.items()):
        after = [(t, v) for t, v in s if t >= a.warmup] or [s[-1]]
        (t_base, base), (t_end, end) = after[0], after[-1]
        rate = (end - base) / max(t_end - t_base, 1e-9) * 3600.0
        figures[role] = {
            "rss_after_warmup_mb": round(base, 1),
            "rss_end_mb": round(end, 1),
            "rss_max_mb": round(max(v for _t, v in after), 1),
            "growth_mb": round(end - base, 1),
            "growth_mb_per_h": round(rate, 1),
        }
        f = figures[role]
        print(
            f"{role:<18} {f['rss_after_warmup_mb']:>14.1f} {f['rss_end_mb']:>8.1f} "
            f"{f['rss_max_mb']:>8.1f} {f['growth_mb']:>8.1f} {f['growth_mb_per_h']:>7.1f}"
        )
    out = {
        "hops": hops,
        "ok": ok,
        "loop_deaths": run.get("loop_deaths", {}),
        "bag_reads": bag_ok,
        "stalls": injector.figures if injector is not None else None,
        "wall_s": round(wall, 1),
        "rss": figures,
    }
    if not ok:
        print(stderr[-3000:], file=sys.stderr)
    print(json.dumps(out))
    return 0 if ok and bag_ok is not False else 1


if __name__ == "__main__":
    sys.exit(main())

"""Stall injector: takes each CPU away from everything else for short random stretches, as a
hypervisor does when it deschedules a virtual CPU, or an interrupt storm on a real robot PC.

One process per CPU, pinned to it at SCHED_FIFO 99 (above every thread of the graph, the board
emulator's included): it sleeps an exponential time of mean ``--mean-gap`` [s], then spins for
a uniform ``--stall`` range [ms], over and over (by default a stall of 2.1 ms about every
12 ms: a sixth of each CPU). The same ``--seed`` gives the same schedule.
Without the right to SCHED_FIFO it says so and exits with code 3 (a stall at normal priority
would not take the CPU from a real-time thread). On SIGTERM or SIGINT it prints one JSON line:
stalls per CPU and the fraction of time taken. :class:`Injected` runs it around a block.

    python bench/stall_injector.py [--cpus 0 1] [--mean-gap 0.01] [--stall 0.2 4] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import random
import signal
import subprocess
import sys
import time


def _stall_cpu(cpu: int, mean_gap: float, lo: float, hi: float, seed: int, out) -> None:
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    os.sched_setaffinity(0, {cpu})
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(99))
    rnd = random.Random(seed * 1000 + cpu)
    t0, taken, n = time.monotonic(), 0.0, 0
    while not stop:
        time.sleep(rnd.expovariate(1.0 / mean_gap))
        start = time.monotonic()
        end = start + rnd.uniform(lo, hi)
        while time.monotonic() < end:  # the stall: this CPU runs nothing else
            pass
        taken += time.monotonic() - start
        n += 1
    out.put({"cpu": cpu, "stalls": n, "taken_fraction": taken / (time.monotonic() - t0)})


class Injected:
    """The injector, in a process of its own, around a ``with`` block (its default stalls,
    ``seed``, ``mean_gap`` [s] between stalls). ``refused``: why it could not take the CPUs
    (no SCHED_FIFO), else None; after the block, ``figures``: its JSON line as a dict (None
    if it was refused)."""

    def __init__(self, seed: int = 0, mean_gap: float = 0.01):
        self.seed, self.mean_gap = seed, mean_gap
        self.refused: str | None = None
        self.figures: dict | None = None

    def __enter__(self) -> Injected:
        self._proc = subprocess.Popen(
            [sys.executable, __file__, "--seed", str(self.seed), "--mean-gap", str(self.mean_gap)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        time.sleep(0.5)  # its SCHED_FIFO check, and the stalls under way
        if self._proc.poll() == 3:
            self.refused = self._proc.communicate()[1].strip()
        return self

    def __exit__(self, *exc) -> None:
        if self._proc.poll() is None:
            self._proc.terminate()
        out, _ = self._proc.communicate(timeout=30)
        if self._proc.returncode == 0:
            self.figures = json.loads(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cpus", type=int, nargs="*", help="CPUs to stall (default: all allowed)")
    ap.add_argument("--mean-gap", type=float, default=0.01, help="mean time between stalls [s]")
    ap.add_argument("--stall", type=float, nargs=2, default=(0.2, 4.0), help="range [ms]")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    cpus = a.cpus if a.cpus else sorted(os.sched_getaffinity(0))
    try:  # the right to SCHED_FIFO, tried on this process and given back
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(99))
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (PermissionError, OSError) as e:
        print(f"stall_injector: SCHED_FIFO not permitted ({e}): no stalls", file=sys.stderr)
        return 3
    lo, hi = 1e-3 * a.stall[0], 1e-3 * a.stall[1]
    q = mp.Queue()
    procs = [
        mp.Process(target=_stall_cpu, args=(c, a.mean_gap, lo, hi, a.seed, q), daemon=True)
        for c in cpus
    ]
    for p in procs:
        p.start()
    done = []
    signal.signal(signal.SIGTERM, lambda *_: done.append(1))
    signal.signal(signal.SIGINT, lambda *_: done.append(1))
    print(
        f"stall_injector: CPUs {cpus}, a {a.stall[0]}-{a.stall[1]} ms stall every "
        f"{1e3 * a.mean_gap:.0f} ms on average",
        file=sys.stderr,
        flush=True,
    )
    while not done:
        time.sleep(0.05)
    for p in procs:
        p.terminate()
    per_cpu = [q.get(timeout=5) for _ in procs]
    for p in procs:
        p.join(5)
    print(json.dumps({"mean_gap_s": a.mean_gap, "stall_ms": list(a.stall), "cpus": per_cpu}))
    return 0


if __name__ == "__main__":
    sys.exit(main())

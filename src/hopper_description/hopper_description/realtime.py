"""Real-time hygiene of a periodic loop, ROS-free: scheduling priority and CPU affinity with a
clean fallback, the garbage collector kept out of the period, and the loop's own timing
(late periods, compute time, a histogram of the wake-up lateness).
"""

from __future__ import annotations

import gc
import os
import traceback
from dataclasses import dataclass

import numpy as np

# Upper edges of the lateness histogram [s]: how long after its due time a period started.
LATENESS_EDGES = (5e-5, 1e-4, 2e-4, 5e-4, 1e-3, 2e-3, 5e-3, float("inf"))


def configure_process(priority: int = 0, cpu: int | None = None) -> dict[str, str]:
    """Ask for SCHED_FIFO at ``priority`` (0: leave the scheduler alone) and pin to ``cpu``
    (None: any). Returns what happened, for diagnostics; never raises."""
    status = {}
    if priority > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            status["scheduler"] = f"SCHED_FIFO {priority}"
        except (PermissionError, OSError, AttributeError) as e:
            status["scheduler"] = f"SCHED_OTHER (SCHED_FIFO {priority} not permitted: {e})"
    else:
        status["scheduler"] = "SCHED_OTHER"
    if cpu is not None:
        try:
            os.sched_setaffinity(0, {cpu})
            status["affinity"] = f"cpu {cpu}"
        except (OSError, AttributeError, ValueError) as e:
            status["affinity"] = f"any (cpu {cpu} not permitted: {e})"
    else:
        status["affinity"] = "any"
    return status


def freeze_gc() -> None:
    """After start-up: move every object so far out of the collector's view and switch the
    automatic collection off; :meth:`PeriodTiming.collect_if_slack` collects the young
    generation only where a period has time to spare."""
    gc.collect()
    gc.freeze()
    gc.disable()


@dataclass(frozen=True)
class ThreadDeath:
    """What ended a loop thread: its name, the exception and where it was raised."""

    thread: str
    error: str  # "<type>: <message>"
    where: str  # the traceback's last frames

    def __str__(self) -> str:
        return f"thread '{self.thread}' died: {self.error}"


def supervised(name: str, body, on_death):
    """``body`` as the target of a loop thread named ``name``: an exception there is not the
    end of the thread alone. ``on_death(ThreadDeath)`` is called once, in the dying thread,
    before it ends (it puts the robot in its safe state and ends the process)."""

    def run():
        try:
            body()
        except BaseException as e:
            where = "".join(traceback.format_exception(e, limit=-4))
            on_death(ThreadDeath(name, f"{type(e).__name__}: {e}", where))

    return run


class PeriodTiming:
    """Timing of a periodic loop of period ``period`` [s]; preallocated, no work per period
    beyond a few comparisons."""

    def __init__(self, period: float, late_threshold: float = 0.25):
        self.period = period
        self.late_after = late_threshold * period  # [s] a start this late is a late period
        self.edges = np.array(LATENESS_EDGES)
        self.histogram = np.zeros(len(LATENESS_EDGES), dtype=np.int64)
        self.periods = 0
        self.late = 0
        self.overruns = 0  # compute took longer than the period
        self.compute_max = 0.0
        self.compute_sum = 0.0
        self.lateness_max = 0.0
        self.collections = 0
        self._since_gc = 0

    def record(self, lateness: float, compute: float) -> None:
        self.periods += 1
        self.histogram[int(np.searchsorted(self.edges, lateness))] += 1
        if lateness > self.late_after:
            self.late += 1
        if compute > self.period:
            self.overruns += 1
        self.compute_sum += compute
        if compute > self.compute_max:
            self.compute_max = compute
        if lateness > self.lateness_max:
            self.lateness_max = lateness

    def collect_if_slack(self, slack: float, every: int = 200) -> None:
        """Collect the youngest generation at most every ``every`` periods, and only when
        ``slack`` [s] (time left in this period) is at least half a period; every 50th
        collection takes all generations (what is not frozen: little after start-up)."""
        self._since_gc += 1
        if self._since_gc >= every and slack > 0.5 * self.period:
            gc.collect(2 if self.collections % 50 == 49 else 0)
            self.collections += 1
            self._since_gc = 0

    def summary(self) -> dict:
        n = max(self.periods, 1)
        edges, counts = self.edges[:-1], self.histogram[:-1]
        hist = {f"lateness_le_{1e6 * e:.0f}us": int(c) for e, c in zip(edges, counts, strict=True)}
        hist["lateness_gt_5000us"] = int(self.histogram[-1])
        return {
            "periods": self.periods,
            "late_periods": self.late,
            "late_fraction": self.late / n,
            "overruns": self.overruns,
            "compute_mean_us": 1e6 * self.compute_sum / n,
            "compute_max_us": 1e6 * self.compute_max,
            "lateness_max_us": 1e6 * self.lateness_max,
            "gc_collections": self.collections,
            **hist,
        }


class PeriodicLoop:
    """A loop thread that calls ``body()`` once per period: paced by the monotonic clock with
    absolute deadlines (``paced``), or as fast as it goes (lockstep: simulated time only).

    The thread asks for its priority and CPU (:func:`configure_process` acts on the calling
    thread), freezes the collector once started, records its timing, and collects the young
    generation only in periods with slack. A loop that falls more than ``resync_after`` [s]
    behind (a stopped process) starts its schedule anew instead of racing to catch up.
    An exception in ``body`` ends the loop and calls ``on_death(ThreadDeath)`` (see
    :func:`supervised`); ``died`` then holds it.
    """

    def __init__(
        self,
        period: float,
        body,
        paced: bool = True,
        priority: int = 0,
        cpu: int | None = None,
        ready=lambda: True,
        resync_after: float = 0.1,
        on_death=None,
        name: str = "control_loop",
    ):
        self.period = period
        self.body = body
        self.paced = paced
        self.priority, self.cpu = priority, cpu
        self.ready = ready
        self.resync_after = resync_after
        self.timing = PeriodTiming(period)
        self.status: dict[str, str] = {}
        self.resyncs = 0
        self.name = name
        self.on_death = on_death
        self.died: ThreadDeath | None = None
        self._running = False
        self._thread = None

    def start(self):
        import threading

        self._running = True
        target = supervised(self.name, self._run, self._death)
        self._thread = threading.Thread(target=target, name=self.name, daemon=True)
        self._thread.start()

    def _death(self, death: ThreadDeath):
        self.died = death
        self._running = False
        if self.on_death is not None:
            self.on_death(death)

    def stop(self, timeout: float = 1.0):
        import threading

        self._running = False
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout)
            self._thread = None

    def _run(self):
        import time

        self.status = configure_process(self.priority, self.cpu)
        while self._running and not self.ready():
            time.sleep(0.01)
        freeze_gc()
        T = self.period
        due = time.monotonic()
        while self._running:
            if self.paced:
                due += T
                now = time.monotonic()
                if due > now:
                    time.sleep(due - now)
                wake = time.monotonic()
                if wake - due > self.resync_after:
                    self.resyncs += 1
                    due = wake
            else:
                wake = due = time.monotonic()
            self.body()
            done = time.monotonic()
            self.timing.record(wake - due, done - wake)
            self.timing.collect_if_slack(due + T - done if self.paced else T)

    def summary(self) -> dict:
        died = {} if self.died is None else {"died": str(self.died)}
        return {**self.status, **self.timing.summary(), "resyncs": self.resyncs, **died}

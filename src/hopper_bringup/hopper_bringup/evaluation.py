"""Evaluation of a run, ROS-free: the per-hop table and the estimator's accuracy against the
truth, fed message by message from a live graph (the bringup's watcher) or from a bag
(``analyze_bag``), so both report the same numbers.

Inputs, all stamped with the sample time [s]:

* events of the phase estimator (touchdown, lift-off, apex, ...) with the estimated state;
* the estimator's domain per sample, and optionally its motor force and y' (per-hop peak force,
  work and electrical energy, in stance and in all, kept only when ``keep_samples``);
* the true events (the simulator's ground_truth/events, the board emulator's log: touchdown and
  apex with the exact state) and, for the estimator's domain agreement, the true domain per
  sample (ground_truth); a bag without true events gets them from the true samples;
* the Poincare monitor's per-hop figures.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from hopper_description import metrics
from hopper_description.model import Domain

TRUTH_WINDOW = 5000  # newest true samples kept to match estimates against [samples]
NAN = float("nan")


@dataclass
class ApexEvent:
    t: float  # [s]
    hop: int
    clearance: float  # [m] estimated foot clearance at the apex
    height: float  # [m] estimated body height
    energy: float  # [J] estimated mechanical energy


class RunEvaluation:
    def __init__(
        self,
        target: float,
        switches: dict[int, float] | None = None,
        keep_samples: bool = False,
        events_from_samples: bool = False,
    ):
        self.target = target
        self.switches = dict(switches or {})  # hop -> target clearance from the next hop on
        self.keep_samples = keep_samples
        self.events_from_samples = events_from_samples  # no true events: derive them
        self.apexes: list[ApexEvent] = []
        self.touchdowns: list[float] = []
        self.liftoffs: list[float] = []
        self.true_apex: dict[int, float] = {}
        self.unanswered: dict[int, int] = {}  # hop -> the board's periods without a command
        self.true_touchdowns: list[float] = []
        self.monitor: dict[int, dict] = {}
        self.agree = self.compared = 0
        self._truth: OrderedDict[int, int] = OrderedDict()  # stamp [us] -> true domain
        self._prev_true_stance: bool | None = None
        self._samples: list[tuple[float, float, float, float]] = []  # (t, u, yd, stance)

    # -- feeding ------------------------------------------------------------------------------
    @staticmethod
    def _key(t: float) -> int:
        return round(t * 1e6)

    def truth(self, t: float, domain: int, hop: int, foot_height: float):
        self._truth[self._key(t)] = domain
        if len(self._truth) > TRUTH_WINDOW:
            self._truth.popitem(last=False)
        if not self.events_from_samples:
            return
        stance = Domain(domain).stance
        if stance and self._prev_true_stance is False:
            self.true_touchdowns.append(t)
        self._prev_true_stance = stance
        if not stance:
            self.true_apex[hop] = max(self.true_apex.get(hop, -1.0), foot_height)

    def true_event(self, t: float, kind: str, hop: int, clearance: float):
        """A true touchdown or apex (exact time [s], foot clearance [m] at the apex)."""
        if kind == "touchdown":
            self.true_touchdowns.append(t)
        elif kind == "apex":
            self.true_apex[hop] = clearance

    def estimate(self, t: float, domain: int, u: float = NAN, yd: float = NAN):
        true = self._truth.get(self._key(t))
        if true is not None:
            self.compared += 1
            self.agree += int(true == domain)
        if self.keep_samples:
            self._samples.append((t, u, yd, float(Domain(domain).stance)))

    def event(self, t: float, kind: str, hop: int, clearance=NAN, height=NAN, energy=NAN):
        if kind == "touchdown":
            self.touchdowns.append(t)
        elif kind == "liftoff":
            self.liftoffs.append(t)
        elif kind == "apex":
            self.apexes.append(ApexEvent(t, hop, clearance, height, energy))

    def monitor_report(self, hop: int, peak_force: float, mechanical_work: float):
        self.monitor[hop] = {"peak_force_N": peak_force, "mechanical_work_J": mechanical_work}

    # -- results ------------------------------------------------------------------------------
    def target_at(self, hop: int) -> float:
        for h, c in sorted(self.switches.items(), reverse=True):
            if hop > h:
                return c
        return self.target

    def hops(self, params=None) -> list[dict]:
        """One row per apex (in time order): the estimated apex, the true one where known,
        the board's periods since the last apex that held a stale command for want of a
        timely one (against the board emulator; None elsewhere), the touchdown and lift-off
        before it, peak force and work of the hop (from the monitor, or from the samples when
        kept; electrical energy too with ``params``)."""
        rows = []
        samples = np.array(sorted(self._samples)) if self._samples else np.zeros((0, 4))
        prev_t = -math.inf
        for a in sorted(self.apexes, key=lambda a: a.t):
            td = [x for x in self.touchdowns if prev_t < x < a.t]
            lo = [x for x in self.liftoffs if td and td[-1] < x < a.t]
            row = {
                "hop": a.hop,
                "t_s": a.t,
                "apex_clearance_est_m": a.clearance,
                "apex_height_est_m": a.height,
                "energy_J": a.energy,
                "touchdown_s": td[-1] if td else NAN,
                "liftoff_s": lo[0] if lo else NAN,
                "stance_s": lo[0] - td[-1] if lo else NAN,
                "apex_clearance_true_m": self.true_apex.get(a.hop),
                "unanswered_periods": self.unanswered.get(a.hop),
                "target_m": self.target_at(a.hop),
            }
            row.update(self.monitor.get(a.hop, {}))
            if len(samples):
                sel = (samples[:, 0] > prev_t) & (samples[:, 0] <= a.t)
                t, u, yd, stance = samples[sel].T
                row["peak_force_N"] = float(np.abs(u).max()) if len(u) else NAN
                row["mechanical_work_J"] = metrics.mechanical_energy(t, u, yd)
                if params is not None:
                    # All of it (stance force, flight hold, lock pulse), and the stance part
                    # alone: the paper's definition counts the optimal stance force only.
                    st = stance > 0.5
                    row["electrical_energy_J"] = metrics.electrical_energy(params, t, u, yd)
                    row["electrical_energy_stance_J"] = metrics.electrical_energy(
                        params, t[st], u[st], yd[st]
                    )
            rows.append(row)
            prev_t = a.t
        return rows

    def estimator_accuracy(self) -> dict:
        delays = []
        for te in self.touchdowns:
            before = [tt for tt in self.true_touchdowns if tt <= te + 1e-9]
            if before:
                delays.append(te - before[-1])
        return {
            "domain_agreement": self.agree / self.compared if self.compared else NAN,
            "samples_compared": self.compared,
            "touchdown_delay_s_max": max(delays) if delays else NAN,
            "touchdown_delays_s": delays,
        }

    def target_held(self, after_hop: int = 5, tolerance: float = 0.01) -> dict:
        """Whether every apex after ``after_hop`` is within ``tolerance`` [m] of its target
        (the true apex where known, else the estimate); a switch of the target starts a
        transient of its own, so are the ``after_hop`` hops after it."""
        errors = []
        for r in self.hops():
            hop = r["hop"]
            if hop <= after_hop or any(h < hop <= h + after_hop for h in self.switches):
                continue
            h = r["apex_clearance_true_m"]
            h = r["apex_clearance_est_m"] if h is None else h
            errors.append(h - r["target_m"])
        worst = max((abs(e) for e in errors), default=NAN)
        return {
            "held": bool(errors) and worst <= tolerance,
            "hops_checked": len(errors),
            "max_abs_error_m": worst,
            "mean_error_m": float(np.mean(errors)) if errors else NAN,
            "tolerance_m": tolerance,
            "after_hop": after_hop,
        }

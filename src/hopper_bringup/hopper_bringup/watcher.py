"""The bringup's own node: feeds the run's evaluation (hopper_bringup.evaluation) from the
graph at the rate it needs. Subscribes hop_events and ground_truth/events (transient local:
the first hops too), poincare, /diagnostics; only with ``evaluate`` (the estimator's domain
agreement) also the two 1 kHz streams ground_truth and hop_state (best effort)."""

from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray

from hopper_msgs.msg import HopEvent, HopState, PoincareReport
from hopper_ros.node_util import qos_best_effort, qos_events, qos_latched, stamp_to_float
from hopper_ros.ros_conversions import EVENT_KINDS

from .evaluation import RunEvaluation


class Watcher:
    def __init__(self, node, evaluation: RunEvaluation, evaluate: bool = True):
        self.node = node
        self.eval = evaluation
        self.report: dict | None = None
        self.diagnostics: dict[str, dict] = {}  # newest status per name (1 Hz from each node)
        self.last_event_wall = 0.0  # [s] monotonic time of the newest hop event received
        self.stalled = False  # the run ended because no hop event came (bringup)
        self._deaths: dict[str, str] = {}  # status name -> a dead loop thread's reason
        node.create_subscription(HopEvent, "hop_events", self.on_event, qos_events())
        node.create_subscription(HopEvent, "ground_truth/events", self.on_true_event, qos_events())
        node.create_subscription(PoincareReport, "poincare", self.on_report, qos_latched())
        node.create_subscription(DiagnosticArray, "/diagnostics", self.on_diagnostics, 50)
        if evaluate:
            node.create_subscription(HopState, "ground_truth", self.on_truth, qos_best_effort(100))
            node.create_subscription(HopState, "hop_state", self.on_est, qos_best_effort(100))

    def loop_deaths(self) -> dict[str, str]:
        """Status name -> why, for each status that reported a dead loop thread (ERROR, with
        its ``thread`` and ``error``), kept whatever came after it."""
        return dict(self._deaths)

    @property
    def apexes(self) -> int:
        return len(self.eval.apexes)

    @property
    def last_hop(self) -> int:
        return max((a.hop for a in self.eval.apexes), default=0)

    def on_truth(self, m: HopState):
        self.eval.truth(stamp_to_float(m.header.stamp), m.domain, m.hop_index, m.foot_height)

    def on_est(self, m: HopState):
        self.eval.estimate(stamp_to_float(m.header.stamp), m.domain)

    def on_event(self, m: HopEvent):
        self.last_event_wall = time.monotonic()
        s = m.state
        kind = EVENT_KINDS.get(m.event, "unknown")
        t = stamp_to_float(m.header.stamp)
        self.eval.event(t, kind, m.hop_index, s.foot_height, s.q[0], s.energy)

    def on_true_event(self, m: HopEvent):
        kind = EVENT_KINDS.get(m.event, "unknown")
        self.eval.true_event(stamp_to_float(m.header.stamp), kind, m.hop_index, m.state.foot_height)

    def on_report(self, m: PoincareReport):
        self.report = {
            "hop_index": m.hop_index,
            "section_names": list(m.section_names),
            "max_modulus": m.max_modulus,
            "eigenvalues_real": list(m.eigenvalues_real),
            "eigenvalues_imag": list(m.eigenvalues_imag),
            "estimate_valid": m.estimate_valid,
            "condition_number": m.condition_number,
            "standard_error": m.standard_error,
            "samples_used": m.samples_used,
            "fixed_point": list(m.fixed_point),
            "apex_clearance": m.apex_clearance,
            "apex_error": m.apex_error,
            "target_clearance": m.target_clearance,
            "peak_force": m.peak_force,
            "energy": m.energy,
        }
        self.eval.monitor_report(m.hop_index, m.peak_force, m.mechanical_work)

    def on_diagnostics(self, m: DiagnosticArray):
        for st in m.status:
            level = st.level[0] if isinstance(st.level, bytes) else int(st.level)
            values = {kv.key: kv.value for kv in st.values}
            self.diagnostics[st.name] = {"level": level, "message": st.message, "values": values}
            if level == 2 and "thread" in values:
                self._deaths.setdefault(st.name, st.message)

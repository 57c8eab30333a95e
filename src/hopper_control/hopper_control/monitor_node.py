"""Poincare monitor node: the apex return map estimated from the measured hops.

Subscribes: hops (hopper_msgs/Hop, reliable: once per hop, its apex, peak force and
  mechanical work, closed by the estimator), ground_truth/events (the simulator's; only its
  PERTURBATION events: a deliberate kick is a known input, the apex pair it starts is left out
  of the fit), regulator (hopper_msgs/ApexRegulation, reliable: while the apex regulator acts,
  its integral is a coordinate of the loop's state, and the section gets it as
  ``regulator_integral``; the map is then the regulated loop's).
Publishes:  poincare (hopper_msgs/PoincareReport, reliable + transient local), /diagnostics
  (WARN when max |lambda| exceeds warn_modulus, ERROR at 1 or above).
Parameters: target_clearance [m] (settable), section (comma-separated of z_b, y, delta, yd,
  deltad), window (apex pairs), min_spread [m], max_standard_error (of the fit's Jacobian in
  spread-scaled coordinates: a fit of sensor noise alone is not an estimate), warn_modulus.
"""

from __future__ import annotations

import math

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from hopper_msgs.msg import ApexRegulation, Hop, HopEvent, PoincareReport
from hopper_ros.node_util import (
    declare,
    publish_status,
    qos_events,
    qos_latched,
    qos_reliable,
    run_node,
    stamp_to_float,
)

from .monitor import MAX_STANDARD_ERROR, MIN_SPREAD, REGULATOR, PoincareMonitor


class MonitorNode(Node):
    def __init__(self, **overrides):
        super().__init__(
            "hopper_monitor",
            parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()],
        )
        target = declare(
            self, "target_clearance", 0.3, "target clearance [m]", (0.0, 1.0), read_only=False
        )
        section = declare(self, "section", "z_b", "apex section coordinates")
        window = declare(self, "window", 12, "apex pairs in the fit", (3, 200))
        spread = declare(self, "min_spread", MIN_SPREAD, "spread for a valid fit [m]", (0.0, 1.0))
        se = declare(
            self,
            "max_standard_error",
            MAX_STANDARD_ERROR,
            "standard error for a valid fit",
            (0.0, 10.0),
        )
        self.warn = declare(self, "warn_modulus", 0.9, "warn above this max |lambda|", (0.0, 2.0))
        self.names = tuple(s.strip() for s in section.split(",") if s.strip())
        self._monitor_args = dict(window=window, min_spread=spread, max_standard_error=se)
        self.mon = PoincareMonitor(target, section=self.names, **self._monitor_args)
        self.regulation: ApexRegulation | None = None  # the controller's newest
        latched = qos_latched()
        self.pub = self.create_publisher(PoincareReport, "poincare", latched)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(Hop, "hops", self.on_hop, qos_reliable())
        self.create_subscription(HopEvent, "ground_truth/events", self.on_kick, qos_events())
        self.create_subscription(ApexRegulation, "regulator", self.on_regulation, qos_reliable())
        self.add_on_set_parameters_callback(self.on_set)
        self.create_timer(1.0, self.publish_diagnostics)

    def on_set(self, params):
        for p in params:
            if p.name == "target_clearance":
                self.mon.target = float(p.value)
        return SetParametersResult(successful=True)

    def on_kick(self, msg: HopEvent):
        if msg.event == HopEvent.PERTURBATION:
            self.mon.on_perturbation(stamp_to_float(msg.header.stamp))

    def on_regulation(self, msg: ApexRegulation):
        """The regulator's action at an apex: with it active the loop's state holds its
        integral, and the section follows (a new section starts a new fit)."""
        self.regulation = msg
        names = (*self.names, REGULATOR) if msg.active else self.names
        if names != self.mon.section:
            self.mon = PoincareMonitor(self.mon.target, section=names, **self._monitor_args)

    def _integral_before(self, hop_index: int) -> float:
        """The regulator's integral before its update at the apex of ``hop_index``: after
        the previous apex's update (that message came a hop ago), or this apex's own
        ``integral_before`` if it came first."""
        r = self.regulation
        if r is None:
            return math.nan
        return r.integral_before if r.hop_index >= hop_index else r.integral

    def on_hop(self, msg: Hop):
        st = msg.state
        t = stamp_to_float(msg.header.stamp)
        extra = {REGULATOR: self._integral_before(st.hop_index)}
        r = self.mon.on_apex(
            st.hop_index, [*st.q, *st.qd], st.foot_height, st.energy, t, extra=extra,
            work=(msg.peak_force, msg.mechanical_work),
        )  # fmt: skip
        rep = PoincareReport()
        rep.header = msg.header
        rep.hop_index = r.hop_index
        rep.section_names = list(self.mon.section)
        rep.section_state = [float(v) for v in r.section_state]
        rep.fixed_point = [float(v) for v in r.fixed_point]
        rep.jacobian = [float(v) for v in np.asarray(r.jacobian).ravel()]
        rep.eigenvalues_real = [float(v.real) for v in r.eigenvalues]
        rep.eigenvalues_imag = [float(v.imag) for v in r.eigenvalues]
        rep.max_modulus = r.max_modulus
        rep.estimate_valid = r.valid
        rep.condition_number = r.condition_number if math.isfinite(r.condition_number) else -1.0
        rep.standard_error = r.standard_error if math.isfinite(r.standard_error) else -1.0
        rep.samples_used = r.samples_used
        rep.apex_height = r.apex_height
        rep.apex_clearance = r.apex_clearance
        rep.target_clearance = self.mon.target
        rep.apex_error = r.apex_error
        rep.energy = r.energy
        rep.energy_change = r.energy_change
        rep.peak_force = r.peak_force
        rep.mechanical_work = r.mechanical_work
        self.pub.publish(rep)

    def publish_diagnostics(self):
        r = self.mon.last
        if r is None or not r.valid:
            level, msg = DiagnosticStatus.OK, "collecting apexes"
        elif r.max_modulus >= 1.0:
            level, msg = DiagnosticStatus.ERROR, f"unstable: |lambda| {r.max_modulus:.3f}"
        elif r.max_modulus > self.warn:
            level, msg = DiagnosticStatus.WARN, f"near 1: |lambda| {r.max_modulus:.3f}"
        else:
            level, msg = DiagnosticStatus.OK, f"stable: |lambda| {r.max_modulus:.3f}"
        values = {}
        if r is not None:
            values = {
                "hop": r.hop_index,
                "apex_error_m": f"{r.apex_error:.4f}",
                "standard_error": f"{r.standard_error:.3f}",
            }
        publish_status(self, self.pub_diag, "Poincare monitor", level, msg, values)


def main(args=None):
    run_node(MonitorNode, args)


if __name__ == "__main__":
    main()

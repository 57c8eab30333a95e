"""Phase estimator node: the hybrid-dynamics filter over joint_states (never ground truth).

Subscribes: joint_states (sensor_msgs/JointState, best effort), robot_parameters
  (hopper_msgs/HopperParameters, transient local: the model is built from it).
Publishes:  hop_state (hopper_msgs/HopState, qos_stream), hop_events (hopper_msgs/HopEvent,
  qos_events: reliable, transient local, last 200), /diagnostics.
Parameters: control_period [s], accel_std [m/s^2], stay_prob, min_dwell, pos_std_scale,
  vel_std_scale (multipliers of the default measurement noise). The measured subset is taken
  from the first joint_states message (NaN = not measured).
"""

from __future__ import annotations

import math

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from hopper_description.model import HopperModel
from hopper_msgs.msg import HopEvent, HopperParameters, HopState
from hopper_ros.node_util import (
    declare,
    publish_status,
    qos_best_effort,
    qos_events,
    qos_latched,
    qos_stream,
    run_node,
    stamp_to_float,
)
from hopper_ros.ros_conversions import params_from_msg

from .estimator import EstimatorConfig, PhaseEstimator
from .ros_conversions import hop_event_msg, hop_state_msg

JOINTS = ["body_height", "mover_deflection", "spring_deflection"]


class EstimatorNode(Node):
    def __init__(self, **overrides):
        super().__init__(
            "hopper_estimator",
            parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()],
        )
        self.period = declare(self, "control_period", 1e-3, "control period [s]", (1e-4, 0.02))
        self.accel_std = declare(self, "accel_std", 2.0, "process noise [m/s^2]", (1e-3, 1e3))
        self.stay = declare(self, "stay_prob", 0.98, "domain stay prior", (0.5, 0.99999))
        self.dwell = declare(self, "min_dwell", 1, "periods to accept a domain", (1, 20))
        self.ps = declare(self, "pos_std_scale", 1.0, "position noise multiplier", (0.01, 100.0))
        self.vs = declare(self, "vel_std_scale", 1.0, "velocity noise multiplier", (0.01, 100.0))
        self.est: PhaseEstimator | None = None
        self.model: HopperModel | None = None
        self.count = 0
        self.events = 0
        self.predicted = 0  # periods without a sample, bridged by prediction
        self._t_last = None
        self._last_state = None
        self.resent = 0  # repeated samples answered without a filter update
        latched = qos_latched()
        self.create_subscription(HopperParameters, "robot_parameters", self.on_params, latched)
        self.create_subscription(JointState, "joint_states", self.on_joints, qos_best_effort())
        self.pub_state = self.create_publisher(HopState, "hop_state", qos_stream())
        self.pub_events = self.create_publisher(HopEvent, "hop_events", qos_events())
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_timer(1.0, self.publish_diagnostics)

    def on_params(self, msg):
        self.model = HopperModel(params_from_msg(msg))
        self.est = None  # rebuilt at the next sample with the new model

    def on_joints(self, msg: JointState):
        if self.model is None:
            return
        idx = [msg.name.index(j) for j in JOINTS]
        pos = np.array([msg.position[i] for i in idx])
        vel = np.array([msg.velocity[i] for i in idx]) if msg.velocity else np.full(3, np.nan)
        u = msg.effort[idx[1]] if msg.effort else 0.0
        t = stamp_to_float(msg.header.stamp)
        if self._t_last is not None and self._last_state is not None:
            if abs(t - self._t_last) < 0.25 * self.period:
                # The same sample again (a lockstep resend): answer it, but do not run the
                # filter a second period on it (that put the estimate one period ahead).
                self.pub_state.publish(self._last_state)
                self.resent += 1
                return
            if t < self._t_last:  # time went back (a simulator reset, a board reboot)
                self.est, self._t_last = None, None
        if self.est is None:
            base = EstimatorConfig()
            cfg = EstimatorConfig(
                period=self.period,
                pos_std=tuple(self.ps * v for v in base.pos_std),
                vel_std=tuple(self.vs * v for v in base.vel_std),
                measured_pos=tuple(bool(np.isfinite(v)) for v in pos),
                measured_vel=tuple(bool(np.isfinite(v)) for v in vel),
                accel_std=self.accel_std,
                stay_prob=self.stay,
                min_dwell=self.dwell,
            )
            self.est = PhaseEstimator(self.model, cfg)
            x0 = np.zeros(6)
            x0[:3] = np.where(np.isfinite(pos), pos, 0.0)
            if not np.isfinite(pos[2]):
                x0[2] = 0.0
            self.est.reset(x0)
        u = u if math.isfinite(u) else 0.0
        if self._t_last is not None:
            gap = round((t - self._t_last) / self.period)
            if 2 <= gap <= 100:  # samples lost in transport (hardware links): predict over them
                for _ in range(gap - 1):
                    self.est.predict(u)
                self.predicted += gap - 1
        self._t_last = t
        out = self.est.update(t, pos, vel, u)
        self.count += 1
        state = hop_state_msg(out, msg.header.stamp, u)
        for kind, a, b in out.events:
            self.pub_events.publish(hop_event_msg(kind, a, b, state))
            self.events += 1
        self.pub_state.publish(state)
        self._last_state = state

    def publish_diagnostics(self):
        ok = self.est is not None
        values = {"samples": self.count, "events": self.events, "predicted": self.predicted}
        values["resent"] = self.resent
        if ok:
            values["domain"] = self.est.domain.label
        publish_status(
            self,
            self.pub_diag,
            "phase estimator",
            DiagnosticStatus.OK if ok else DiagnosticStatus.WARN,
            "estimating" if ok else "waiting for robot_parameters",
            values,
        )


def main(args=None):
    run_node(EstimatorNode, args)


if __name__ == "__main__":
    main()

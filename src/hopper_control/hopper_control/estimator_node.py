"""Phase estimator node: the hybrid-dynamics filter over joint_states (never ground truth).

Subscribes: joint_states (sensor_msgs/JointState, best effort), robot_parameters
  (hopper_msgs/HopperParameters, transient local: the model is built from it).
Publishes:  hop_state (hopper_msgs/HopState, qos_stream), hop_events (hopper_msgs/HopEvent,
  qos_events: reliable, transient local, last 200), hops (hopper_msgs/Hop, qos_events: at each
  apex the hop since the previous one, its peak force and motor work), /diagnostics.
Parameters: control_period [s], accel_std [m/s^2], stay_prob, min_dwell, pos_std_scale,
  vel_std_scale (multipliers of the default measurement noise). The measured subset is taken
  from the first joint_states message (NaN = not measured); resends, lost samples and resets
  are handled by :class:`hopper_control.estimator.SampleEstimator`. In a control chain (the
  loop host) joint_states is not subscribed: the robot interface calls the core each period.
"""

from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from hopper_description.metrics import HopWork
from hopper_description.model import HopperModel
from hopper_msgs.msg import Hop, HopEvent, HopperParameters, HopState
from hopper_ros.node_util import (
    declare,
    publish_status,
    qos_events,
    qos_latched,
    qos_loop,
    qos_stream,
    run_node,
    stamp_to_float,
    subscribed,
)
from hopper_ros.ros_conversions import joint_state_sample, params_from_msg

from .estimator import EstimatorConfig, SampleEstimator
from .ros_conversions import hop_event_msg, hop_msg, hop_state_msg


class EstimatorNode(Node):
    def __init__(self, chained: bool = False, **overrides):
        super().__init__(
            "hopper_estimator",
            parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()],
        )
        base = EstimatorConfig()
        ps = declare(self, "pos_std_scale", 1.0, "position noise multiplier", (0.01, 100.0))
        vs = declare(self, "vel_std_scale", 1.0, "velocity noise multiplier", (0.01, 100.0))
        self.cfg = EstimatorConfig(
            period=declare(self, "control_period", base.period, "control period [s]", (1e-4, 0.02)),
            accel_std=declare(
                self, "accel_std", base.accel_std, "process noise [m/s^2]", (1e-3, 1e3)
            ),
            stay_prob=declare(
                self, "stay_prob", base.stay_prob, "domain stay prior", (0.5, 0.99999)
            ),
            min_dwell=declare(
                self, "min_dwell", base.min_dwell, "periods to accept a domain", (1, 20)
            ),
            pos_std=tuple(ps * v for v in base.pos_std),
            vel_std=tuple(vs * v for v in base.vel_std),
        )
        self.core: SampleEstimator | None = None
        # Measured subsets to build the filter for ahead (the robot interface's, when known).
        self.warm_subsets: list[tuple] = []
        self._last_state: HopState | None = None
        latched = qos_latched()
        self.create_subscription(HopperParameters, "robot_parameters", self.on_params, latched)
        if not chained:  # chained: the robot interface's loop calls the core directly
            self.create_subscription(
                JointState,
                "joint_states",
                self.on_joints,
                qos_loop(self.get_parameter("use_sim_time").value),
            )
        self.pub_state = self.create_publisher(HopState, "hop_state", qos_stream())
        self.pub_events = self.create_publisher(HopEvent, "hop_events", qos_events())
        self.pub_hops = self.create_publisher(Hop, "hops", qos_events())
        self.work = HopWork()  # the hop's peak force and work since the last apex
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_timer(1.0, self.publish_diagnostics)

    def on_params(self, msg):
        # Rebuilt with the new model; the filter starts at the next sample.
        self.core = SampleEstimator(HopperModel(params_from_msg(msg)), self.cfg)
        for subset in self.warm_subsets:
            self.core.warm(*subset)

    def on_joints(self, msg: JointState):
        if self.core is None:
            return
        pos, vel, u = joint_state_sample(msg)
        out, repeated = self.core.update(stamp_to_float(msg.header.stamp), pos, vel, u)
        self.publish_estimate(out, repeated, msg.header.stamp, u)

    def publish_estimate(self, out, repeated: bool, stamp, u: float):
        """hop_state (when anyone takes it), hop_events and hops of an estimate."""
        wanted = subscribed(self.pub_state)
        if repeated:  # answer a resend with the very same state
            if wanted and self._last_state is not None:
                self.pub_state.publish(self._last_state)
            return
        self.work.add(u if math.isfinite(u) else 0.0, float(out.x[4]), self.cfg.period)
        state = hop_state_msg(out, stamp, u) if wanted or out.events else None
        for kind, a, b in out.events:
            self.pub_events.publish(hop_event_msg(kind, a, b, state))
            if kind == "apex":
                self.pub_hops.publish(hop_msg(state, *self.work.close()))
        if wanted:
            self.pub_state.publish(state)
        self._last_state = state

    def publish_diagnostics(self):
        core = self.core
        ok = core is not None
        values = dict(core.counts) if ok else {}
        if ok and core.est is not None:
            values["domain"] = core.est.domain.label
        level = DiagnosticStatus.OK if ok else DiagnosticStatus.WARN
        msg = "estimating" if ok else "waiting for robot_parameters"
        publish_status(self, self.pub_diag, "phase estimator", level, msg, values)


def main(args=None):
    run_node(EstimatorNode, args)


if __name__ == "__main__":
    main()

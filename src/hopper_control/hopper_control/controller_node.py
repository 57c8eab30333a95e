"""Playback/PD controller node: the optimal force against the time since the detected
touchdown, the same node for the simulator and the hardware bridge.

Subscribes: hop_state (hopper_msgs/HopState, best effort), hop_events (hopper_msgs/HopEvent,
  reliable: the apex switches a pending target), robot_parameters (transient local).
Publishes:  actuator/command (hopper_msgs/ActuatorCommand, qos_stream; stamped with the
  hop_state it answers), /diagnostics.
Parameters: trajectory_dir (files <model>_<clearance>.npz made by ``optimize``; the node
  never optimizes), clearance [m] (settable at run time: switches at the next apex if its
  file exists), kp [N/m], kd
  [N s/m] (PD on y, settable), lock_pulse_force [N], lock_pulse_duration [s],
  hop_state_timeout [s] (no hop_state for longer: motor disabled), control_period [s],
  mode (playback | zero: zero current, for drop tests).
Services:   load_trajectory (hopper_msgs/LoadTrajectory): play another file from the next apex.
"""

from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from hopper_description.model import HopperModel
from hopper_msgs.msg import ActuatorCommand, HopEvent, HopperParameters, HopState
from hopper_msgs.srv import LoadTrajectory
from hopper_ros.node_util import (
    declare,
    publish_status,
    qos_best_effort,
    qos_latched,
    qos_reliable,
    qos_stream,
    refuse,
    run_node,
)
from hopper_ros.ros_conversions import params_from_msg

from .controller import SOURCE_SAFE, ControllerConfig, PlaybackController
from .trajectory_file import load_trajectory, trajectory_path


class ControllerNode(Node):
    def __init__(self, **overrides):
        super().__init__(
            "hopper_controller",
            parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()],
        )
        self.dir = declare(self, "trajectory_dir", "out/trajectories", "trajectory files")
        self.clearance = declare(
            self, "clearance", 0.3, "target foot clearance [m]", (0.05, 0.6), read_only=False
        )
        kp = declare(self, "kp", 0.0, "PD on y: stiffness [N/m]", (0.0, 1e5), read_only=False)
        kd = declare(self, "kd", 0.0, "PD on y: damping [N s/m]", (0.0, 1e4), read_only=False)
        lpf = declare(self, "lock_pulse_force", 0.0, "lock pulse [N]", (0.0, 450.0))
        lpd = declare(self, "lock_pulse_duration", 0.0, "lock pulse [s]", (0.0, 0.1))
        self.timeout = declare(self, "hop_state_timeout", 0.05, "safe stop after [s]", (1e-3, 5.0))
        period = declare(self, "control_period", 1e-3, "control period [s]", (1e-4, 0.02))
        delay = declare(
            self,
            "actuation_delay",
            0.0,
            "sample to the start of the period the command acts in [s] (0: lockstep)",
            (0.0, 0.05),
        )
        self.mode = declare(
            self,
            "mode",
            "playback",
            "playback | zero (zero current: drop tests)",
            ["playback", "zero"],
        )
        self.cfg = ControllerConfig(
            kp=kp,
            kd=kd,
            lock_pulse_force=lpf,
            lock_pulse_duration=lpd,
            period=period,
            actuation_delay=delay,
        )
        self.model: HopperModel | None = None
        self.ctl: PlaybackController | None = None
        self.seq = 0
        self.counts = {"commands": 0, "safe_stops": 0, "switches": 0}
        self._last_state_wall = None
        self._safe = False
        latched = qos_latched()
        self.create_subscription(HopperParameters, "robot_parameters", self.on_params, latched)
        self.create_subscription(HopState, "hop_state", self.on_state, qos_best_effort())
        self.create_subscription(HopEvent, "hop_events", self.on_event, qos_reliable())
        self.pub = self.create_publisher(ActuatorCommand, "actuator/command", qos_stream())
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.create_service(LoadTrajectory, "load_trajectory", self.on_load_trajectory)
        self.create_timer(0.01, self.check_timeout)
        self.create_timer(1.0, self.publish_diagnostics)

    def log(self, s):
        self.get_logger().info(s)

    def on_params(self, msg):
        self.model = HopperModel(params_from_msg(msg))
        if self.mode == "zero":
            return
        path = trajectory_path(self.dir, self.model.params.model, self.clearance)
        try:
            tf = load_trajectory(path, self.model.params)
        except Exception as e:
            self.get_logger().error(f"{e}; make it with `optimize` (hopper_planning)")
            return
        self.ctl = PlaybackController(tf, self.cfg)
        self.log(f"playing {path}")

    def on_set_parameters(self, params):
        for p in params:
            if p.name == "clearance":
                if self.model is None:
                    return refuse("no robot_parameters yet")
                if self.ctl is None:
                    return refuse("no trajectory playing")
                try:
                    path = trajectory_path(self.dir, self.model.params.model, p.value)
                    tf = load_trajectory(path, self.model.params)
                except Exception as e:
                    return refuse(f"clearance {p.value} m: {e}")
                self.ctl.switch_at_next_apex(tf)
                self.log(f"target {p.value} m from the next apex")
            elif p.name in ("kp", "kd"):
                setattr(self.cfg, p.name, float(p.value))
        return SetParametersResult(successful=True)

    def on_load_trajectory(self, req, resp):
        """Load a trajectory file (checked against robot_parameters); it plays from the next
        apex."""
        if self.model is None or self.ctl is None:
            resp.success, resp.message = False, "no robot_parameters yet"
            return resp
        try:
            tf = load_trajectory(req.path, self.model.params)
        except Exception as e:
            resp.success, resp.message = False, str(e)
            return resp
        self.ctl.switch_at_next_apex(tf)
        resp.success, resp.message = True, f"{req.path} plays from the next apex"
        resp.model, resp.clearance, resp.cost = tf.model, tf.clearance, tf.cost
        return resp

    def on_event(self, msg: HopEvent):
        if msg.event == HopEvent.APEX and self.ctl is not None:
            before = self.ctl.traj
            self.ctl.on_apex()
            if self.ctl.traj is not before:
                self.counts["switches"] += 1

    def on_state(self, msg: HopState):
        if self.mode == "zero":  # drop test: the motor holds zero current
            self._last_state_wall = time.monotonic()
            cmd = ActuatorCommand(
                mode=ActuatorCommand.MODE_FORCE, force=0.0, source=ActuatorCommand.SOURCE_MANUAL
            )
            cmd.header.stamp = msg.header.stamp
            self.pub.publish(cmd)
            return
        if self.ctl is None:
            return
        self._last_state_wall = time.monotonic()
        self._safe = False
        c = self.ctl.command(msg.time_since_touchdown, msg.q[1], msg.qd[1])
        cmd = ActuatorCommand()
        cmd.header.stamp = msg.header.stamp
        cmd.mode = ActuatorCommand.MODE_FORCE
        cmd.source = c.source
        cmd.sequence = self.seq
        cmd.force = c.force
        cmd.force_feedforward = c.feedforward
        cmd.force_feedback = c.feedback
        self.seq += 1
        self.counts["commands"] += 1
        self.pub.publish(cmd)

    def check_timeout(self):
        """No hop_state for hop_state_timeout: disable the motor (safe state)."""
        if self._last_state_wall is None or self._safe:
            return
        if time.monotonic() - self._last_state_wall > self.timeout:
            self._safe = True
            self.counts["safe_stops"] += 1
            cmd = ActuatorCommand(mode=ActuatorCommand.MODE_DISABLED, source=SOURCE_SAFE)
            cmd.header.stamp = self.get_clock().now().to_msg()
            self.pub.publish(cmd)
            self.get_logger().warn("hop_state stopped: motor disabled")

    def on_shutdown(self):
        """Leave the robot safe: a last disabled command."""
        try:
            cmd = ActuatorCommand(mode=ActuatorCommand.MODE_DISABLED, source=SOURCE_SAFE)
            self.pub.publish(cmd)
        except Exception:
            pass

    def publish_diagnostics(self):
        values = dict(self.counts)
        if self.ctl is not None:
            values["clearance"] = f"{self.ctl.traj.clearance:.3f}"
        level = DiagnosticStatus.WARN if self._safe or self.ctl is None else DiagnosticStatus.OK
        msg = "safe stop" if self._safe else ("playing" if self.ctl else "no trajectory")
        publish_status(self, self.pub_diag, "controller", level, msg, values)


def main(args=None):
    run_node(ControllerNode, args)


if __name__ == "__main__":
    main()

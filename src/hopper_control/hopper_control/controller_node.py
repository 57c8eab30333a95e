"""Playback/PD controller node: the optimal force against the time since the detected
touchdown, the same node for the simulator and the hardware bridge.

Subscribes: hop_state (hopper_msgs/HopState, best effort), hop_events (hopper_msgs/HopEvent,
  reliable: the apex switches a pending target), robot_parameters (transient local). In a
  control chain (the loop host) hop_state and hop_events are not subscribed: the robot
  interface's loop calls the core each period and this node publishes what it answered.
Publishes:  actuator/command (hopper_msgs/ActuatorCommand, qos_stream; stamped with the
  hop_state it answers), regulator (hopper_msgs/ApexRegulation, reliable: what the apex
  regulator did at each apex), /diagnostics.
Parameters: trajectory_dir (files <model>_<clearance>.npz made by ``optimize``; the node
  never optimizes), clearance [m] (the target: settable at run time, switches at the next apex
  if its file exists; a trajectory loaded by the service sets it to the file's), kp [N/m],
  kd [N s/m] (PD on y, settable), apex_regulation (settable: the stance force scaled at each
  apex to hold the apex at the target), apex_gain, apex_integral_gain (settable), scale_min,
  scale_max (the scale's bounds), lock_pulse_force [N],
  lock_pulse_duration [s], hop_state_timeout [s] (no hop_state for longer: motor disabled),
  control_period [s], mode (playback | zero: zero current, for drop tests).
Services:   ~/load_trajectory (hopper_msgs/LoadTrajectory): play another file from the next apex;
  a file made for the set on identified_parameters (the re-planner's: the robot's stiffnesses
  and dampings identified from its hops, everything else the robot's) is accepted too.

New robot_parameters (a reset with another parameter file) drop what was playing: the
trajectory of the target clearance is loaded for the new robot, and if there is none (or it
was made for another robot) the motor is disabled, every sample is answered with zero force,
and the diagnostics say ERROR with the reason until a trajectory for this robot is loaded.
"""

from __future__ import annotations

import time
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from hopper_description.actuator import ActuatorLimits
from hopper_description.model import Domain
from hopper_description.parameters import HopperParams, same_robot
from hopper_msgs.msg import ActuatorCommand, ApexRegulation, HopEvent, HopperParameters, HopState
from hopper_msgs.srv import LoadTrajectory
from hopper_ros.node_util import (
    declare,
    publish_status,
    qos_latched,
    qos_loop,
    qos_reliable,
    qos_stream,
    refuse,
    run_node,
    steady_timer,
    subscribed,
)
from hopper_ros.ros_conversions import params_from_msg

from .controller import DISABLED, SAFE_STOP, ControllerConfig, PlaybackController
from .ros_conversions import command_msg, regulation_msg
from .trajectory_file import default_trajectory_dir, load_trajectory, trajectory_path

STANCE_DOMAINS = {int(d) for d in Domain if d.stance}


class ControllerNode(Node):
    def __init__(self, chained: bool = False, **overrides):
        super().__init__(
            "hopper_controller",
            parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()],
        )
        self.dir = declare(
            self,
            "trajectory_dir",
            "",
            "trajectory files (a relative path is taken from the working directory; '': "
            "$ROS_HOME/hopper/trajectories)",
        )
        self.dir = str(Path(self.dir or default_trajectory_dir()).expanduser().resolve())
        self.clearance = declare(
            self, "clearance", 0.3, "target foot clearance [m]", (0.05, 0.6), read_only=False
        )
        self.cfg = self._declare_config()
        self.params: HopperParams | None = None
        self.ctl: PlaybackController | None = None
        self.refusal = ""  # why nothing plays for the robot of robot_parameters
        self._syncing = False  # the node sets its own clearance parameter (no reload)
        self.seq = 0
        self._last_stamp = None  # of the newest sample answered
        self.counts = {"commands": 0, "safe_stops": 0, "switches": 0}
        latched = qos_latched()
        self.create_subscription(HopperParameters, "robot_parameters", self.on_params, latched)
        # The robot's stiffnesses and dampings identified from its hops (the re-planner's): a
        # trajectory made for them may be loaded (hopper_planning.identification.FITTED).
        self.identified: HopperParams | None = None
        self.create_subscription(
            HopperParameters, "identified_parameters", self.on_identified, latched
        )
        if not chained:  # chained: the robot interface's loop calls the core directly
            self.create_subscription(
                HopState,
                "hop_state",
                self.on_state,
                qos_loop(self.get_parameter("use_sim_time").value),
            )
            self.create_subscription(HopEvent, "hop_events", self.on_event, qos_reliable())
        self.pub = self.create_publisher(ActuatorCommand, "actuator/command", qos_stream())
        self.pub_reg = self.create_publisher(ApexRegulation, "regulator", qos_reliable())
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.create_service(LoadTrajectory, "~/load_trajectory", self.on_load_trajectory)
        if not chained:  # chained: the robot interface's watchdogs cover a loop that stops
            steady_timer(self, 0.01, self.check_timeout)  # whatever the node's time is
        self.create_timer(1.0, self.publish_diagnostics)

    def _declare_config(self) -> ControllerConfig:
        """The controller core's configuration from the node's parameters (declared with the
        core's defaults)."""
        base = ControllerConfig()
        return ControllerConfig(
            apex_regulation=declare(
                self,
                "apex_regulation",
                base.apex_regulation,
                "scale each stance's force to hold the apex at the target (false: the paper's "
                "pure playback)",
                read_only=False,
            ),
            apex_gain=declare(
                self,
                "apex_gain",
                base.apex_gain,
                "apex regulator: fraction of the apex error corrected per hop",
                (0.0, 2.0),
                read_only=False,
            ),
            apex_integral_gain=declare(
                self,
                "apex_integral_gain",
                base.apex_integral_gain,
                "apex regulator: fraction of the apex error integrated per hop",
                (0.0, 2.0),
                read_only=False,
            ),
            scale_min=declare(
                self,
                "scale_min",
                base.scale_min,
                "smallest scale of the stance force",
                (0.1, 1.0),
            ),
            scale_max=declare(
                self,
                "scale_max",
                base.scale_max,
                "largest scale of the stance force (the motor's peak force bounds it too)",
                (1.0, 10.0),
            ),
            kp=declare(
                self, "kp", base.kp, "PD on y: stiffness [N/m]", (0.0, 1e5), read_only=False
            ),
            kd=declare(
                self, "kd", base.kd, "PD on y: damping [N s/m]", (0.0, 1e4), read_only=False
            ),
            lock_pulse_force=declare(
                self, "lock_pulse_force", base.lock_pulse_force, "lock pulse [N]", (0.0, 450.0)
            ),
            lock_pulse_duration=declare(
                self, "lock_pulse_duration", base.lock_pulse_duration, "lock pulse [s]", (0.0, 0.1)
            ),
            state_timeout=declare(
                self, "hop_state_timeout", base.state_timeout, "safe stop after [s]", (1e-3, 5.0)
            ),
            period=declare(self, "control_period", base.period, "control period [s]", (1e-4, 0.02)),
            actuation_delay=declare(
                self,
                "actuation_delay",
                base.actuation_delay,
                "sample to the start of the period the command acts in [s] (0: lockstep)",
                (0.0, 0.05),
            ),
            zero_current=declare(
                self,
                "mode",
                "playback",
                "playback | zero (zero current: drop tests)",
                ["playback", "zero"],
            )
            == "zero",
        )

    def load(self, clearance: float):
        """The trajectory file of a clearance for the robot's parameters (raises if missing)."""
        path = trajectory_path(self.dir, self.params.model, clearance)
        return load_trajectory(path, self.params)

    def on_params(self, msg):
        """A robot's parameters: what plays is checked against them anew. An unchanged set
        keeps its controller; for a new one the target's trajectory is loaded, and without
        one nothing plays (the motor disabled, ERROR on diagnostics)."""
        params = params_from_msg(msg)
        if self.ctl is not None and self.params is not None and params == self.params:
            return
        self.params = params
        limits = ActuatorLimits(self.params, thermal=False)
        try:
            tf = None if self.cfg.zero_current else self.load(self.clearance)
        except Exception as e:
            self.ctl = None  # the old trajectory was for another robot: never played on this
            self.refusal = f"no trajectory for this robot at {self.clearance} m: {e}"
            self.get_logger().error(
                f"{self.refusal}; motor disabled (make it with `optimize`, hopper_planning, "
                "or load one with ~/load_trajectory)"
            )
            return
        self.ctl = PlaybackController(tf, limits, self.cfg)
        self.refusal = ""
        self.get_logger().info("zero current" if tf is None else f"playing {tf.clearance} m")

    def on_identified(self, msg):
        self.identified = params_from_msg(msg)
        self.get_logger().info(f"identified parameters {self.identified.hash} received")

    def load_checked(self, path: str):
        """A trajectory file for the robot's parameters, or for its identified set when that
        differs from them in nothing but the identified stiffnesses and dampings."""
        try:
            return load_trajectory(path, self.params)
        except Exception as first:
            ident = self.identified
            if ident is None or not same_robot(self.params, ident):
                raise
            try:
                tf = load_trajectory(path, ident)
            except Exception:
                raise first from None
            self.get_logger().info(f"{path}: made for the identified set {ident.hash}")
            return tf

    def on_set_parameters(self, params):
        for p in params:
            if p.name == "clearance" and not self._syncing:
                if self.ctl is None or self.ctl.traj is None:
                    return refuse(f"no trajectory playing ({self.refusal or 'no robot yet'})")
                try:
                    self.ctl.switch_at_next_apex(self.load(p.value))
                except Exception as e:
                    return refuse(f"clearance {p.value} m: {e}")
                self.clearance = float(p.value)
                self.get_logger().info(f"target {p.value} m from the next apex")
            elif p.name == "clearance":
                self.clearance = float(p.value)
            elif p.name in ("kp", "kd", "apex_gain", "apex_integral_gain"):
                setattr(self.cfg, p.name, float(p.value))
            elif p.name == "apex_regulation":
                self.cfg.apex_regulation = bool(p.value)
        return SetParametersResult(successful=True)

    def _set_clearance(self, clearance: float):
        """The clearance parameter follows a trajectory loaded by path (the service)."""
        self._syncing = True
        try:
            r = self.set_parameters([Parameter("clearance", value=float(clearance))])[0]
            if not r.successful:  # outside the parameter's range: the file plays regardless
                self.get_logger().warn(f"clearance parameter not set to {clearance}: {r.reason}")
        finally:
            self._syncing = False

    def on_load_trajectory(self, req, resp):
        """Load a trajectory file (checked against robot_parameters); it plays from the next
        apex (at once if nothing plays), and the clearance parameter becomes the file's."""
        if self.params is None:
            resp.success, resp.message = False, "no robot_parameters yet"
            return resp
        try:
            tf = self.load_checked(req.path)
        except Exception as e:
            resp.success, resp.message = False, str(e)
            return resp
        if self.ctl is None:  # nothing was playing: play it now
            self.ctl = PlaybackController(tf, ActuatorLimits(self.params, thermal=False), self.cfg)
            self.refusal = ""
            self.get_logger().info(f"playing {tf.clearance} m ({req.path})")
        else:
            self.ctl.switch_at_next_apex(tf)
        self._set_clearance(tf.clearance)
        resp.success, resp.message = True, f"{req.path} plays from the next apex"
        resp.model, resp.clearance, resp.cost = tf.model, tf.clearance, tf.cost
        return resp

    def on_event(self, msg: HopEvent):
        if msg.event == HopEvent.APEX and self.ctl is not None:
            before = self.ctl.traj
            self.ctl.on_apex(msg.state.foot_height)
            self.counts["switches"] += int(self.ctl.traj is not before)
            self.publish_regulation(msg.header.stamp, msg.hop_index)

    def publish_regulation(self, stamp, hop_index: int):
        """regulator: what the apex regulator did at the apex just taken."""
        r = self.ctl.last_regulation if self.ctl is not None else None
        if r is not None:
            self.pub_reg.publish(regulation_msg(r, stamp, hop_index))

    def on_state(self, msg: HopState):
        if self.ctl is None:
            if self.refusal:  # nothing for this robot: every sample answered, motor disabled
                self.publish_command(DISABLED, msg.header.stamp)
            return
        c = self.ctl.command(
            msg.time_since_touchdown,
            msg.q[1],
            msg.qd[1],
            time.monotonic(),
            msg.time_to_touchdown,
            stance=msg.domain in STANCE_DOMAINS,
        )
        self.publish_command(c, msg.header.stamp)

    def publish_command(self, c, stamp):
        """actuator/command of a command, stamped with the sample it answers, when anyone takes
        it (chained, the robot interface has applied it already)."""
        if subscribed(self.pub):
            self.pub.publish(command_msg(c, stamp, self.seq))
        self._last_stamp = stamp
        self.seq += 1
        self.counts["commands"] += 1

    def check_timeout(self):
        """No hop_state for hop_state_timeout: disable the motor (safe state)."""
        if self.ctl is not None and self.ctl.check_timeout(time.monotonic()):
            self.counts["safe_stops"] += 1
            self.pub.publish(command_msg(SAFE_STOP, self.get_clock().now().to_msg(), self.seq))
            self.get_logger().warn("hop_state stopped: motor disabled")

    def leave_safe(self):
        """Leave the robot safe: a last disabled command, stamped with the newest sample
        answered (the node's clock in simulated time ticks with /clock, coarser than the
        samples)."""
        stamp = self._last_stamp
        if stamp is None:
            stamp = self.get_clock().now().to_msg()
        self.pub.publish(command_msg(SAFE_STOP, stamp, self.seq))

    def publish_diagnostics(self):
        values = dict(self.counts)
        ctl = self.ctl
        values["target_clearance"] = f"{self.clearance:.3f}"
        if ctl is not None and ctl.traj is not None:
            values["clearance"] = f"{ctl.traj.clearance:.3f}"
            values["stance_force_scale"] = (
                "off" if not self.cfg.apex_regulation
                else f"{ctl.scale:.4f}" if ctl.regulable
                else "off (the hop leaves no stroke to regulate with)"
            )  # fmt: skip
        stopped = ctl is not None and ctl.stopped
        if self.refusal:
            level, msg = DiagnosticStatus.ERROR, f"motor disabled: {self.refusal}"
        elif stopped or ctl is None:
            level, msg = DiagnosticStatus.WARN, "safe stop" if stopped else "no trajectory"
        else:
            level, msg = DiagnosticStatus.OK, "playing"
        publish_status(self, self.pub_diag, "controller", level, msg, values)


def main(args=None):
    run_node(ControllerNode, args)


if __name__ == "__main__":
    main()

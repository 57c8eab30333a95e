"""Re-planner node: the robot's stiffnesses and dampings identified from the hops it is
making, its optimal hop re-planned for them, and the controller switched to it at an apex
(the planner's own process: CasADi never enters the control loop).

Subscribes: joint_states (sensor_msgs/JointState, best effort: the samples and the force that
  acted), hop_events (hopper_msgs/HopEvent, reliable: the apexes cut the hops),
  robot_parameters (transient local: the model the controllers believe).
Publishes:  identified_parameters (hopper_msgs/HopperParameters, transient local: the robot's
  parameters with the identified values), /diagnostics (the values with their 95 %
  half-widths; WARN with the reason when a fit is refused).
Calls:      hopper_controller/load_trajectory (the re-planned hop plays from the next apex).
Parameters: clearance [m] (the hop to re-plan), fit_hops (hops in the fit), skip_hops (left
  out at the start), max_relative_ci (a value whose 95 % half-width exceeds this share of it
  is not identified: the fit is refused, nothing switches), position_noise [m],
  velocity_noise [m/s] (the sensors' standard deviations, z_b, y, delta), trajectory_dir.

The fit (:mod:`hopper_planning.replan`): the samples between two hop events, a few periods
clear of each, are windows of one domain; the exact simulator with the recorded force, from
each window's own start state, is fitted to the measured positions and velocities.
"""

from __future__ import annotations

import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from hopper_control.trajectory_file import default_trajectory_dir
from hopper_msgs.msg import HopEvent, HopperParameters
from hopper_msgs.srv import LoadTrajectory
from hopper_planning.replan import HopCollector, replan
from hopper_ros.node_util import (
    declare,
    publish_status,
    qos_best_effort,
    qos_latched,
    qos_reliable,
    run_node,
    stamp_to_float,
)
from hopper_ros.ros_conversions import (
    EVENT_CODES,
    joint_state_sample,
    params_from_msg,
    params_to_msg,
)
from hopper_sim.sensors import SensorConfig

# hop events that change the domain, and the apex (cuts the flight, counts the hops)
EVENT_NAMES = {code: kind for kind, code in EVENT_CODES.items() if kind != "perturbation"}


class ReplannerNode(Node):
    def __init__(self, **overrides):
        super().__init__(
            "hopper_replanner",
            parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()],
        )
        sc = SensorConfig()
        self.clearance = declare(self, "clearance", 0.3, "hop to re-plan [m]", (0.05, 0.6))
        hops = declare(self, "fit_hops", 5, "hops in the fit", (1, 200))
        skip = declare(self, "skip_hops", 2, "hops left out at the start", (0, 1000))
        self.max_ci = declare(
            self, "max_relative_ci", 0.1, "refuse a value known worse than this share", (0.0, 1.0)
        )
        self.noise = (
            tuple(declare(self, "position_noise", list(sc.pos_noise), "sensor std [m]")),
            tuple(declare(self, "velocity_noise", list(sc.vel_noise), "sensor std [m/s]")),
        )
        period = declare(self, "control_period", 1e-3, "control period [s]", (1e-4, 0.02))
        self.dir = declare(self, "trajectory_dir", "", "where re-planned hops go ('': default)")
        self.dir = self.dir or str(default_trajectory_dir())
        self.collector = HopCollector(hops=hops, skip=skip, period=period)
        self.params = None
        self.state = "collecting hops"
        self.level = DiagnosticStatus.OK
        self.values: dict = {}
        self._worker: threading.Thread | None = None
        self.create_subscription(
            HopperParameters, "robot_parameters", self.on_params, qos_latched()
        )
        self.create_subscription(JointState, "joint_states", self.on_joints, qos_best_effort(2000))
        self.create_subscription(HopEvent, "hop_events", self.on_event, qos_reliable())
        self.pub_ident = self.create_publisher(
            HopperParameters, "identified_parameters", qos_latched()
        )
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.load = self.create_client(LoadTrajectory, "hopper_controller/load_trajectory")
        self.create_timer(1.0, self.publish_diagnostics)

    def on_params(self, msg):
        self.params = params_from_msg(msg)

    def on_joints(self, msg: JointState):
        pos, vel, u = joint_state_sample(msg)
        self.collector.on_sample(stamp_to_float(msg.header.stamp), pos, vel, u)

    def on_event(self, msg: HopEvent):
        kind = EVENT_NAMES.get(msg.event)
        if kind is None:
            return
        self.collector.on_event(kind, stamp_to_float(msg.header.stamp))
        if self.collector.done and self._worker is None and self.params is not None:
            c = self.collector
            self.state = f"fitting {len(c.windows)} windows of {c.hops} hops"
            self._worker = threading.Thread(target=self.fit, daemon=True, name="replan")
            self._worker.start()

    def fit(self):
        """Identify, re-plan, switch (off the executor: the fit takes seconds)."""
        try:
            fit, path = replan(
                self.params, self.collector.windows, self.clearance, self.dir, self.noise,
                self.max_ci,
            )  # fmt: skip
        except Exception as e:  # a failed solve leaves the robot on its hop
            self.state, self.level = f"re-planning failed: {type(e).__name__}: {e}", 1
            self.get_logger().error(self.state)
            return
        self.values = {n: f"{fit.values[n]:.6g} ± {fit.ci95[n]:.2g}" for n in fit.values} | {
            "residual_over_noise": f"{fit.rms_whitened:.2f}"
        }
        text = ", ".join(f"{n} {v}" for n, v in self.values.items())
        if path is None:
            self.state, self.level = f"fit refused: {fit.reason}", DiagnosticStatus.WARN
            self.get_logger().warn(f"{self.state} ({text})")
            return
        self.get_logger().info(f"identified from {self.collector.hops} hops: {text}")
        self.pub_ident.publish(params_to_msg(fit.params))
        req = LoadTrajectory.Request()
        req.path = str(path)
        if not self.load.wait_for_service(timeout_sec=10.0):
            self.state, self.level = "controller's load_trajectory not found", 1
            return
        for attempt in range(3):  # the controller may not have the identified set yet
            done = threading.Event()
            fut = self.load.call_async(req)
            fut.add_done_callback(lambda _f, d=done: d.set())
            ok = done.wait(30.0) and fut.result().success
            if ok:
                break
            msg = fut.result().message if fut.done() else "no answer"
            if attempt < 2:
                time.sleep(2.0)
        if not ok:
            self.state, self.level = f"the controller refused the hop: {msg}", 1
            self.get_logger().warn(self.state)
            return
        self.state = f"playing the hop re-planned for the identified robot ({path.name})"
        self.get_logger().info(self.state)

    def publish_diagnostics(self):
        c = self.collector
        values = {"hops": c.hops, "windows": len(c.windows), "dropped": c.dropped}
        publish_status(
            self, self.pub_diag, "re-planner", self.level, self.state, {**values, **self.values}
        )


def main(args=None):
    run_node(ReplannerNode, args)


if __name__ == "__main__":
    main()

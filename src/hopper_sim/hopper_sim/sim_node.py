"""Simulator node: the exact hybrid simulator behind the hopper topic contract.

Publishes (relative names):
  joint_states      sensor_msgs/JointState  body_height, mover_deflection, spring_deflection;
                    position [m], velocity [m/s] (NaN where the sensor set measures nothing),
                    effort [N] (the motor force applied on the mover joint).
                    qos_stream (offered reliable, keep-last 1000).
  ground_truth      hopper_msgs/HopState    true state and domain. qos_stream.
  robot_parameters  hopper_msgs/HopperParameters  reliable, transient local.
  /clock            rosgraph_msgs/Clock     lockstep mode only.
  /diagnostics      diagnostic_msgs/DiagnosticArray  command counters, mode, sim time.
Subscribes:
  actuator/command  hopper_msgs/ActuatorCommand   best effort.
Services:
  reset             hopper_msgs/ResetSimulation   back to an apex at rest.
  perturb           hopper_msgs/Perturb           add a state perturbation at the next apex.
Parameters (read-only after start unless noted): model, parameter_file, mode (lockstep |
realtime), control_period [s], initial_clearance [m], sensor_set (full | no_spring |
positions), noise_scale, quantize, seed, watchdog_timeout [s] (realtime), resend_timeout [s]
(lockstep: republish the state if no command came), perturb_every (apexes, 0 = never),
perturb_size [m].

Lockstep: the node advances one control period only when the command stamped with the current
state's time has arrived; commands that are NaN or infinite are rejected (zero force), commands
beyond f_peak are clamped; both are counted and reported on diagnostics.
"""

from __future__ import annotations

import math
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from hopper_description.model import Domain, HopperModel
from hopper_description.parameters import ParameterError, default_params, load_params
from hopper_msgs.msg import ActuatorCommand, HopState
from hopper_msgs.srv import Perturb, ResetSimulation
from hopper_ros.node_util import (
    declare,
    qos_best_effort,
    qos_latched,
    qos_stream,
    run_node,
    time_msg,
)
from hopper_ros.ros_conversions import params_to_msg
from hopper_sim.hybrid import HybridSimulator, apex_state
from hopper_sim.sensors import SENSOR_SETS, SensorConfig, SensorModel

JOINTS = ["body_height", "mover_deflection", "spring_deflection"]


class SimulatorNode(Node):
    def __init__(self, **overrides):
        super().__init__(
            "hopper_sim", parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()]
        )
        self.p_model = declare(
            self, "model", "double", "shipped parameter set", ["double", "single"]
        )
        self.p_file = declare(self, "parameter_file", "", "YAML parameter file (overrides model)")
        self.mode = declare(
            self, "mode", "lockstep", "lockstep | realtime", ["lockstep", "realtime"]
        )
        self.period = declare(self, "control_period", 1e-3, "control period [s]", (1e-4, 0.02))
        self.clearance = declare(self, "initial_clearance", 0.3, "initial apex [m]", (0.0, 1.0))
        sset = declare(self, "sensor_set", "full", "measured coordinates", sorted(SENSOR_SETS))
        noise = declare(self, "noise_scale", 1.0, "sensor noise multiplier", (0.0, 100.0))
        quant = declare(self, "quantize", True, "quantize positions to encoder counts")
        seed = declare(self, "seed", 0, "noise seed", (0, 2**31 - 1))
        self.watchdog = declare(self, "watchdog_timeout", 0.02, "zero force after [s]", (1e-3, 1.0))
        self.resend = declare(self, "resend_timeout", 0.05, "lockstep resend [s]", (1e-3, 10.0))
        self.perturb_every = declare(self, "perturb_every", 0, "perturb every n apexes", (0, 1000))
        self.perturb_size = declare(self, "perturb_size", 0.005, "apex height kick [m]", (0.0, 0.1))
        # Lockstep starts once this many subscribers listen on joint_states and ground_truth
        # (a recorder started first then keeps the very first sample).
        self.min_js = declare(self, "min_subscribers", 1, "joint_states listeners", (0, 100))
        self.min_gt = declare(self, "min_truth_subscribers", 0, "ground_truth listeners", (0, 100))
        self._started = False
        self._ready_since = None
        self._last_msgs = None  # (clock, joint_states, ground_truth) of the newest sample
        try:
            self.params = load_params(self.p_file) if self.p_file else default_params(self.p_model)
        except ParameterError as e:
            self.get_logger().fatal(str(e))
            raise
        self.model = HopperModel(self.params)
        cfg = SensorConfig(sensor_set=sset, quantize=quant, seed=seed)
        cfg.pos_noise = tuple(noise * v for v in cfg.pos_noise)
        cfg.vel_noise = tuple(noise * v for v in cfg.vel_noise)
        self.sensors = SensorModel(self.params, cfg)
        self.sim = HybridSimulator(self.model, apex_state(self.model, self.clearance))
        self.counters = {
            "commands": 0,
            "rejected_nonfinite": 0,
            "clamped": 0,
            "stale": 0,
            "watchdog_zeroed": 0,
            "resent": 0,
            "disabled": 0,
            "safe_commands": 0,
        }
        self.force = 0.0
        self.k = 0
        self._pending_perturb = None
        self._apexes = 0
        latched = qos_latched()
        self.pub_js = self.create_publisher(JointState, "joint_states", qos_stream())
        self.pub_gt = self.create_publisher(HopState, "ground_truth", qos_stream())
        self.pub_par = self.create_publisher(
            type(params_to_msg(self.params)), "robot_parameters", latched
        )
        self.pub_clock = (
            self.create_publisher(Clock, "/clock", 10) if self.mode == "lockstep" else None
        )
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(
            ActuatorCommand, "actuator/command", self.on_command, qos_best_effort()
        )
        self.create_service(ResetSimulation, "reset", self.on_reset)
        self.create_service(Perturb, "perturb", self.on_perturb)
        self.pub_par.publish(params_to_msg(self.params))
        self._last_cmd_wall = time.monotonic()
        self._last_pub_wall = time.monotonic()
        self.create_timer(1.0, self.publish_diagnostics)
        if self.mode == "lockstep":
            self.create_timer(self.resend, self.on_resend)
        else:
            self.create_timer(self.period, self.on_realtime_tick)
            self._started = True
        self.get_logger().info(
            f"{self.params.model}-spring simulator, {self.mode}, "
            f"{1 / self.period:.0f} Hz, apex {self.clearance} m"
        )

    # -- commands -----------------------------------------------------------------------------
    def validate(self, msg: ActuatorCommand) -> float:
        """The force that reaches the physics: never NaN/inf, never beyond f_peak."""
        self.counters["commands"] += 1
        if msg.mode != ActuatorCommand.MODE_FORCE:
            self.counters["disabled"] += 1
            return 0.0
        f = msg.force
        if not math.isfinite(f):
            self.counters["rejected_nonfinite"] += 1
            return 0.0
        lim = self.params.f_peak
        if abs(f) > lim:
            self.counters["clamped"] += 1
            return math.copysign(lim, f)
        return float(f)

    def on_command(self, msg: ActuatorCommand):
        if not self._started:
            return
        if self.mode == "lockstep":
            if msg.source == ActuatorCommand.SOURCE_SAFE:
                # A controller's own safe stop (its wall-clock timeout under load) is not the
                # answer to this period: hold zero force, step on the next real answer.
                self.force = 0.0
                self.counters["safe_commands"] += 1
                return
            t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            if abs(t - self.sim_time()) > 0.25 * self.period:
                self.counters["stale"] += 1
                return
            self.force = self.validate(msg)
            self.step()
        else:
            self.force = self.validate(msg)
            self._last_cmd_wall = time.monotonic()

    def on_resend(self):
        if not self._started:
            n_js = self.pub_js.get_subscription_count()
            if n_js >= self.min_js and self.pub_gt.get_subscription_count() >= self.min_gt:
                # Matched on our side is not yet ready on theirs: give discovery 0.3 s more.
                if self._ready_since is None:
                    self._ready_since = time.monotonic()
                elif time.monotonic() - self._ready_since > 0.3:
                    self._started = True
                    self.publish_state()
            return
        if time.monotonic() - self._last_pub_wall > self.resend and self._last_msgs:
            # The very same messages again: a fresh noise draw would change the run.
            self.counters["resent"] += 1
            for pub, m in zip(
                (self.pub_clock, self.pub_js, self.pub_gt), self._last_msgs, strict=True
            ):
                if pub is not None:
                    pub.publish(m)
            self._last_pub_wall = time.monotonic()

    def on_realtime_tick(self):
        if time.monotonic() - self._last_cmd_wall > self.watchdog:
            if self.force != 0.0:
                self.counters["watchdog_zeroed"] += 1
            self.force = 0.0
        self.step()

    # -- physics ------------------------------------------------------------------------------
    def sim_time(self) -> float:
        return self.k * self.period

    def step(self):
        n_apex = len(
            [e for e in self.sim.advance(self.force, self.period, record=False) if e.kind == "apex"]
        )
        self.k += 1
        if n_apex:
            self.on_apex(n_apex)
        self.publish_state()

    def on_apex(self, n):
        self._apexes += n
        kick = None
        if self._pending_perturb is not None:
            kick, self._pending_perturb = self._pending_perturb, None
        elif self.perturb_every and self._apexes % self.perturb_every == 0:
            sign = 1.0 if (self._apexes // self.perturb_every) % 2 else -1.0
            kick = (np.array([sign * self.perturb_size, 0.0, 0.0]), np.zeros(3))
        if kick is not None:
            x = self.sim.x
            x[:3] += kick[0]
            x[3:] += kick[1]
            x[1] = min(max(x[1], 0.0), self.params.y_stroke)
            self.sim.reset(x, None, self.sim.t)

    def publish_state(self):
        t = self.sim_time()
        stamp = time_msg(t)
        c = None
        if self.pub_clock is not None:
            c = Clock()
            c.clock = stamp
            self.pub_clock.publish(c)
        x = self.sim.x
        pos, vel = self.sensors.measure(x)
        js = JointState()
        js.header.stamp = stamp
        js.name = JOINTS
        js.position = pos.tolist()
        js.velocity = vel.tolist()
        js.effort = [0.0, self.force, 0.0]
        self.pub_js.publish(js)
        gt = self.truth_msg(stamp, x)
        self.pub_gt.publish(gt)
        self._last_msgs = (c, js, gt)
        self._last_pub_wall = time.monotonic()

    def truth_msg(self, stamp, x) -> HopState:
        m, d = self.model, self.sim.domain
        f = m.contact_forces(x[:3], x[3:], self.force, d)
        s = HopState()
        s.header.stamp = stamp
        s.header.frame_id = "world"
        s.domain = int(d)
        s.domain_confidence = 1.0
        s.hop_index = self.sim.hops
        td = self.sim.t_touchdown
        s.time_since_touchdown = self.sim.t - td if td is not None else math.nan
        s.q = x[:3].tolist()
        s.qd = x[3:].tolist()
        s.foot_height = max(0.0, m.foot_height(x[:3]))
        s.ground_force = float(f["ground"])
        s.hardstop_force = float(f["stop"] - f["bottom"])
        s.energy = m.energy(x[:3], x[3:]).total
        s.actuator_force = self.force
        return s

    # -- services -----------------------------------------------------------------------------
    def on_reset(self, req, resp):
        try:
            if req.parameter_file:
                self.params = load_params(req.parameter_file)
                self.model = HopperModel(self.params)
                self.pub_par.publish(params_to_msg(self.params))
            h = self.clearance if math.isnan(req.apex_clearance) else req.apex_clearance
            if not 0.0 <= h <= 1.0:
                raise ParameterError(f"apex_clearance {h} m outside [0, 1] m")
            self.sim = HybridSimulator(self.model, apex_state(self.model, h))
            self.k = 0
            self.force = 0.0
            resp.success, resp.message = True, f"reset to a {h:.3f} m apex"
            if self._started:
                self.publish_state()
        except ParameterError as e:
            resp.success, resp.message = False, str(e)
        return resp

    def on_perturb(self, req, resp):
        dq, dqd = np.array(req.dq, float), np.array(req.dqd, float)
        if not (np.all(np.isfinite(dq)) and np.all(np.isfinite(dqd))) or np.abs(dq).max() > 0.1:
            resp.success, resp.message = False, "dq must be finite and within 0.1 m"
            return resp
        self._pending_perturb = (dq, dqd)
        resp.success, resp.message = True, "perturbation applied at the next apex"
        return resp

    def publish_diagnostics(self):
        st = DiagnosticStatus()
        st.name = f"{self.get_name()}: simulator"
        st.hardware_id = f"hopper_sim_{self.params.model}"
        bad = self.counters["rejected_nonfinite"] + self.counters["clamped"]
        st.level = DiagnosticStatus.WARN if bad else DiagnosticStatus.OK
        st.message = f"{bad} bad commands" if bad else "ok"
        st.values = [KeyValue(key=k, value=str(v)) for k, v in self.counters.items()]
        st.values += [
            KeyValue(key="sim_time_s", value=f"{self.sim_time():.3f}"),
            KeyValue(key="mode", value=self.mode),
            KeyValue(key="domain", value=Domain(self.sim.domain).label),
        ]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [st]
        self.pub_diag.publish(arr)


def main(args=None):
    run_node(SimulatorNode, args)


if __name__ == "__main__":
    main()

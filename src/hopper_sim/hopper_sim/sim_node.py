"""Simulator node: the exact hybrid simulator behind the hopper topic contract.

Publishes (relative names):
  joint_states      sensor_msgs/JointState  body_height, mover_deflection, spring_deflection;
                    position [m], velocity [m/s] (NaN where the sensor set measures nothing),
                    effort [N] (the motor force applied on the mover joint).
                    qos_stream (offered reliable, keep-last 1000).
  ground_truth      hopper_msgs/HopState    true state and domain. qos_stream.
  ground_truth/events  hopper_msgs/HopEvent  true touchdowns, apexes and kicks (exact times and
                    states): an evaluation needs no 1 kHz stream for them. qos_events.
  robot_parameters  hopper_msgs/HopperParameters  reliable, transient local.
  robot_description std_msgs/String        the URDF of the parameter set; reliable, transient
                    local (joint names those of joint_states).
  /clock            rosgraph_msgs/Clock     lockstep mode only, every clock_every-th sample
                    (remap it per robot: one clock per graph, see the bringup's --namespace).
  joint_states and ground_truth are built and published only while anyone subscribes.
  /diagnostics      diagnostic_msgs/DiagnosticArray  command counters, mode, sim time.
Subscribes:
  actuator/command  hopper_msgs/ActuatorCommand   best effort.
Services (under the node's name, e.g. /hopper_sim/reset):
  ~/reset           hopper_msgs/ResetSimulation   back to an apex at rest; time runs on.
  ~/perturb         hopper_msgs/Perturb           add a state perturbation at the next apex.

Time: in lockstep every stamp is simulated time, published on /clock (the other nodes run with
use_sim_time:=true); in real time (the default by hand, like the hardware bridge) every stamp
is system time: the start's system time plus the simulated time, and there is no /clock.
Parameters (read-only after start unless noted): model, parameter_file, true_parameter_file
(the robot simulated when it is not the published one), every field of the
robot's parameter table (m_body, k_s, ...: a robot YAML as --params-file), mode (lockstep |
realtime), control_period [s], initial_clearance [m], sensor_set (full | no_spring |
positions), noise_scale, quantize, seed, watchdog_timeout [s] (realtime), resend_timeout [s]
(lockstep: republish the state if no command came), clock_every (lockstep: /clock every
n-th sample, 1: each), actuation_delay_periods (the answer to sample k acts from period
k + this; in lockstep >= 1 pipelines the loop), perturb_every (apexes, 0 = never),
perturb_size [m].

The behaviour (actuator limits, lockstep, watchdog, perturbations) is
:class:`hopper_sim.sim_core.SimulatorCore`; this node converts messages and holds parameters.
"""

from __future__ import annotations

import math
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from hopper_description.model import Domain
from hopper_description.parameters import ParameterError, default_params, load_params
from hopper_description.realtime import PeriodicLoop
from hopper_description.urdf import urdf_of
from hopper_msgs.msg import ActuatorCommand, HopEvent, HopperParameters, HopState
from hopper_msgs.srv import Perturb, ResetSimulation
from hopper_ros.node_util import (
    PublishGuard,
    declare,
    declare_robot_parameters,
    loop_died,
    publish_status,
    qos_events,
    qos_latched,
    qos_loop,
    qos_stream,
    refuse_sim_time_in_real_time,
    robot_parameters,
    run_node,
    stamp_to_float,
    subscribed,
    time_msg,
)
from hopper_ros.ros_conversions import joint_state_msg, params_to_msg

from .ros_conversions import true_event_msg, truth_msg
from .sensors import SENSOR_SETS, SensorConfig
from .sim_core import SimConfig, SimulatorCore


class SimulatorNode(Node):
    def __init__(self, chain=None, **overrides):
        super().__init__(
            "hopper_sim", parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()]
        )
        cfg, model, p_file, true_file, priority, cpu = self._declare()
        params, truth = self._robots(model, p_file, true_file)
        refuse_sim_time_in_real_time(self, self.mode == "realtime")
        self.core = SimulatorCore(truth, cfg)
        # Stamps = epoch + simulated time: system time in real time, /clock time in lockstep.
        self.epoch = 0.0 if self.mode == "lockstep" else time.time()
        self.chain = chain  # a control chain answering every sample in this process, or None
        self._lock = threading.Lock()  # the core: loop thread and executor (commands, services)
        self._started = self.mode == "realtime"
        self._chain_answered = False  # real time with a chain: held until its first answer
        self._ready_since = None
        self._last_msgs = None  # (clock, joint_states, ground_truth) of the newest sample
        self._last_sample = None  # its (stamp, positions, velocities)
        self.pub_js = self.create_publisher(JointState, "joint_states", qos_stream())
        self.pub_gt = self.create_publisher(HopState, "ground_truth", qos_stream())
        self.pub_gt_events = self.create_publisher(HopEvent, "ground_truth/events", qos_events())
        self.pub_par = self.create_publisher(HopperParameters, "robot_parameters", qos_latched())
        lockstep = self.mode == "lockstep"
        self.pub_clock = self.create_publisher(Clock, "/clock", 10) if lockstep else None
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        if chain is None:
            self.create_subscription(
                ActuatorCommand, "actuator/command", self.on_command, qos_loop(lockstep)
            )
        self.create_service(ResetSimulation, "~/reset", self.on_reset)
        self.create_service(Perturb, "~/perturb", self.on_perturb)
        self.pub_urdf = self.create_publisher(String, "robot_description", qos_latched())
        self.pub_par.publish(params_to_msg(params))
        self.pub_urdf.publish(String(data=urdf_of(params)))
        self._last_cmd_wall = self._last_pub_wall = time.monotonic()
        self.create_timer(1.0, self.publish_diagnostics)
        if lockstep:
            self.create_timer(self.resend, self.on_resend)
        self.loop = None
        self.publish_guard = PublishGuard()
        if not lockstep or chain is not None:  # a loop thread: the clock, or free (lockstep)
            self.loop = PeriodicLoop(
                cfg.period,
                self.on_period,
                paced=not lockstep,
                priority=priority,
                cpu=None if cpu < 0 else cpu,
                ready=lambda: self._started,
                on_death=self.on_loop_death,
            )
            self.loop.start()
        self.get_logger().info(
            f"{params.model}-spring simulator, {self.mode}, {1 / cfg.period:.0f} Hz, "
            f"apex {cfg.clearance} m"
        )

    def _declare(self):
        """The node's parameters, with the core's defaults: ``(SimConfig, model, parameter
        file, true parameter file, rt priority, rt cpu)``; the rest on ``self``."""
        d = SimConfig()
        model = declare(self, "model", "double", "shipped parameter set", ["double", "single"])
        p_file = declare(self, "parameter_file", "", "YAML parameter file (overrides model)")
        true_file = declare(
            self,
            "true_parameter_file",
            "",
            "YAML parameter file of the robot simulated, when it differs from the one published "
            "on robot_parameters (the model the estimator and controller believe); '': the same",
        )
        self.mode = declare(
            self, "mode", "realtime", "lockstep | realtime", ["lockstep", "realtime"]
        )
        ds = d.sensors
        sensors = SensorConfig(
            sensor_set=declare(
                self, "sensor_set", ds.sensor_set, "measured coordinates", sorted(SENSOR_SETS)
            ),
            quantize=declare(self, "quantize", ds.quantize, "quantize positions to encoder counts"),
            seed=declare(self, "seed", ds.seed, "noise seed", (0, 2**31 - 1)),
        )
        noise = declare(self, "noise_scale", 1.0, "sensor noise multiplier", (0.0, 100.0))
        sensors.pos_noise = tuple(noise * v for v in sensors.pos_noise)
        sensors.vel_noise = tuple(noise * v for v in sensors.vel_noise)
        cfg = SimConfig(
            period=declare(self, "control_period", d.period, "control period [s]", (1e-4, 0.02)),
            clearance=declare(
                self, "initial_clearance", d.clearance, "initial apex [m]", (0.0, 1.0)
            ),
            watchdog_timeout=declare(
                self, "watchdog_timeout", d.watchdog_timeout, "zero force after [s]", (1e-3, 1.0)
            ),
            perturb_every=declare(
                self, "perturb_every", d.perturb_every, "perturb every n apexes", (0, 1000)
            ),
            perturb_size=declare(
                self, "perturb_size", d.perturb_size, "apex height kick [m]", (0.0, 0.1)
            ),
            actuation_delay_periods=declare(
                self,
                "actuation_delay_periods",
                d.actuation_delay_periods,
                "the answer to sample k acts from period k + this (lockstep: pipelined)",
                (0, 20),
            ),
            sensors=sensors,
        )
        priority = declare(self, "rt_priority", 0, "SCHED_FIFO priority, 0: none", (0, 99))
        cpu = declare(self, "rt_cpu", -1, "CPU of the loop thread, -1: any", (-1, 1023))
        self.resend = declare(self, "resend_timeout", 0.05, "lockstep resend [s]", (1e-3, 10.0))
        # Every node on simulated time takes each /clock message (a Python callback each):
        # its 1 s timers need far fewer than one per sample.
        self.clock_every = declare(
            self, "clock_every", 1, "lockstep: /clock every n-th sample", (1, 1000)
        )
        # Lockstep starts once this many subscribers listen on joint_states and ground_truth
        # (a recorder started first then keeps the very first sample).
        self.min_js = declare(self, "min_subscribers", 1, "joint_states listeners", (0, 100))
        self.min_gt = declare(self, "min_truth_subscribers", 0, "ground_truth listeners", (0, 100))
        return cfg, model, p_file, true_file, priority, cpu

    def _robots(self, model: str, p_file: str, true_file: str):
        """The parameters published (the model the estimator and controller believe) and the
        robot simulated; a bad file ends the node with the field named."""
        try:
            params = load_params(p_file) if p_file else default_params(model)
            params = robot_parameters(params, declare_robot_parameters(self, params))
        except ParameterError as e:
            self.get_logger().fatal(str(e))
            raise
        try:
            truth = load_params(true_file) if true_file else params
        except ParameterError as e:
            self.get_logger().fatal(f"true_parameter_file: {e}")
            raise
        return params, truth

    def on_command(self, msg: ActuatorCommand):
        if not self._started:
            return
        core = self.core
        if self.mode == "realtime":
            enabled = msg.mode == ActuatorCommand.MODE_FORCE
            with self._lock:
                core.command_for(msg.force, enabled, core.sample_index(stamp(msg) - self.epoch))
            self._last_cmd_wall = time.monotonic()
        elif msg.source == ActuatorCommand.SOURCE_SAFE:
            core.safe_stop()  # the controller's own timeout: hold zero, step on a real answer
        elif core.cfg.actuation_delay_periods:  # pipelined: every answer in flight counts
            enabled = msg.mode == ActuatorCommand.MODE_FORCE
            core.pipelined_answer(msg.force, enabled, core.sample_index(stamp(msg)))
            self.advance_pipeline()
        elif core.answers_current_sample(stamp(msg)):
            core.command(msg.force, msg.mode == ActuatorCommand.MODE_FORCE)
            self.publish_events(core.step())
            self.publish_state()

    def advance_pipeline(self):
        """Pipelined lockstep: step and publish every period whose command is known."""
        core = self.core
        while core.may_step():
            self.publish_events(core.step())
            self.publish_state()

    def on_resend(self):
        if not self._started:
            ready = (
                self.pub_js.get_subscription_count() >= self.min_js
                and self.pub_gt.get_subscription_count() >= self.min_gt
            )
            if ready:  # matched on our side is not yet ready on theirs: 0.3 s more
                if self._ready_since is None:
                    self._ready_since = time.monotonic()
                elif time.monotonic() - self._ready_since > 0.3:
                    self._started = True
                    if self.loop is None:  # a loop thread publishes its own first sample
                        self.publish_state()
                        self.core.start_pipeline()
                        self.advance_pipeline()
            return
        if (
            self.loop is None
            and time.monotonic() - self._last_pub_wall > self.resend
            and (self._last_msgs)
        ):
            # The very same messages again: a fresh noise draw would change the run. A stream
            # nobody took at the sample (its subscriber not yet matched) is built now.
            self.core.counters["resent"] += 1
            clock, js, gt = self._last_msgs
            if js is None or gt is None:
                _, js_now, gt_now = self.sample_msgs(*self._last_sample)
                js = js_now if js is None else js
                gt = gt_now if gt is None else gt
                self._last_msgs = clock, js, gt
            pubs = (self.pub_clock, self.pub_js, self.pub_gt)
            for pub, m in zip(pubs, self._last_msgs, strict=True):
                if m is not None:
                    pub.publish(m)
            self._last_pub_wall = time.monotonic()

    def on_period(self):
        """One period of the loop thread: sample k measured, the chain's answer (or the command
        scheduled for period k) applied, then the period's topics (introspection: a sample the
        middleware refuses is counted, the loop goes on), physics over the period."""
        core, guard = self.core, self.publish_guard
        with self._lock:
            stamp_msg, pos, vel = self.sample()
            msgs = self.sample_msgs(stamp_msg, pos, vel)  # the state before this answer
            if self.chain is None:
                self.publish_sample(msgs, guard)
                core.watchdog(time.monotonic() - self._last_cmd_wall)
            else:
                cmd = self.chain(stamp_msg, core.t, pos, vel, core.force)
                if cmd is None:
                    # The chain has no parameters or trajectory yet: the robot is held at its
                    # starting apex (as a user holds it) instead of falling uncontrolled.
                    core.command(0.0, enabled=False)
                    self.publish_sample(msgs, guard)
                    if not self._chain_answered:
                        core.hold()  # the next sample is a new one, at the same state
                        return
                else:
                    self._chain_answered = True
                    core.command_for(cmd.force, cmd.enabled, core.k)
                    self.publish_sample(msgs, guard)
                guard.call(self.chain.publish)
            events = core.step()
            if events:
                guard.call(lambda: self.publish_events(events))

    def on_loop_death(self, death):
        """The loop thread died: zero force, ERROR at once, the process ends (node_util)."""

        def safe_stop():
            with self._lock:
                self.core.safe_stop()

        loop_died(self, death, safe_stop, self.pub_diag, "simulator")

    def publish_events(self, events):
        for e in events:
            if e.kind in ("touchdown", "apex", "perturbation"):
                self.pub_gt_events.publish(true_event_msg(e, self.core.model, self.epoch))

    def sample(self):
        """The sample of this period: (stamp, positions [m], velocities [m/s])."""
        pos, vel = self.core.measure()
        return time_msg(self.epoch + self.core.t), pos, vel

    def sample_msgs(self, stamp_msg, pos, vel) -> tuple:
        """The sample's (/clock, joint_states, ground_truth) messages; None for a stream
        nobody takes (the chain's host with no recorder, ground truth nobody compares)."""
        core = self.core
        self._last_sample = stamp_msg, pos, vel
        clock = None
        if self.pub_clock is not None and core.k % self.clock_every == 0:
            clock = Clock(clock=stamp_msg)
        js = gt = None
        if subscribed(self.pub_js):
            js = joint_state_msg(stamp_msg, pos, vel, core.force)
        if subscribed(self.pub_gt):
            gt = truth_msg(core.truth(), stamp_msg)
        return clock, js, gt

    def publish_sample(self, msgs, guard=None):
        """/clock (lockstep), joint_states and ground_truth of one sample; with ``guard`` (the
        loop thread) a refusal is counted, not raised."""
        for pub, m in zip((self.pub_clock, self.pub_js, self.pub_gt), msgs, strict=True):
            if m is None:
                continue
            if guard is None:
                pub.publish(m)
            else:
                guard.publish(pub, m)
        self._last_msgs = msgs if self.pub_clock is not None else None
        self._last_pub_wall = time.monotonic()

    def publish_state(self):
        stamp_msg, pos, vel = self.sample()
        self.publish_sample(self.sample_msgs(stamp_msg, pos, vel))
        return stamp_msg, pos, vel

    @property
    def measured_subset(self) -> tuple:
        """(positions, velocities) measured of (z_b, y, delta)."""
        return self.core.sensors.measured_pos, self.core.sensors.measured_vel

    def leave_safe(self):
        """Stop the loop thread before the node goes (its publishers with it)."""
        if self.loop is not None:
            self.loop.stop()

    def on_reset(self, req, resp):
        try:
            params = load_params(req.parameter_file) if req.parameter_file else self.core.params
            h = self.core.cfg.clearance if math.isnan(req.apex_clearance) else req.apex_clearance
            with self._lock:
                self.core.load(params, h)
            if req.parameter_file:
                self.pub_par.publish(params_to_msg(params))
                self.pub_urdf.publish(String(data=urdf_of(params)))
            resp.success, resp.message = True, f"reset to a {h:.3f} m apex"
            if self._started and self.loop is None:
                self.publish_state()
                self.core.start_pipeline()
                self.advance_pipeline()
        except ParameterError as e:
            resp.success, resp.message = False, str(e)
        except Exception as e:  # a request never ends the node: refused, nothing changed
            resp.success, resp.message = False, f"reset refused: {type(e).__name__}: {e}"
        return resp

    def on_perturb(self, req, resp):
        try:
            self.core.request_perturbation(req.dq, req.dqd)
            resp.success, resp.message = True, "perturbation applied at the next apex"
        except ValueError as e:
            resp.success, resp.message = False, str(e)
        return resp

    def publish_diagnostics(self):
        c = self.core.counters
        bad = c["cmd_rejected_nonfinite"] + c["cmd_clamped_peak"]
        refused = self.publish_guard.failures
        level = DiagnosticStatus.WARN if bad or refused else DiagnosticStatus.OK
        values = {
            **c,
            "sim_time_s": f"{self.core.t:.3f}",
            "mode": self.mode,
            "domain": Domain(self.core.sim.domain).label,
            "thermal_theta": f"{self.core.limits.thermal.theta:.4f}",
        }
        said = [f"{bad} bad commands"] if bad else []
        if refused:
            said.append(f"{refused} samples refused by the middleware")
        msg = "; ".join(said) or "ok"
        if self.loop is not None:
            values.update(self.loop.summary())
            values.update(self.publish_guard.values())
            values["loop"] = "chained" if self.chain is not None else "topics"
            if self.loop.died is not None:
                level, msg = DiagnosticStatus.ERROR, str(self.loop.died)
                values.update(thread=self.loop.died.thread, error=self.loop.died.error)
        # Stamped in the simulator's time (in lockstep /clock's, like every other stamp).
        stamp = time_msg(self.epoch + self.core.t)
        publish_status(self, self.pub_diag, "simulator", level, msg, values, stamp)


def stamp(msg) -> float:
    return stamp_to_float(msg.header.stamp)


def main(args=None):
    run_node(SimulatorNode, args)


if __name__ == "__main__":
    main()

"""Hardware bridge node: the robot's board behind the simulator's topic contract.

A lifecycle node (``hopper_bridge``). The estimator, controller and monitor cannot tell it from
the simulator node, except that it never publishes ``/clock`` or ``ground_truth``.

Lifecycle:
  configure   open the UDP link to the board; publish states; send zero current, disabled.
  activate    commands drive the motor (force -> current through motor_k_force).
  deactivate  zero current, driver disabled; states keep flowing.
  cleanup / shutdown  zero current, disabled; close the link.
Publishes (relative names):
  joint_states      sensor_msgs/JointState  body_height, mover_deflection, spring_deflection;
                    position [m] from the encoder counts (NaN for an invalid reading),
                    velocity NaN (the board measures positions only), effort [N] = measured
                    current x motor_k_force on the mover joint. qos_stream. Stamped with the
                    board's sample time mapped to this node's clock.
  robot_parameters  hopper_msgs/HopperParameters  reliable, transient local.
  robot_description std_msgs/String        the URDF of the parameter set; transient local.
  /diagnostics      diagnostic_msgs/DiagnosticArray  link state, every drop and fault counter,
                    thermal state, command latency (1 Hz).
Subscribes:
  actuator/command  hopper_msgs/ActuatorCommand   best effort; MODE_DISABLED sends zero; the
                    command's stamp names the sample it answers (not subscribed when a control
                    chain runs in this process: the chain answers every sample directly).
Parameters: model, parameter_file, every field of the robot's parameter table (a robot YAML
as --params-file), peer_host, peer_port, local_host, local_port,
  watchdog_timeout [s],
  link_timeout [s], spring_sensor, actuation_delay_periods (the board applies the answer to
  sample k at the start of period k + this; 0 = at once), control_period [s] (the board's
  sample period), autostart (configure + activate).
"""

from __future__ import annotations

import math
import select
import socket
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.lifecycle import LifecycleNode, State, TransitionCallbackReturn
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from hopper_description.parameters import ParameterError, default_params, load_params
from hopper_description.realtime import PeriodTiming, configure_process, freeze_gc, supervised
from hopper_description.urdf import urdf_of
from hopper_hardware.bridge_core import BridgeConfig, BridgeCore, RecentFaults
from hopper_hardware.wire import F_ENABLED, INSECURE_KEY, KeyFileError, load_key
from hopper_msgs.msg import ActuatorCommand
from hopper_ros.node_util import (
    PublishGuard,
    declare,
    declare_robot_parameters,
    hardware_id,
    loop_died,
    qos_best_effort,
    qos_latched,
    qos_stream,
    refuse_sim_time_in_real_time,
    robot_parameters,
    run_node,
    stamp_to_float,
    status_name,
    subscribed,
    time_msg,
)
from hopper_ros.ros_conversions import joint_state_msg, params_to_msg

NAN3 = [math.nan] * 3


class BridgeNode(LifecycleNode):
    def __init__(self, chain=None, **overrides):
        super().__init__(
            "hopper_bridge",
            parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()],
        )
        self.p_model = declare(self, "model", "double", "robot model", ["double", "single"])
        self.p_file = declare(self, "parameter_file", "", "parameter YAML ('' = model defaults)")
        try:  # the robot's fields as parameters, defaults from the set named above
            base = load_params(self.p_file) if self.p_file else default_params(self.p_model)
        except ParameterError:
            base = default_params(self.p_model)  # configure names the file's error
        self.robot_changes = declare_robot_parameters(self, base)
        d = BridgeConfig()  # the core's defaults
        self.peer_host = declare(self, "peer_host", d.peer_host, "the board's IPv4 address")
        self.peer_port = declare(self, "peer_port", d.peer_port, "the board's UDP port", (1, 65535))
        self.local_port = declare(self, "local_port", 27001, "this bridge's UDP port", (1, 65535))
        self.local_host = declare(
            self, "local_host", "127.0.0.1", "address this bridge binds (the board's network)"
        )
        self.key_file = declare(
            self, "key_file", "", "link key file (64 hex digits, mode 0600; never the key)"
        )
        self.insecure = declare(
            self, "insecure", False, "run without a link key: frames authenticate nothing"
        )
        self.watchdog = declare(
            self,
            "watchdog_timeout",
            d.watchdog_timeout,
            "zero current after [s] without commands",
            (1e-3, 1.0),
        )
        self.link_timeout = declare(
            self,
            "link_timeout",
            d.link_timeout,
            "link lost after [s] without sensors",
            (2e-3, 10.0),
        )
        self.spring_sensor = declare(
            self, "spring_sensor", d.spring_sensor, "board measures the spring"
        )
        self.delay = declare(
            self,
            "actuation_delay_periods",
            d.actuation_delay_periods,
            "sample to applied [periods]",
            (0, 20),
        )
        self.period = declare(
            self, "control_period", d.period, "the board's sample period [s]", (1e-4, 0.02)
        )
        self.rt_priority = declare(
            self, "rt_priority", 0, "SCHED_FIFO priority of the receive thread, 0: none", (0, 99)
        )
        self.rt_status: dict[str, str] = {}
        self.chain = chain  # a control chain answering every sample in this process, or None
        self.timing = PeriodTiming(self.period)
        self._wall_minus_mono = time.time() - time.monotonic()
        autostart = declare(self, "autostart", False, "configure and activate at start")
        refuse_sim_time_in_real_time(self, True)  # a robot has no simulated time
        self.core: BridgeCore | None = None
        self._configure_error = ""
        self.sock: socket.socket | None = None
        self._lock = threading.Lock()
        self._rx_thread: threading.Thread | None = None
        self.died = None  # the receive thread's ThreadDeath, if it died
        self.publish_guard = PublishGuard()
        self.recent_faults = RecentFaults()
        self._running = False
        self._pubs = []
        self._timers = []
        self._sub = None
        self.get_logger().info("hopper_bridge: unconfigured (configure opens the link)")
        if autostart:
            # A failed configure (a bad parameter file, no key, a taken port) ends the process
            # with its reason rather than leaving an unconfigured node running unnoticed.
            self._configure_error = ""
            self.trigger_configure()
            if self.core is None:
                raise RuntimeError(f"configure failed: {self._configure_error or 'see above'}")
            self.trigger_activate()

    # -- lifecycle --------------------------------------------------------------------------
    def on_configure(self, state: State) -> TransitionCallbackReturn:
        try:
            params = load_params(self.p_file) if self.p_file else default_params(self.p_model)
            params = robot_parameters(params, self.robot_changes)
        except ParameterError as e:
            self.get_logger().error(str(e))
            self._configure_error = str(e)
            return TransitionCallbackReturn.FAILURE
        self.params = params
        if self.key_file:
            try:
                key = load_key(self.key_file)
            except KeyFileError as e:
                self._configure_error = f"parameter 'key_file': {e}"
                self.get_logger().error(self._configure_error)
                return TransitionCallbackReturn.FAILURE
        elif self.insecure:
            key = INSECURE_KEY
            self.get_logger().warn(
                "insecure: no link key, the board's frames are not authenticated"
            )
        else:
            self._configure_error = (
                "no link key: set parameter 'key_file' (a file of 64 hex digits, mode 0600), "
                "or 'insecure:=true' to run unauthenticated; refusing to configure"
            )
            self.get_logger().error(self._configure_error)
            return TransitionCallbackReturn.FAILURE
        try:
            peer = socket.gethostbyname(self.peer_host)
        except OSError as e:
            msg = f"parameter 'peer_host': cannot resolve {self.peer_host!r} ({e})"
            self.get_logger().error(msg)
            return TransitionCallbackReturn.FAILURE
        cfg = BridgeConfig(
            peer_host=peer,
            peer_port=self.peer_port,
            watchdog_timeout=self.watchdog,
            link_timeout=self.link_timeout,
            spring_sensor=self.spring_sensor,
            actuation_delay_periods=self.delay,
            period=self.period,
        )
        self.core = BridgeCore(params, cfg, key)
        try:
            # The configured address only and no SO_REUSEADDR: another process cannot bind
            # the same port next to the bridge and take its sensor frames.
            self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.sock.bind((self.local_host, self.local_port))
        except OSError as e:
            self._configure_error = f"cannot open udp {self.local_host}:{self.local_port}: {e}"
            self.get_logger().error(self._configure_error)
            self.sock = self.core = None
            return TransitionCallbackReturn.FAILURE
        self.pub_js = self.create_publisher(JointState, "joint_states", qos_stream())
        self.pub_par = self.create_publisher(
            type(params_to_msg(params)), "robot_parameters", qos_latched()
        )
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.pub_urdf = self.create_publisher(String, "robot_description", qos_latched())
        self._pubs = [self.pub_js, self.pub_par, self.pub_urdf, self.pub_diag]
        self.pub_par.publish(params_to_msg(params))
        self.pub_urdf.publish(String(data=urdf_of(params)))
        if self.chain is None:
            self._sub = self.create_subscription(
                ActuatorCommand, "actuator/command", self.on_command, qos_best_effort()
            )
        # The watchdogs tick in the receive thread (no 500 Hz timer competing for the GIL).
        self._timers = [self.create_timer(1.0, self.publish_diagnostics)]
        self._running = True
        target = supervised("receive_loop", self._receive_loop, self.on_loop_death)
        self._rx_thread = threading.Thread(target=target, name="receive_loop", daemon=True)
        self._rx_thread.start()
        self._send(self.core.safe_frame(self._now()))
        self.get_logger().info(
            f"configured: board {cfg.peer_host}:{cfg.peer_port}, local udp/{self.local_port}, "
            f"watchdog {1e3 * self.watchdog:.0f} ms; actuation disabled until activate"
        )
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: State) -> TransitionCallbackReturn:
        with self._lock:
            self.core.active = True
        self.get_logger().info("active: commands drive the motor")
        return super().on_activate(state)

    def on_deactivate(self, state: State) -> TransitionCallbackReturn:
        self._safe_state()
        self.get_logger().info("inactive: zero current, driver disabled")
        return super().on_deactivate(state)

    def on_cleanup(self, state: State) -> TransitionCallbackReturn:
        self._close()
        self.get_logger().info("unconfigured: zero current, driver disabled, link closed")
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: State) -> TransitionCallbackReturn:
        self._close()
        self.get_logger().info("finalized: zero current, driver disabled, link closed")
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: State) -> TransitionCallbackReturn:
        self._close()
        return TransitionCallbackReturn.SUCCESS

    def on_loop_death(self, death):
        """The receive thread died: zero current (three safe frames), ERROR at once, the
        process ends (node_util.loop_died); the board's watchdog is the backstop."""
        self.died = death
        self._running = False
        loop_died(self, death, self._safe_state, getattr(self, "pub_diag", None), "link")

    def _safe_state(self):
        with self._lock:
            core = self.core
            if core is None or self.sock is None:
                return
            frame = core.safe_frame(self._now())
            peer = (core.cfg.peer_host, core.cfg.peer_port)
        for _ in range(3):  # UDP: say it more than once
            self._send(frame, peer)
            time.sleep(0.001)

    @property
    def measured_subset(self) -> tuple:
        """(positions, velocities) measured of (z_b, y, delta): the board's encoders."""
        return (True, True, bool(self.spring_sensor)), (False, False, False)

    def leave_safe(self):
        """Whatever the state: zero current, disabled, link closed."""
        if self.core is not None:
            self._close()

    def _close(self):
        self._safe_state()
        self._running = False
        if self._rx_thread is not None and self._rx_thread is not threading.current_thread():
            self._rx_thread.join(timeout=1.0)
            self._rx_thread = None
        for t in self._timers:
            self.destroy_timer(t)
        self._timers = []
        if self._sub is not None:
            self.destroy_subscription(self._sub)
            self._sub = None
        for p in self._pubs:
            self.destroy_publisher(p)
        self._pubs = []
        with self._lock:  # callbacks still queued see no core and return
            if self.sock is not None:
                self.sock.close()
                self.sock = None
            self.core = None

    # -- data path --------------------------------------------------------------------------
    def _now(self) -> float:
        return time.monotonic()

    def _send(self, frame: bytes | None, peer=None):
        sock = self.sock
        if frame is None or sock is None or peer is None:
            return
        try:
            sock.sendto(frame, peer)
        except OSError:
            pass  # board not there (or the socket just closed): the link monitor reports it

    def _receive_loop(self):
        """Sensor frames are answered and published as they arrive (no executor hop).

        Every datagram waiting is read (the link's counters and session see each one). With a
        control chain, the samples are answered in order, except one that a newer sample
        already follows and whose answer could no longer act in time
        (:meth:`BridgeCore.answerable`): computing it would delay the newer one's, so a loop
        behind its board catches up at once instead of period by period. It is counted as
        ``samples_superseded``; the estimator bridges the gap by prediction."""
        # The GIL's default 5 ms switch interval would let a busy executor thread delay a frame
        # by up to five control periods.
        sys.setswitchinterval(2e-4)
        sock = self.sock
        wall_minus_mono = self._wall_minus_mono
        self.rt_status = configure_process(self.rt_priority)  # this thread: the sample path
        if self.chain is not None:
            freeze_gc()
        next_tick = 0.0
        while self._running:
            now = self._now()
            if now >= next_tick:  # link and command watchdogs, keepalive: every 2 ms
                self.on_tick()
                next_tick = now + 0.002
            try:
                ready, _, _ = select.select([sock], [], [], 0.002)
            except OSError:
                continue
            if not ready:
                continue
            sample, arrived = None, 0.0
            while True:  # everything waiting, oldest first
                try:
                    data, addr = sock.recvfrom(2048, socket.MSG_DONTWAIT)
                except OSError:  # BlockingIOError: nothing more waiting
                    break
                now = self._now()
                with self._lock:
                    core = self.core
                    got = None if core is None else core.receive(data, addr, now)
                if got is None:
                    continue
                if not (math.isfinite(got.positions[0]) and math.isfinite(got.positions[1])):
                    continue
                if self.chain is None:  # the topic loop: every sample, for its estimator
                    stamp = time_msg(got.stamp + wall_minus_mono)
                    js = joint_state_msg(stamp, got.positions, NAN3, got.force)
                    self.publish_guard.publish(self.pub_js, js)
                    continue
                if sample is not None:  # a newer one follows: answer it only if in time
                    if core.answerable(sample, now):
                        self._answer(sample, arrived)
                    else:
                        core.counters["samples_superseded"] += 1
                sample, arrived = got, now
            if sample is not None:
                self._answer(sample, arrived)

    def _answer(self, sample, arrived: float):
        """The control chain's answer to a sample that arrived at ``arrived`` [s], sent at once
        (no DDS hop); the period's topics are published after it is on its way."""
        stamp = time_msg(sample.stamp + self._wall_minus_mono)
        cmd = self.chain(stamp, sample.stamp, sample.positions, NAN3, sample.force)
        if cmd is not None:
            force = cmd.force if cmd.enabled else 0.0
            with self._lock:
                core = self.core
                if core is None:
                    return
                frame = core.command(force, self._now(), False, answers=sample.stamp)
                peer = (core.cfg.peer_host, core.cfg.peer_port)
            self._send(frame, peer)
        done = self._now()
        if subscribed(self.pub_js):
            js = joint_state_msg(stamp, sample.positions, NAN3, sample.force)
            self.publish_guard.publish(self.pub_js, js)
        self.publish_guard.call(self.chain.publish)
        if cmd is None:
            return
        self.timing.record(arrived - sample.stamp, done - arrived)
        self.timing.collect_if_slack(self.period - (self._now() - arrived))

    def on_command(self, msg: ActuatorCommand):
        force = msg.force if msg.mode == ActuatorCommand.MODE_FORCE else 0.0
        safe = msg.source == ActuatorCommand.SOURCE_SAFE
        answers = stamp_to_float(msg.header.stamp) - self._wall_minus_mono
        with self._lock:
            core = self.core
            if core is None:  # a command queued before cleanup or shutdown: nothing to drive
                return
            frame = core.command(force, self._now(), safe, answers=answers)
            peer = (core.cfg.peer_host, core.cfg.peer_port)
        self._send(frame, peer)

    def on_tick(self):
        with self._lock:
            core = self.core
            if core is None:
                return
            frame = core.tick(self._now())
            peer = (core.cfg.peer_host, core.cfg.peer_port)
        self._send(frame, peer)

    def publish_diagnostics(self):
        with self._lock:
            if self.core is None:
                return
            authenticated = self.core.authenticated
            c = dict(self.core.counters)
            link_ok, active = self.core.link_ok and self.died is None, self.core.active
            theta = self.core.limits.thermal.theta
            lim = self.core.limits.limit() / self.core.cal.k_force
            lat = sorted(self.core.latency_samples[-1000:])
            board_enabled = bool(self.core.last_flags & F_ENABLED)
        st = DiagnosticStatus(
            name=status_name(self, "link"), hardware_id=hardware_id(self, "hopper_board")
        )
        drops = sum(v for k, v in c.items() if k.startswith("rx_") and k != "rx_packets")
        refused = self.publish_guard.failures
        recent = self.recent_faults.update(
            time.monotonic(),
            frames_dropped=drops,
            non_finite_commands_rejected=c["cmd_rejected_nonfinite"],
            watchdog_zeroings=c["watchdog_zeroed"],
        )
        if self.died is not None:
            st.level, st.message = DiagnosticStatus.ERROR, f"{self.died}: zero current"
        elif not link_ok:
            st.level, st.message = DiagnosticStatus.ERROR, "link lost: zero current"
        elif recent:
            st.level, st.message = DiagnosticStatus.WARN, recent
        elif refused:
            st.level = DiagnosticStatus.WARN
            st.message = f"{refused} samples refused by the middleware"
        elif not authenticated:
            st.level, st.message = DiagnosticStatus.WARN, "insecure: no link key"
        else:
            st.level, st.message = DiagnosticStatus.OK, "ok"
        values = {**c, "link_ok": link_ok, "active": active, "board_enabled": board_enabled}
        values.update(self.publish_guard.values())
        if self.died is not None:
            values.update(thread=self.died.thread, error=self.died.error)
        values["authentication"] = "HMAC-SHA256-128" if authenticated else "OFF (insecure)"
        values.update(self.rt_status)
        if self.chain is not None:
            values.update(self.timing.summary())
        values["thermal_theta"] = f"{theta:.4f}"
        values["current_limit_A"] = f"{lim:.3f}"
        if lat:
            values["latency_median_ms"] = f"{1e3 * lat[len(lat) // 2]:.3f}"
            values["latency_p99_ms"] = f"{1e3 * lat[int(0.99 * (len(lat) - 1))]:.3f}"
        st.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = self.get_clock().now().to_msg()
        self.pub_diag.publish(arr)


def main(args=None):
    run_node(BridgeNode, args)


if __name__ == "__main__":
    main()

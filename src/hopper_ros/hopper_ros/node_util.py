"""Small helpers shared by the hopper nodes: declared parameters with descriptors and ranges,
QoS profiles, time stamps, and a main() that spins with the EventsExecutor and shuts down
cleanly on SIGINT/SIGTERM."""

from __future__ import annotations

import faulthandler
import os
import signal
import sys
import threading
import time
from pathlib import Path

import rclpy
from builtin_interfaces.msg import Time
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


def declare(node, name, default, description, allowed=None, read_only=True):
    """Declare a parameter with a descriptor; ``allowed`` is (min, max) or a list of strings.

    Out-of-range ``set`` calls are refused by rclpy for numeric ranges; string choices are
    checked here and the node refuses with the field, the value and the allowed set.
    """
    d = ParameterDescriptor(description=description, read_only=read_only)
    if isinstance(allowed, tuple):
        lo, hi = allowed
        if isinstance(default, bool):
            pass
        elif isinstance(default, int):
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=0)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi))]
    if isinstance(allowed, list):
        d.additional_constraints = f"one of {allowed}"
    value = node.declare_parameter(name, default, d).value
    if isinstance(allowed, list) and value not in allowed:
        raise ValueError(f"parameter '{name}': value {value!r} is not one of {allowed}")
    if isinstance(allowed, tuple) and not isinstance(default, bool):
        lo, hi = allowed
        if not lo <= value <= hi:
            raise ValueError(f"parameter '{name}': value {value} outside [{lo}, {hi}]")
    return value


def declare_robot_parameters(node, base) -> dict:
    """Every field of the robot's parameter table as a read-only parameter of ``node`` (unit
    and range in its descriptor), the defaults from ``base`` (a HopperParams): a robot YAML
    given with ``--params-file`` sets them. Returns the fields whose value differs from
    ``base`` (see :func:`robot_parameters`)."""
    from hopper_description.parameters import PARAMETER_TABLE

    changed = {}
    for spec in PARAMETER_TABLE:
        d = ParameterDescriptor(
            description=f"{spec.description} [{spec.unit}]",
            read_only=True,
            dynamic_typing=True,  # 48 or 48.0 alike; checked with the whole set
            additional_constraints=f"range [{spec.min:g}, {spec.max:g}] {spec.unit}",
        )
        default = float(getattr(base, spec.name))
        value = node.declare_parameter(spec.name, default, d).value
        if value != default:
            changed[spec.name] = value
    return changed


def robot_parameters(base, changed: dict):
    """``base`` with the node's robot parameters applied, validated as one set (a value out of
    its range raises ParameterError naming the field and the range)."""
    if not changed:
        return base
    from hopper_description.parameters import params_from_dict

    source = f"{base.source} + node parameters {sorted(changed)}"
    return params_from_dict({**base.as_dict(), **changed}, source=source)


def status_name(node, what: str) -> str:
    """'<node>: <what>', the node by its fully qualified name without the leading slash
    ('hopper_sim: simulator', 'robot1/hopper_sim: simulator'): two robots' statuses differ."""
    return f"{node.get_fully_qualified_name().lstrip('/')}: {what}"


def hardware_id(node, device: str = "hopper") -> str:
    """The robot a status is about: ``device``, under the node's namespace ('robot1/hopper')."""
    ns = node.get_namespace().strip("/")
    return f"{ns}/{device}" if ns else device


def publish_status(node, pub, what: str, level, message: str, values: dict, stamp=None):
    """One DiagnosticStatus named '<node>: <what>' (:func:`status_name`) on /diagnostics,
    stamped ``stamp`` (a builtin_interfaces Time; default: the node's clock)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    st = DiagnosticStatus(name=status_name(node, what), hardware_id=hardware_id(node))
    st.level, st.message = level, message
    st.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
    arr = DiagnosticArray(status=[st])
    arr.header.stamp = node.get_clock().now().to_msg() if stamp is None else stamp
    pub.publish(arr)


def steady_timer(node, period: float, callback):
    """A timer on the steady clock: a watchdog keeps its period whatever the node's time is
    (with use_sim_time and no /clock a ROS-time timer would never fire)."""
    from rclpy.clock import Clock, ClockType

    return node.create_timer(period, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))


def refuse_sim_time_in_real_time(node, realtime: bool) -> None:
    """A node whose loop runs against the wall clock (the real-time simulator, the bridge)
    refuses ``use_sim_time:=true`` at start, naming the parameter: its stamps are system time
    and nothing publishes /clock."""
    if realtime and node.get_parameter("use_sim_time").value:
        raise ValueError(
            "parameter 'use_sim_time': true, but this node runs in real time (its stamps are "
            "system time and no /clock is published); only a lockstep simulator's graph runs "
            "on simulated time"
        )


def _refuse_clock_change(params) -> SetParametersResult:
    for p in params:
        if p.name == "use_sim_time":
            return refuse(
                "parameter 'use_sim_time' cannot change under a running loop: set it at start"
            )
    return SetParametersResult(successful=True)


def refuse(reason: str) -> SetParametersResult:
    return SetParametersResult(successful=False, reason=reason)


def qos_best_effort(depth: int = 1) -> QoSProfile:
    return QoSProfile(
        depth=depth, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST
    )


def qos_loop(simulated_time: bool) -> QoSProfile:
    """Subscriber profile of the control loop's own inputs (samples, states, commands): best
    effort; against the clock keep-last 1 (only the newest sample is worth an answer), in
    simulated time keep-last 50 (a pipelined lockstep simulator has several samples in flight,
    each of which must be answered in order)."""
    return qos_best_effort(50 if simulated_time else 1)


def qos_stream() -> QoSProfile:
    """Publisher profile of the 1 kHz streams: offered reliable, keep-last 1000.

    Control-loop subscribers ask for best effort (never wait for a resend); a recorder asks for
    reliable and so keeps every sample through a scheduling hiccup of up to a second.
    """
    return QoSProfile(
        depth=1000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST
    )


def qos_reliable(depth: int = 50) -> QoSProfile:
    return QoSProfile(
        depth=depth, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST
    )


def qos_events() -> QoSProfile:
    """Reliable, transient local, keep-last 200: discrete events (hop_events) that a late
    joiner (a bringup, a monitor started by hand) still gets; volatile subscribers are
    compatible and see only new ones."""
    return QoSProfile(
        depth=200,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
        history=HistoryPolicy.KEEP_LAST,
    )


def qos_latched() -> QoSProfile:
    """Reliable + transient local, depth 1: parameters and reports a late joiner still gets."""
    return QoSProfile(
        depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
    )


def time_msg(t: float) -> Time:
    sec = int(t // 1)
    nsec = round((t - sec) * 1e9)
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    return Time(sec=sec, nanosec=nsec)


def stamp_to_float(stamp) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


def make_executor():
    try:
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    except ImportError:  # pragma: no cover - older rclpy
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor()


def init_ros(args=None):
    """rclpy.init without rclpy's own signal handlers: SIGINT and SIGTERM only set a flag that
    the spin loop checks, so nodes finish their last callback, publish their safe state and
    shut down in order (rclpy's handler shuts the context down under a running callback)."""
    from rclpy.signals import SignalHandlerOptions

    faulthandler.enable()  # a crash in the middleware (SIGSEGV, SIGABRT) prints where it was
    faulthandler.register(signal.SIGUSR1, all_threads=True)  # a stalled node: where it is
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)


_STOP: list[int] = []


def _request_stop(*_):
    _STOP.append(1)


LOOP_DIED = 70  # exit code of a process whose loop thread died (EX_SOFTWARE), after its safe stop
_DEATHS: list = []  # the ThreadDeath of each loop thread of this process that died


def loop_died(node, death, safe_stop, pub_diag=None, what: str = "loop") -> None:
    """A loop thread of ``node`` died (``death``: a :class:`hopper_description.realtime.
    ThreadDeath`); called in that thread. The robot first (``safe_stop()``: zero force,
    disabled), then said at once (stderr, and ERROR on /diagnostics as '<node>: <what>'), then
    the process ends: the spin loop sees it within its 0.1 s timeout, leaves every node safe
    and exits with :data:`LOOP_DIED`."""
    try:
        safe_stop()
    except Exception as e:  # the process ends regardless; the board's watchdog is the backstop
        print(f"{node.get_name()}: safe stop failed: {e}", file=sys.stderr, flush=True)
    _DEATHS.append(death)
    print(
        f"{node.get_fully_qualified_name()}: {death}; robot left safe, ending the process "
        f"(exit {LOOP_DIED})\n{death.where}",
        file=sys.stderr,
        flush=True,
    )
    if pub_diag is not None:
        from diagnostic_msgs.msg import DiagnosticStatus

        values = {"thread": death.thread, "error": death.error, "exit_code": LOOP_DIED}
        try:
            publish_status(node, pub_diag, what, DiagnosticStatus.ERROR, str(death), values)
            # Delivered before the process ends (the subscribers are reliable).
            from rclpy.duration import Duration

            pub_diag.wait_for_all_acked(Duration(seconds=0.5))
        except Exception:  # publishing may be what failed: stderr and the exit code say it
            pass
    _STOP.append(1)


def subscribed(pub) -> bool:
    """Whether anyone takes ``pub``'s messages now (its matched subscriptions, about 1 µs to
    ask): a 1 kHz introspection message nobody takes is neither built nor published. A bag
    recorder, a live view or ``ros2 topic echo`` is a subscriber and gets every message from
    the moment it is matched."""
    return pub.get_subscription_count() > 0


class PublishGuard:
    """Publishing from a loop thread: a sample the middleware refuses (``RCLError``, e.g.
    "cannot publish data" while a reliable subscriber is behind under load) is counted and the
    loop goes on; introspection never ends the loop. ``failures`` and ``last`` (topic and
    reason) are on the node's diagnostics."""

    def __init__(self):
        from rclpy._rclpy_pybind11 import RCLError

        self._error = RCLError
        self.failures = 0
        self.last = ""

    def publish(self, pub, msg) -> bool:
        try:
            pub.publish(msg)
            return True
        except self._error as e:
            self.failures += 1
            self.last = f"{pub.topic_name}: {e}"
            return False

    def call(self, fn) -> None:
        """``fn()`` that publishes (a node's own publish method), refusals counted."""
        try:
            fn()
        except self._error as e:
            self.failures += 1
            self.last = str(e)

    def values(self) -> dict:
        return {"publish_failures": self.failures, "publish_last_failure": self.last or "-"}


FORCED_EXIT = 75  # exit code of a node whose shutdown stalled (see _shutdown_guard)
SHUTDOWN_GRACE = 6.0  # [s]


def _shutdown_guard():
    """A rare stall of the executor (seen once in a CI run: a node did not end within 10 s of
    SIGINT) would keep the Python-level handler from ever running. The C-level handler still
    writes the signal to the wakeup fd; this thread sees it and, if the process has not ended
    SHUTDOWN_GRACE seconds later, ends it with FORCED_EXIT and says so."""
    r, w = os.pipe()
    os.set_blocking(w, False)
    signal.set_wakeup_fd(w)

    def watch():
        os.read(r, 1)
        time.sleep(SHUTDOWN_GRACE)
        sys.stderr.write(f"shutdown stalled for {SHUTDOWN_GRACE} s: forced exit\n")
        sys.stderr.flush()
        os._exit(FORCED_EXIT)

    threading.Thread(target=watch, daemon=True).start()


def spin_until_shutdown(ex):
    """Spin until SIGINT/SIGTERM. spin_once in a loop: EventsExecutor.spin() was seen to stall
    after a few timer callbacks in these wheels, spin_once does not."""
    signal.signal(signal.SIGTERM, _request_stop)
    signal.signal(signal.SIGINT, _request_stop)
    _shutdown_guard()
    try:
        while rclpy.ok() and not _STOP:
            ex.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass


def leave_safe(node) -> None:
    """The one shutdown hook of every hopper node, plain or lifecycle: ``leave_safe()`` puts
    the robot in its safe state (a last disabled command, zero current and the link closed).
    (Not ``on_shutdown``: that is a lifecycle transition callback of LifecycleNode.)"""
    hook = getattr(node, "leave_safe", None)
    if hook is not None:
        try:
            hook()
        except Exception as e:  # the process is ending: report, and go on with the others
            print(f"{node.get_name()}: leave_safe failed: {e}", file=sys.stderr, flush=True)


def _prog() -> str:
    """The executable's name, for messages."""
    return Path(sys.argv[0]).name if sys.argv and sys.argv[0] else "node"


def check_command_line(args, usage: str) -> None:
    """Before anything starts: ``-h``/``--help`` prints ``usage`` and exits 0; an argument that
    is neither a ROS argument (after ``--ros-args``) nor known exits 2 with a message. Nothing
    joins the graph in either case. ``args``: the command line (None: ``sys.argv``)."""
    from rclpy.utilities import remove_ros_args

    argv = list(sys.argv if args is None else args)
    prog = _prog()
    try:
        user = [a for a in remove_ros_args(args=argv) if a != sys.argv[0]]
    except Exception as e:  # rcl refusing the ROS arguments
        print(f"{prog}: the ROS arguments are not valid: {_rcl_reason(e)}", file=sys.stderr)
        raise SystemExit(2) from None
    if not user:
        return
    if user[0] in ("-h", "--help"):
        print(f"usage: {prog} [--ros-args -p NAME:=VALUE ... -r OLD:=NEW ...]\n\n{usage}")
        raise SystemExit(0)
    print(
        f"{prog}: unrecognized arguments: {' '.join(user)} (ROS arguments go after --ros-args; "
        f"{prog} --help lists the parameters)",
        file=sys.stderr,
    )
    raise SystemExit(2)


def params_files(args) -> list[str]:
    """The files of ``--params-file`` among the ROS arguments of ``args`` (None: sys.argv)."""
    argv = list(sys.argv if args is None else args)
    out, ros = [], False
    for i, a in enumerate(argv):
        if a == "--ros-args":
            ros = True
        elif a == "--":
            ros = False
        elif ros and a == "--params-file" and i + 1 < len(argv):
            out.append(argv[i + 1])
    return out


def read_params_files(args) -> dict[str, dict]:
    """Every ``--params-file`` read and checked before ROS parses it (its parser follows
    aliases, reads FIFOs and devices, and keeps the last of a key given twice): a regular file
    of at most 1 MiB, YAML without aliases, 32 levels at most, no key twice, each entry
    ``<node>: {ros__parameters: {...}}``. Returns file -> {node pattern: {name: value}}
    (nested names joined by dots); raises ValueError naming the file and the problem."""
    from hopper_description.bounded_io import UnsafeFileError, load_yaml_file

    out = {}
    for path in params_files(args):
        try:
            data = load_yaml_file(path, what="parameter file")
        except UnsafeFileError as e:
            raise ValueError(f"--params-file {e}") from None
        if not isinstance(data, dict):
            raise ValueError(f"--params-file {path}: expected '<node>: {{ros__parameters: ...}}'")
        entries = {}
        for node, body in data.items():
            if not (isinstance(body, dict) and isinstance(body.get("ros__parameters"), dict)):
                raise ValueError(
                    f"--params-file {path}: entry {node!r} has no 'ros__parameters' mapping"
                )
            entries[str(node)] = dict(_flatten(body["ros__parameters"]))
        out[path] = entries
    return out


def _flatten(d: dict, prefix: str = ""):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from _flatten(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}", v


def check_params_files(files: dict[str, dict], nodes) -> None:
    """After the nodes declared their parameters: a key of an entry for a named node that
    this node does not declare, or of a ``/**`` entry that no node of the process declares
    (nor the robot's parameter table), is refused with its name (ROS ignores it)."""
    import fnmatch

    from hopper_description.parameters import SPEC

    def applies(pattern: str, node) -> bool:
        fqn = node.get_fully_qualified_name()
        pat = pattern if pattern.startswith("/") else "/" + pattern
        return fnmatch.fnmatchcase(fqn, pat.replace("**", "*")) or pattern == node.get_name()

    for path, entries in files.items():
        for pattern, params in entries.items():
            targets = [n for n in nodes if applies(pattern, n)]
            if pattern == "/**":
                unknown = [
                    k
                    for k in params
                    if k not in SPEC and k != "model" and not any(n.has_parameter(k) for n in nodes)
                ]
            else:
                unknown = [k for k in params for n in targets if not n.has_parameter(k)]
            if unknown:
                who = "any node of this process" if pattern == "/**" else f"node {pattern}"
                raise ValueError(
                    f"--params-file {path}: unknown parameter(s) {sorted(set(unknown))} for "
                    f"{who} (`--help` lists the parameters)"
                )


def _rcl_reason(e: Exception) -> str:
    """rcl's message without its C source locations."""
    return str(e).split(", at /")[0].strip()


def run_nodes(factories, args=None, usage: str | None = None) -> None:
    """Create the nodes, spin them on one executor until SIGINT or SIGTERM, then leave each
    safe and shut down. A node that fails to start ends the process with exit code 2. It is
    the process's main: once the robot is safe, an alarm ends the process should the rest of
    its end stall (:func:`_arm_teardown_alarm`).
    ``usage``: the ``--help`` text (see :func:`check_command_line`)."""
    prog = _prog()
    try:  # before anything of ROS parses the command line (rcl reads --params-file)
        files = read_params_files(args)
    except ValueError as e:
        print(f"{prog}: {e}", file=sys.stderr, flush=True)
        raise SystemExit(2) from None
    check_command_line(args, usage or "")
    try:
        init_ros(args)
    except Exception as e:  # rcl refusing the ROS arguments (a malformed remap, ...)
        print(f"{prog}: the ROS arguments are not valid: {_rcl_reason(e)}", file=sys.stderr)
        raise SystemExit(2) from None
    nodes = []
    factory = None
    try:
        for factory in factories:
            nodes.append(factory())
        factory = None
        check_params_files(files, nodes)
    except Exception as e:
        where = getattr(factory, "__name__", factory) if factory is not None else prog
        print(f"{where}: {e}", file=sys.stderr, flush=True)
        for n in nodes:
            leave_safe(n)
            n.destroy_node()
        rclpy.try_shutdown()
        raise SystemExit(2) from e
    for n in nodes:  # the node's time base is fixed once its loop runs
        n.add_on_set_parameters_callback(_refuse_clock_change)
    ex = make_executor()
    for n in nodes:
        ex.add_node(n)
    try:
        spin_until_shutdown(ex)
    finally:
        # Backstops that need no Python thread (a stall in the middleware can hold the
        # interpreter's lock). Until the robot is left safe, faulthandler's own thread prints
        # every stack and ends the process with exit code 1: a failure, the safe state is not
        # known to have been sent.
        faulthandler.dump_traceback_later(SHUTDOWN_GRACE + 2.0, exit=True)
        for n in reversed(nodes):  # the last made first: a robot's loop stops before the rest
            leave_safe(n)
        time.sleep(0.1)  # the safe commands reach their subscribers before the nodes go
        _arm_teardown_alarm()
        # The executor lets go of every entity while the nodes still exist. Left to the
        # executor's destructor (after destroy_node), the release destroys each entity under
        # the interpreter's lock while the middleware may be delivering a last event to it
        # (a peer leaving the graph): seen to deadlock.
        ex.shutdown(SHUTDOWN_GRACE / 2)
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()
    if _DEATHS:  # a loop thread died: the robot was left safe, the process is a failure
        raise SystemExit(LOOP_DIED)


TEARDOWN_ALARM = -signal.SIGALRM  # exit code of a process whose teardown stalled once safe


def _arm_teardown_alarm() -> None:
    """After the robot is left safe, only the teardown remains. Should it stall, faulthandler
    prints every stack and the kernel ends the process with SIGALRM a second later
    (:data:`TEARDOWN_ALARM`, counted as a forced exit, not a failure). Both work while a
    thread holds the interpreter's lock."""
    faulthandler.cancel_dump_traceback_later()
    signal.signal(signal.SIGALRM, signal.SIG_DFL)
    faulthandler.dump_traceback_later(SHUTDOWN_GRACE, exit=False)
    signal.alarm(int(SHUTDOWN_GRACE) + 1)


def run_node(factory, args=None, **kwargs) -> None:
    """One node in its own process (see :func:`run_nodes`); ``--help`` prints the node
    module's docstring (its topics, services and parameters)."""
    usage = sys.modules[factory.__module__].__doc__ or factory.__doc__ or ""

    def make():
        return factory(**kwargs)

    make.__name__ = getattr(factory, "__name__", "node")  # named in a failure message
    run_nodes([make], args, usage=usage.strip())

"""``bringup``: start a whole hopper graph, wait for the hops, shut down, summarize.

    bringup --model double --clearance 0.3 --hops 20 --mode lockstep [--pd] [--composed]
            [--json PATH] [--switch HOP:CLEARANCE] [--sensor-set no_spring]
    bringup --backend hardware [--board-host 192.168.1.20] [--emulator-args "--loss 0.01"]

Each node (simulator, phase estimator, controller, Poincare monitor) runs as its own process
with its parameters (or all in one process with one executor with ``--composed``); the graph
is described once (:mod:`hopper_bringup.graph`) and run by :mod:`hopper_bringup.supervisor`.
The trajectories for the model and every target clearance are optimized before the graph
starts if missing (never inside a node). The bringup's own node feeds the run's evaluation
(:mod:`hopper_bringup.evaluation`): it prints a per-hop summary (true apex clearance from
ground truth, estimated apex), the estimator's accuracy against ground truth, whether the
target was held, and the monitor's last report, writes them as JSON with ``--json``, and exits
non-zero if any node failed or the hops did not complete in time.

``--backend hardware`` replaces the simulator node by the hardware bridge (a lifecycle node the
bringup configures and activates) and, unless ``--board-host`` names a real robot, starts the
hardware emulator as the board; the estimator, controller and monitor are unchanged, in real
time. The true apexes then come from the emulator's log.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import signal
import sys
import tempfile
import time
from pathlib import Path

import rclpy
from rcl_interfaces.msg import Parameter as ParamMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.signals import SignalHandlerOptions

from hopper_control.trajectory_file import default_trajectory_dir
from hopper_description.model import HopperModel
from hopper_description.parameters import ParameterError, default_params, load_params
from hopper_hardware.wire import write_key
from hopper_msgs.msg import HopState
from hopper_planning.optimize import ensure_trajectory
from hopper_ros.node_util import FORCED_EXIT, LOOP_DIED, qos_best_effort

from .evaluation import RunEvaluation
from .graph import GraphOptions, build_graph, namespace_remaps, ros_args
from .supervisor import StartError, Supervisor
from .watcher import Watcher


def set_param(node, target_node: str, name: str, value: float) -> bool:
    cli = node.create_client(SetParameters, f"{target_node}/set_parameters")
    if not cli.wait_for_service(timeout_sec=5.0):
        return False
    req = SetParameters.Request()
    req.parameters = [
        ParamMsg(
            name=name,
            value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(value)),
        )
    ]
    fut = cli.call_async(req)
    rclpy.spin_until_future_complete(node, fut, timeout_sec=30.0)
    return bool(fut.done() and fut.result() and all(r.successful for r in fut.result().results))


def _robot_arguments(ap):
    """The robot, its model and its backend (the simulator or a board)."""
    ap.add_argument("--model", choices=("double", "single"), default="double")
    ap.add_argument(
        "--params",
        type=Path,
        help="YAML parameter file: the model the estimator, controller and planner believe",
    )
    ap.add_argument(
        "--robot-params",
        type=Path,
        help="YAML parameter file of the simulated robot (the simulator or the board emulator) "
        "when it differs from --params: a robot whose model is wrong",
    )
    ap.add_argument("--clearance", type=float, default=0.3, help="target foot clearance [m]")
    ap.add_argument("--initial-clearance", type=float, help="initial apex [m] (default: target)")
    ap.add_argument("--hops", type=int, default=20)
    ap.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    ap.add_argument(
        "--backend",
        choices=("sim", "hardware"),
        default="sim",
        help="simulator node, or the hardware bridge (real time) to a board or its emulator",
    )
    ap.add_argument("--board-host", help="the robot board's address (default: start the emulator)")
    ap.add_argument(
        "--key-file",
        type=Path,
        help="link key file shared with the board (64 hex digits, mode 0600; default with the "
        "emulator: a fresh one)",
    )
    ap.add_argument("--board-port", type=int, default=27000)
    ap.add_argument("--bridge-port", type=int, default=27001)
    ap.add_argument("--emulator-args", default="", help="extra hardware_emulator options")
    ap.add_argument(
        "--regulation",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="the apex regulator: each stance's force scaled to hold the apex at the target "
        "(--no-regulation: the paper's pure open-loop playback)",
    )
    ap.add_argument(
        "--replan",
        action="store_true",
        help="the re-planner: identify the robot's stiffnesses and dampings from its hops, "
        "re-plan its optimal hop for them and play it from an apex",
    )


def _loop_arguments(ap):
    """The control loop: the controller, the sensors, the actuation, the processes."""
    ap.add_argument("--pd", action="store_true", help="PD on y (kp, kd)")
    ap.add_argument("--kp", type=float, default=1000.0)
    ap.add_argument("--kd", type=float, default=60.0)
    ap.add_argument("--sensor-set", default="full", choices=("full", "no_spring", "positions"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--control-period", type=float, default=1e-3, help="[s], all nodes")
    ap.add_argument(
        "--loop",
        choices=("chained", "topics"),
        help="chained: the robot interface's process runs estimator and controller each period "
        "(no DDS hop in the loop; default in real time); topics: every node its own process, "
        "the loop over topics (default in lockstep)",
    )
    ap.add_argument(
        "--actuation-periods",
        type=int,
        help="the answer to sample k acts from period k + N, a constant the controller leads "
        "by (default: 0 in lockstep and for the chained simulator, 3 for a board with the "
        "chain, 4 over topics); in lockstep N >= 1 pipelines the loop: the simulator steps "
        "while the answers to its last N samples are on their way",
    )
    ap.add_argument("--perturb-every", type=int, default=0, help="kick the apex every n hops")
    ap.add_argument(
        "--switch",
        action="append",
        default=[],
        metavar="HOP:CLEARANCE",
        help="set the target clearance at that hop's apex",
    )
    ap.add_argument("--composed", action="store_true", help="all nodes in one process")
    ap.add_argument(
        "--evaluate",
        action=argparse.BooleanOptionalAction,
        help="compare the estimator's domain with ground truth sample by sample (two 1 kHz "
        "streams into this process; default in lockstep only: true apexes and touchdowns come "
        "from ground_truth/events either way)",
    )
    ap.add_argument(
        "--rt-priority",
        type=int,
        help="SCHED_FIFO priority of the robot's loop thread and the board emulator (0: none; "
        "default 50 in real time; refused without the permission, said on diagnostics)",
    )


def _run_arguments(ap):
    """The run: its views, namespace, trajectories, outputs and limits."""
    ap.add_argument(
        "--live-view",
        type=int,
        nargs="?",
        const=8765,
        metavar="PORT",
        help="serve a Foxglove live view on ws://127.0.0.1:PORT (default 8765; layout: "
        "docs/foxglove_layout.json)",
    )
    ap.add_argument(
        "--namespace",
        default="",
        help="the graph's namespace (its nodes, topics, services and /clock): several robots "
        "side by side on one machine",
    )
    ap.add_argument(
        "--trajectory-dir",
        type=Path,
        default=default_trajectory_dir(),
        help="trajectory files, made here before the graph starts (default: %(default)s)",
    )
    ap.add_argument("--json", type=Path, help="write the summary as JSON")
    ap.add_argument("--record", type=Path, help="record the run into this bag directory")
    ap.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    ap.add_argument("--timeout", type=float, default=300.0, help="wall-clock limit [s]")
    ap.add_argument(
        "--stall-timeout",
        type=float,
        default=60.0,
        help="end the run when no hop event came for this long [s] (wall clock)",
    )
    ap.add_argument(
        "--apex-tolerance", type=float, default=0.01, help="target held: every apex within [m]"
    )


def parse_args(argv=None):
    ap = argparse.ArgumentParser(prog="bringup", description=__doc__.split("\n\n")[0])
    _robot_arguments(ap)
    _loop_arguments(ap)
    _run_arguments(ap)
    return ap.parse_args(argv)


def options(a) -> GraphOptions:
    """The argument policy: defaults that depend on the backend and mode."""
    hardware = a.backend == "hardware"
    if hardware:
        a.mode = "realtime"  # a robot has no lockstep
        a.evaluate = False  # and no ground truth topic
    emulated_lockstep = "--lockstep" in a.emulator_args.split()
    realtime = (hardware and not emulated_lockstep) or (not hardware and a.mode == "realtime")
    if a.loop is None:
        a.loop = "chained" if realtime else "topics"
    if a.evaluate is None:
        a.evaluate = not realtime
    if a.rt_priority is None:
        a.rt_priority = 50 if realtime else 0
    if a.actuation_periods is None:
        # In lockstep every answer acts at once; the chained simulator answers each sample
        # before it steps; a board gets three periods, a loop over DDS four (the controller
        # leads by them, so they cost the open-loop playback nothing; measured here).
        if not realtime or (not hardware and a.loop == "chained"):
            a.actuation_periods = 0
        else:
            a.actuation_periods = 3 if a.loop == "chained" else 4
    truth_log = board_summary = None
    key_file = a.key_file
    if hardware and not a.board_host:
        truth_log = Path(a.json or "out/bringup.json").with_suffix(".emulator.jsonl")
        truth_log.parent.mkdir(parents=True, exist_ok=True)
        truth_log.unlink(missing_ok=True)
        if "--summary" not in a.emulator_args:
            board_summary = truth_log.with_suffix(".summary.json")
            board_summary.unlink(missing_ok=True)
        if key_file is None:  # the emulated board and the bridge share a fresh key
            key_file = Path(tempfile.mkdtemp(prefix="hopper-link-")) / "link.key"
            write_key(key_file)
    if hardware and key_file is None:
        raise SystemExit("bringup: --board-host needs --key-file (the robot's link key, mode 0600)")
    return GraphOptions(
        model=a.model,
        params=a.params,
        robot_params=a.robot_params,
        apex_regulation=a.regulation,
        replan=a.replan,
        clearance=a.clearance,
        initial_clearance=a.clearance if a.initial_clearance is None else a.initial_clearance,
        mode=a.mode,
        backend=a.backend,
        board_host=a.board_host,
        board_port=a.board_port,
        bridge_port=a.bridge_port,
        emulator_args=a.emulator_args.split(),
        truth_log=truth_log,
        board_summary=board_summary,
        key_file=key_file,
        pd=a.pd,
        kp=a.kp,
        kd=a.kd,
        sensor_set=a.sensor_set,
        seed=a.seed,
        control_period=a.control_period,
        actuation_periods=a.actuation_periods,
        loop=a.loop,
        perturb_every=a.perturb_every,
        trajectory_dir=a.trajectory_dir,
        record=a.record,
        storage=a.storage,
        truth_listeners=int(a.evaluate),
        rt_priority=a.rt_priority,
        composed=a.composed,
        namespace=a.namespace,
        live_view_port=a.live_view,
    )


def main(argv=None) -> int:
    a = parse_args(argv)
    o = options(a)
    switches = {int(h): float(c) for h, c in (s.split(":") for s in a.switch)}
    try:
        model = HopperModel(load_params(a.params) if a.params else default_params(a.model))
        if a.robot_params:
            load_params(a.robot_params)  # refused here, with the field, not in a node
    except ParameterError as e:
        print(f"bringup: {e}", file=sys.stderr)
        return 2
    for c in {a.clearance, *switches.values()}:  # before the graph: no node optimizes
        ensure_trajectory(a.trajectory_dir, model, c, lambda s: print(f"bringup: {s}"))
    specs = build_graph(o)
    t_run = time.monotonic()
    # The watcher subscribes before any node starts: the simulator does not wait for it, and in
    # lockstep the first apex can come within a second of the start.
    # Ctrl-C or SIGTERM ends the run, not the process: the graph is stopped in order and the
    # summary still printed and written (rclpy's own handler would raise mid-spin).
    rclpy.init(
        args=ros_args({}, namespace_remaps(o.namespace)),
        signal_handler_options=SignalHandlerOptions.NO,
    )
    interrupted: list[str] = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda num, _f: interrupted.append(signal.Signals(num).name))
    node = rclpy.create_node("hopper_bringup")
    w = Watcher(node, RunEvaluation(a.clearance, switches), evaluate=a.evaluate)
    sup = Supervisor(specs, dict(os.environ, PYTHONUNBUFFERED="1"), node, print)
    ok, wall, t0 = True, 0.0, time.monotonic()
    try:
        sup.start()
        if any(s.lifecycle for s in specs):  # activate the bridge once the estimator publishes
            estimates = []
            sub = node.create_subscription(
                HopState, "hop_state", lambda m: estimates.append(1), qos_best_effort(10)
            )
            ok = sup.activate(ready=lambda: bool(estimates))
            node.destroy_subscription(sub)
        t0 = time.monotonic()
        ok = ok and not interrupted and run(a, node, w, sup, switches, t0, interrupted)
    except StartError as e:
        print(f"bringup: {e}", file=sys.stderr)
        ok = False
    finally:
        wall = time.monotonic() - t0
        codes = sup.stop()
    # The summary is written before this process leaves the middleware: a teardown that
    # stalls there (seen once: Fast DDS 3.2 deadlocked in a DataWriter's destruction) can
    # then cost only the exit, bounded by end_process().
    summary = summarize(a, o, w, sup, ok, wall, codes, interrupted, t_run)
    print_summary(summary)
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(summary, indent=1, default=_json_default))
    if interrupted:  # the shell's convention: 128 + the signal's number
        code = 128 + signal.Signals[interrupted[0]].value
    else:
        code = 0 if summary["ok"] else 1
    end_process(node, code)
    return code


TEARDOWN_LIMIT = 10.0  # [s] for the bringup's node and context to leave the middleware


def end_process(node, code: int, limit: float = TEARDOWN_LIMIT) -> None:
    """Leave the middleware within ``limit`` [s], or end the process with ``code`` without it
    (everything that matters is written and the graph's processes have ended). The teardown
    runs in a thread the main thread waits for; faulthandler (a C thread, free of the
    interpreter's lock) is the backstop should the stall hold that lock: it prints every stack
    and exits with 1 two seconds later."""
    import faulthandler
    import threading

    def teardown():
        node.destroy_node()
        rclpy.try_shutdown()

    faulthandler.dump_traceback_later(limit + 2.0, exit=True)
    t = threading.Thread(target=teardown, name="teardown", daemon=True)
    t.start()
    t.join(limit)
    if t.is_alive():
        print(
            f"bringup: leaving the middleware stalled for {limit:.0f} s: exiting without it "
            f"(the summary is written; exit {code})",
            file=sys.stderr,
            flush=True,
        )
        sys.stdout.flush()
        os._exit(code)
    faulthandler.cancel_dump_traceback_later()


def summarize(a, o, w: Watcher, sup: Supervisor, ok, wall, codes, interrupted, t_run) -> dict:
    print(sup.recorder_output, end="")
    from hopper_description.bounded_io import MAX_SIDE_FILE, read_text_bounded

    if o.truth_log is not None and o.truth_log.exists():  # the emulator's true apexes
        for line in read_text_bounded(o.truth_log, MAX_SIDE_FILE, "truth log").splitlines():
            apex = json.loads(line)
            w.eval.true_apex[apex["hop"]] = apex["clearance"]
            w.eval.unanswered[apex["hop"]] = apex.get("unanswered_periods")
    board = {}
    if o.board_summary is not None and o.board_summary.exists():
        board = json.loads(read_text_bounded(o.board_summary, MAX_SIDE_FILE, "board summary"))
    usage = resource.getrusage(resource.RUSAGE_SELF)
    sup.cpu_share["bringup"] = round(
        (usage.ru_utime + usage.ru_stime) / (time.monotonic() - t_run), 3
    )
    return {
        "hops": w.eval.hops(),
        "board": board,
        "estimator": w.eval.estimator_accuracy(),
        "target": w.eval.target_held(tolerance=a.apex_tolerance),
        "poincare": w.report,
        "diagnostics": w.diagnostics,
        "loop_deaths": w.loop_deaths(),
        "model": a.model,
        "clearance": a.clearance,
        "mode": a.mode,
        "backend": a.backend,
        "composed": a.composed,
        "loop": a.loop,
        "actuation_periods": a.actuation_periods,
        "hops_requested": a.hops,
        "wall_s": wall,
        "exit_codes": codes,
        "forced_exits": sup.forced(),
        "cpu_share": sup.cpu_share,
        "interrupted": interrupted[0] if interrupted else None,
        "stalled": w.stalled,
        "ok": ok and not sup.failed() and not interrupted,
    }


def run(a, node, w: Watcher, sup: Supervisor, switches: dict, t0: float, stop=()) -> bool:
    """Spin until the hops are done; switch targets at their hops; False on a dead process,
    the timeout or a stop request (``stop`` non-empty: a signal came)."""
    done = set()
    while w.apexes < a.hops + 1 or w.last_hop < a.hops:
        if stop:
            print(f"bringup: {stop[0]}: stopping after {w.apexes} apexes", file=sys.stderr)
            return False
        rclpy.spin_once(node, timeout_sec=0.1)
        for h, c in switches.items():
            if h not in done and w.last_hop >= h:
                done.add(h)
                r1 = set_param(node, "hopper_controller", "clearance", c)
                r2 = set_param(node, "hopper_monitor", "target_clearance", c)
                print(f"bringup: hop {h}: target clearance -> {c} m ({r1 and r2})")
        dead = sup.dead()
        if dead:
            t_end = time.monotonic() + 0.5  # a dying loop's ERROR status, if on its way
            while time.monotonic() < t_end:
                rclpy.spin_once(node, timeout_sec=0.05)
            print(f"bringup: node(s) exited early: {describe_exits(dead)}", file=sys.stderr)
            for name, why in w.loop_deaths().items():
                print(f"bringup: {name}: {why}", file=sys.stderr)
            return False
        now = time.monotonic()
        if now - t0 > a.timeout:
            print(f"bringup: timeout after {a.timeout} s ({w.apexes} apexes)", file=sys.stderr)
            return False
        if now - max(t0, w.last_event_wall) > a.stall_timeout:
            w.stalled = True
            print(
                f"bringup: no hop event for {a.stall_timeout:.0f} s while every process runs "
                f"({w.apexes} apexes): the graph, or this process's middleware, is stuck",
                file=sys.stderr,
            )
            return False
    for _ in range(5):  # let the last Poincare report arrive
        rclpy.spin_once(node, timeout_sec=0.05)
    return True


def describe_exits(codes: dict) -> dict:
    """Exit codes with their meaning where the suite gives them one."""
    meaning = {LOOP_DIED: "a loop thread died, robot left safe", FORCED_EXIT: "forced exit"}
    return {r: f"{c} ({meaning[c]})" if c in meaning else c for r, c in codes.items()}


def print_summary(s: dict):
    board = any(r.get("unanswered_periods") is not None for r in s["hops"])
    print(
        f"{'hop':>4} {'apex true [m]':>14} {'apex est [m]':>13} {'target':>7} {'peak F [N]':>11}"
        + (f" {'unanswered':>10}" if board else "")
    )
    for r in s["hops"]:
        tr = r.get("apex_clearance_true_m")
        un = r.get("unanswered_periods")
        print(
            f"{r['hop']:>4} {tr if tr is not None else float('nan'):>14.4f} "
            f"{r['apex_clearance_est_m']:>13.4f} {r['target_m']:>7.3f} "
            f"{r.get('peak_force_N', float('nan')):>11.1f}"
            + (f" {un if un is not None else '-':>10}" if board else "")
        )
    e = s["estimator"]
    agreement = (
        f"{100 * e['domain_agreement']:.2f} % of {e['samples_compared']} samples in the true domain"
        if e["samples_compared"]
        else "not compared with ground truth sample by sample (--evaluate)"
    )
    delay = e["touchdown_delay_s_max"]
    delay = f"{1e3 * delay:.2f} ms" if delay == delay else "- (no true touchdowns)"
    print(f"estimator: {agreement}, touchdown delay max {delay}")
    t = s["target"]
    print(
        f"target: {'held' if t['held'] else 'NOT held'} (max |apex error| "
        f"{1e3 * t['max_abs_error_m']:.1f} mm over {t['hops_checked']} hops after hop "
        f"{t['after_hop']}, tolerance {1e3 * t['tolerance_m']:.0f} mm)"
    )
    if s["poincare"]:
        p = s["poincare"]
        print(
            f"poincare: hop {p['hop_index']}, max |lambda| {p['max_modulus']:.3f} on "
            f"({', '.join(p['section_names'])}) "
            f"(valid {p['estimate_valid']}, standard error {p['standard_error']:.3f}, "
            f"{p['samples_used']} pairs), apex error "
            f"{1e3 * p['apex_error']:.1f} mm"
        )
    print(
        f"bringup: {'ok' if s['ok'] else 'FAILED'} in {s['wall_s']:.1f} s, codes {s['exit_codes']}"
    )


def _json_default(o):
    if isinstance(o, float) and math.isnan(o):
        return None
    return str(o)


if __name__ == "__main__":
    sys.exit(main())

"""``bringup``: start a whole hopper graph, wait for the hops, shut down, summarize.

    bringup --model double --clearance 0.3 --hops 20 --mode lockstep [--pd] [--composed]
            [--json PATH] [--switch HOP:CLEARANCE] [--sensor-set no_spring]
    bringup --backend hardware [--board-host 192.168.1.20] [--emulator-args "--loss 0.01"]

Each node (simulator, phase estimator, controller, Poincare monitor) runs as its own process
with its parameters (or all in one process with one executor with ``--composed``). The
trajectory for the model and clearance is optimized first if missing. The bringup's own node
watches hop_events, poincare, hop_state and ground_truth: it prints a per-hop summary (true
apex clearance from ground truth, estimated apex), the estimator's accuracy against ground
truth and the monitor's last report, writes both as JSON with ``--json``, and exits non-zero if
any node failed or the hops did not complete in time.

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
import signal
import subprocess
import sys
import time
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from rcl_interfaces.msg import Parameter as ParamMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters

from hopper_description.model import HopperModel
from hopper_description.parameters import default_params, load_params
from hopper_msgs.msg import HopEvent, HopState, PoincareReport
from hopper_planning.optimize import ensure_trajectory
from hopper_ros.node_util import (
    FORCED_EXIT,
    qos_best_effort,
    qos_events,
    qos_latched,
    stamp_to_float,
)

NODES = {  # process name: (package, executable)
    "sim": ("hopper_sim", "sim_node"),
    "estimator": ("hopper_control", "estimator_node"),
    "controller": ("hopper_control", "controller_node"),
    "monitor": ("hopper_control", "monitor_node"),
}
BRIDGE = ("hopper_hardware", "bridge_node")


def executable(pkg: str, exe: str) -> list[str]:
    """The installed executable lib/<pkg>/<exe> (what `ros2 run` would start)."""
    try:
        from ament_index_python.packages import get_package_prefix

        path = Path(get_package_prefix(pkg)) / "lib" / pkg / exe
        if path.exists():
            return [str(path)]
    except Exception:
        pass
    module = f"{pkg}.{exe}"
    return [sys.executable, "-m", module]


def ros_args(params: dict) -> list[str]:
    out = ["--ros-args"]
    for k, v in params.items():
        if isinstance(v, bool):
            v = "true" if v else "false"
        out += ["-p", f"{k}:={v}"]
    return out


def node_params(a) -> dict[str, dict]:
    sim = {
        "model": a.model,
        "mode": a.mode,
        "initial_clearance": a.initial_clearance,
        "sensor_set": a.sensor_set,
        "seed": a.seed,
        "perturb_every": a.perturb_every,
        "control_period": a.control_period,
    }
    if a.params:
        sim["parameter_file"] = str(a.params)
    ctl = {"trajectory_dir": str(a.trajectory_dir), "clearance": a.clearance}
    if a.actuation_delay:
        ctl["actuation_delay"] = a.actuation_delay
    if a.pd:
        ctl.update(kp=a.kp, kd=a.kd)
    common = {"use_sim_time": a.mode == "lockstep", "control_period": a.control_period}
    if a.backend == "hardware":
        sim = {
            "model": a.model,
            "peer_host": a.board_host or "127.0.0.1",
            "peer_port": a.board_port,
            "local_port": a.bridge_port,
        }
        if a.params:
            sim["params_file"] = str(a.params)
    return {
        "sim": sim,
        "estimator": dict(common),
        "controller": {**ctl, **common},
        "monitor": {"target_clearance": a.clearance, **common},
    }


class Watcher:
    """The bringup's own node: per-hop summary, estimator accuracy, last Poincare report."""

    def __init__(self, node, clearance, evaluate=True):
        self.node = node
        self.target = clearance
        self.hops: dict[int, dict] = {}
        self.report = None
        self.truth: dict[float, tuple[int, int]] = {}  # stamp -> (domain, hop)
        self.agree = self.total = 0
        self.true_touchdowns: list[float] = []
        self.est_touchdowns: list[float] = []
        self._prev_true_domain = None
        self._true_apex: dict[int, float] = {}
        latched = qos_latched()
        # Transient local: the estimator keeps its last 200 events for a watcher that joins late.
        node.create_subscription(HopEvent, "hop_events", self.on_event, qos_events())
        node.create_subscription(PoincareReport, "poincare", self.on_report, latched)
        if evaluate:  # compare the estimator with ground truth (costs two 1 kHz streams)
            node.create_subscription(HopState, "ground_truth", self.on_truth, qos_best_effort(100))
            node.create_subscription(HopState, "hop_state", self.on_est, qos_best_effort(100))
        self.apexes = 0
        self.diagnostics: dict[str, dict] = {}  # newest status per name (1 Hz from each node)
        node.create_subscription(DiagnosticArray, "/diagnostics", self.on_diagnostics, 50)

    def on_diagnostics(self, m: DiagnosticArray):
        for st in m.status:
            level = st.level[0] if isinstance(st.level, bytes) else int(st.level)
            self.diagnostics[st.name] = {
                "level": level,
                "message": st.message,
                "values": {kv.key: kv.value for kv in st.values},
            }

    def on_truth(self, m: HopState):
        t = stamp_to_float(m.header.stamp)
        self.truth[round(t, 6)] = (m.domain, m.hop_index)
        if len(self.truth) > 5000:
            for k in list(self.truth)[:1000]:
                del self.truth[k]
        stance = m.domain in (3, 4, 6)
        if (
            self._prev_true_domain is not None
            and stance
            and self._prev_true_domain not in (3, 4, 6)
        ):
            self.true_touchdowns.append(t)
        self._prev_true_domain = m.domain
        if not stance:
            h = m.hop_index
            self._true_apex[h] = max(self._true_apex.get(h, -1.0), m.foot_height)

    def on_est(self, m: HopState):
        key = round(stamp_to_float(m.header.stamp), 6)
        if key in self.truth:
            self.total += 1
            self.agree += int(self.truth[key][0] == m.domain)

    def on_event(self, m: HopEvent):
        t = stamp_to_float(m.header.stamp)
        if m.event == HopEvent.TOUCHDOWN:
            self.est_touchdowns.append(t)
        if m.event == HopEvent.APEX:
            self.apexes += 1
            h = m.hop_index
            self.hops[h] = {
                "hop": h,
                "t_s": t,
                "apex_clearance_est_m": m.state.foot_height,
                "apex_height_est_m": m.state.q[0],
                "energy_J": m.state.energy,
            }

    def on_report(self, m: PoincareReport):
        self.report = {
            "hop_index": m.hop_index,
            "max_modulus": m.max_modulus,
            "eigenvalues_real": list(m.eigenvalues_real),
            "eigenvalues_imag": list(m.eigenvalues_imag),
            "estimate_valid": m.estimate_valid,
            "condition_number": m.condition_number,
            "samples_used": m.samples_used,
            "fixed_point": list(m.fixed_point),
            "apex_clearance": m.apex_clearance,
            "apex_error": m.apex_error,
            "target_clearance": m.target_clearance,
            "peak_force": m.peak_force,
            "energy": m.energy,
        }
        if m.hop_index in self.hops:
            self.hops[m.hop_index]["peak_force_N"] = m.peak_force
            self.hops[m.hop_index]["mechanical_work_J"] = m.mechanical_work

    def summary(self) -> dict:
        rows = []
        for h in sorted(self.hops):
            r = dict(self.hops[h])
            true = self._true_apex.get(h)
            r["apex_clearance_true_m"] = true
            r["target_m"] = self.target_at(h)
            rows.append(r)
        delays = []
        for te in self.est_touchdowns:
            before = [tt for tt in self.true_touchdowns if tt <= te + 1e-9]
            if before:
                delays.append(te - before[-1])
        return {
            "hops": rows,
            "estimator": {
                "domain_agreement": self.agree / self.total if self.total else float("nan"),
                "samples_compared": self.total,
                "touchdown_delay_s_max": max(delays) if delays else float("nan"),
                "touchdown_delays_s": delays,
            },
            "poincare": self.report,
            "diagnostics": self.diagnostics,
        }

    def target_at(self, hop):
        for h, c in sorted(getattr(self, "switches", {}).items(), reverse=True):
            if hop > h:
                return c
        return self.target


def set_param(node, target_node: str, name: str, value: float) -> bool:
    cli = node.create_client(SetParameters, f"/{target_node}/set_parameters")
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


def change_state(node, target_node: str, transition: int) -> bool:
    """Drive a lifecycle node (the bringup is the bridge's lifecycle manager)."""
    cli = node.create_client(ChangeState, f"/{target_node}/change_state")
    if not cli.wait_for_service(timeout_sec=10.0):
        return False
    fut = cli.call_async(ChangeState.Request(transition=Transition(id=transition)))
    rclpy.spin_until_future_complete(node, fut, timeout_sec=10.0)
    return bool(fut.done() and fut.result() and fut.result().success)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="bringup", description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", choices=("double", "single"), default="double")
    ap.add_argument("--params", type=Path, help="YAML parameter file")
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
    ap.add_argument("--board-port", type=int, default=27000)
    ap.add_argument("--bridge-port", type=int, default=27001)
    ap.add_argument("--emulator-args", default="", help="extra hardware_emulator options")
    ap.add_argument("--pd", action="store_true", help="PD on y (kp, kd)")
    ap.add_argument("--kp", type=float, default=1000.0)
    ap.add_argument("--kd", type=float, default=60.0)
    ap.add_argument("--sensor-set", default="full", choices=("full", "no_spring", "positions"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--control-period", type=float, default=1e-3, help="[s], all nodes")
    ap.add_argument(
        "--actuation-delay",
        type=float,
        help="controller lead [s] for the sample-to-actuation delay "
        "(default: 0 in lockstep, two control periods in real time, as measured here)",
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
        "--no-evaluate",
        action="store_true",
        help="skip the comparison of the estimator with ground truth (faster)",
    )
    ap.add_argument("--trajectory-dir", type=Path, default=Path("out/trajectories"))
    ap.add_argument("--json", type=Path, help="write the summary as JSON")
    ap.add_argument("--record", type=Path, help="record the run into this bag directory")
    ap.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    ap.add_argument("--timeout", type=float, default=300.0, help="wall-clock limit [s]")
    a = ap.parse_args(argv)
    if a.initial_clearance is None:
        a.initial_clearance = a.clearance
    hardware = a.backend == "hardware"
    if a.actuation_delay is None:
        emulated_lockstep = "--lockstep" in a.emulator_args.split()
        realtime = (hardware and not emulated_lockstep) or (not hardware and a.mode == "realtime")
        a.actuation_delay = 2 * a.control_period if realtime else 0.0
    if hardware:
        a.mode = "realtime"  # a robot has no lockstep
        a.no_evaluate = True  # and no ground truth topic
    switches = {}
    for s in a.switch:
        h, c = s.split(":")
        switches[int(h)] = float(c)
    params = load_params(a.params) if a.params else default_params(a.model)
    model = HopperModel(params)
    for c in {a.clearance, *switches.values()}:
        ensure_trajectory(a.trajectory_dir, model, c, lambda s: print(f"bringup: {s}"))
    cfg = node_params(a)
    # Listeners the lockstep start waits for: joint_states the estimator and the recorder,
    # ground_truth the recorder and this bringup's watcher.
    if not hardware:
        cfg["sim"]["min_subscribers"] = 1 + int(bool(a.record))
        cfg["sim"]["min_truth_subscribers"] = int(bool(a.record)) + int(not a.no_evaluate)
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    # The watcher subscribes before any node starts: the simulator does not wait for it, and in
    # lockstep the first apex can come within a second of the start.
    rclpy.init()
    node = rclpy.create_node("hopper_bringup")
    w = Watcher(node, a.clearance, evaluate=not a.no_evaluate)
    w.switches = switches
    estimates = []
    if hardware:  # activate the bridge only once the estimator is publishing
        waiting = node.create_subscription(
            HopState, "hop_state", lambda m: estimates.append(1), qos_best_effort(10)
        )
    procs = {}
    recorder = None
    truth_log = None
    if hardware and not a.board_host:
        truth_log = Path(a.json or "out/bringup.json").with_suffix(".emulator.jsonl")
        truth_log.parent.mkdir(parents=True, exist_ok=True)
        procs["emulator"] = subprocess.Popen(
            [
                *executable("hopper_hardware", "hardware_emulator"),
                "--model",
                a.model,
                "--port",
                str(a.board_port),
                "--bridge-port",
                str(a.bridge_port),
                "--clearance",
                str(a.initial_clearance),
                "--seed",
                str(a.seed),
                "--period",
                str(a.control_period),
                "--hold-until-enabled",
                "--truth-log",
                str(truth_log),
                *([] if not a.params else ["--params", str(a.params)]),
                *a.emulator_args.split(),
            ],
            env=env,
        )
    if a.record:  # started before the graph, so that the first messages are kept
        recorder = subprocess.Popen(
            [
                *executable("hopper_bringup", "record"),
                "--out",
                str(a.record),
                "--storage",
                a.storage,
                "--counts",
                str(a.record) + ".counts.json",
            ],
            env=env,
            stdout=subprocess.PIPE,
            text=True,
        )
        line = recorder.stdout.readline()
        if not line.startswith("record: writing"):
            print(f"bringup: recorder failed to start: {line}", file=sys.stderr)
            return 1
        time.sleep(1.0)  # discovery of the recorder's subscriptions
    if a.composed:
        procs["sim"] = subprocess.Popen(
            [
                *executable("hopper_bringup", "composed"),
                "--config",
                json.dumps(cfg),
                "--backend",
                a.backend,
            ],
            env=env,
        )
    else:
        for name, (pkg, exe) in NODES.items():
            if hardware and name == "sim":
                pkg, exe = BRIDGE
            procs[name] = subprocess.Popen([*executable(pkg, exe), *ros_args(cfg[name])], env=env)
    if hardware:
        ok_cfg = change_state(node, "hopper_bridge", Transition.TRANSITION_CONFIGURE)
        t_wait = time.monotonic()
        while not estimates and time.monotonic() - t_wait < 30.0:
            rclpy.spin_once(node, timeout_sec=0.05)
        time.sleep(0.5)  # the controller's first hop_state too
        ok_act = ok_cfg and change_state(node, "hopper_bridge", Transition.TRANSITION_ACTIVATE)
        node.destroy_subscription(waiting)
        up = bool(estimates)
        print(f"bringup: bridge configured {ok_cfg}, estimator up {up}, active {ok_act}")
        if not ok_act:
            a.timeout = 0.0  # fall through to the shutdown below, reported as failed
    t0 = time.monotonic()
    ok = True
    done_switch = set()
    try:
        while w.apexes < a.hops + 1 or max(w.hops, default=0) < a.hops:
            rclpy.spin_once(node, timeout_sec=0.1)
            for h, c in switches.items():
                if h not in done_switch and max(w.hops, default=0) >= h:
                    done_switch.add(h)
                    r1 = set_param(node, "hopper_controller", "clearance", c)
                    r2 = set_param(node, "hopper_monitor", "target_clearance", c)
                    print(f"bringup: hop {h}: target clearance -> {c} m ({r1 and r2})")
            dead = {n: p.returncode for n, p in procs.items() if p.poll() is not None}
            if dead:
                print(f"bringup: node(s) exited early: {dead}", file=sys.stderr)
                ok = False
                break
            if time.monotonic() - t0 > a.timeout:
                print(f"bringup: timeout after {a.timeout} s ({w.apexes} apexes)", file=sys.stderr)
                ok = False
                break
        for _ in range(5):  # let the last Poincare report arrive
            rclpy.spin_once(node, timeout_sec=0.05)
    finally:
        wall = time.monotonic() - t0
        codes = {}
        if hardware and procs.get("sim") and procs["sim"].poll() is None:
            change_state(node, "hopper_bridge", Transition.TRANSITION_DEACTIVATE)  # motor off
        emulator = procs.pop("emulator", None)
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        if emulator is not None:  # the board goes last, after the bridge has disabled it
            procs["emulator"] = emulator
            for p in procs.values():
                try:
                    p.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    pass
            if emulator.poll() is None:
                emulator.send_signal(signal.SIGINT)
        for n, p in procs.items():
            try:
                codes[n] = p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                codes[n] = "killed"
        if recorder is not None:  # last, after the nodes have stopped publishing
            time.sleep(0.5)
            recorder.send_signal(signal.SIGINT)
            try:
                codes["recorder"] = recorder.wait(timeout=20)
                print(recorder.stdout.read(), end="")
            except subprocess.TimeoutExpired:
                recorder.kill()
                codes["recorder"] = "killed"
        node.destroy_node()
        rclpy.try_shutdown()
    # A node that had to force its exit after the run (a stalled executor at shutdown, see
    # node_util) is reported, not counted as a failed run.
    forced = sorted(n for n, c in codes.items() if c == FORCED_EXIT)
    if forced:
        print(f"bringup: warning: forced exit at shutdown: {forced}", file=sys.stderr)
    failed = {n: c for n, c in codes.items() if c not in (0, -signal.SIGINT, FORCED_EXIT)}
    if truth_log is not None and truth_log.exists():  # the emulator's true apexes
        for line in truth_log.read_text().splitlines():
            apex = json.loads(line)
            w._true_apex[apex["hop"]] = apex["clearance"]
    summary = w.summary()
    summary.update(
        model=a.model,
        clearance=a.clearance,
        mode=a.mode,
        backend=a.backend,
        composed=a.composed,
        hops_requested=a.hops,
        wall_s=wall,
        exit_codes=codes,
        forced_exits=forced,
        ok=ok and not failed,
    )
    print(f"{'hop':>4} {'apex true [m]':>14} {'apex est [m]':>13} {'target':>7} {'peak F [N]':>11}")
    for r in summary["hops"]:
        tr = r.get("apex_clearance_true_m")
        print(
            f"{r['hop']:>4} {tr if tr is not None else float('nan'):>14.4f} "
            f"{r['apex_clearance_est_m']:>13.4f} {r['target_m']:>7.3f} "
            f"{r.get('peak_force_N', float('nan')):>11.1f}"
        )
    e = summary["estimator"]
    print(
        f"estimator: {100 * e['domain_agreement']:.2f} % of {e['samples_compared']} samples "
        f"in the true domain, touchdown delay max {1e3 * e['touchdown_delay_s_max']:.2f} ms"
    )
    if summary["poincare"]:
        p = summary["poincare"]
        print(
            f"poincare: hop {p['hop_index']}, max |lambda| {p['max_modulus']:.3f} "
            f"(valid {p['estimate_valid']}, {p['samples_used']} pairs), apex error "
            f"{1e3 * p['apex_error']:.1f} mm"
        )
    print(f"bringup: {'ok' if summary['ok'] else 'FAILED'} in {wall:.1f} s, exit codes {codes}")
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(summary, indent=1, default=_json_default))
    return 0 if summary["ok"] else 1


def _json_default(o):
    if isinstance(o, float) and math.isnan(o):
        return None
    return str(o)


if __name__ == "__main__":
    sys.exit(main())

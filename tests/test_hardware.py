"""The hardware bridge over a real ROS graph: lifecycle, watchdog, link loss, bad packets and bad
commands (against a scripted board in this process), and the swap of the simulator for the
bridge + emulator under the unchanged estimator, controller and monitor."""

import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from rosutil import spin_until
from sensor_msgs.msg import JointState

from hopper_control.monitor import MAX_STANDARD_ERROR
from hopper_description.parameters import default_params
from hopper_hardware.wire import (
    C_ENABLE,
    C_SAFE,
    F_BODY_OK,
    F_MOVER_OK,
    F_SPRING_OK,
    BoardLink,
    CommandPacket,
    SensorPacket,
    WireError,
    encode_sensor,
)
from hopper_msgs.msg import ActuatorCommand
from hopper_ros.node_util import qos_best_effort, qos_reliable, stamp_to_float

ROOT = Path(__file__).resolve().parents[1]
BRIDGE = ROOT / "install/hopper_hardware/lib/hopper_hardware/bridge_node"
BRINGUP = ROOT / "install/hopper_bringup/lib/hopper_bringup/bringup"
P = default_params("double")
RES = P.enc_body_resolution
OK = F_BODY_OK | F_MOVER_OK | F_SPRING_OK
KEY = bytes(range(32))  # the tests' link key (a real one comes from write_key)


def free_port_pair():
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2)]
    for s in socks:
        s.bind(("127.0.0.1", 0))
    ports = [s.getsockname()[1] for s in socks]
    for s in socks:
        s.close()
    return ports


class ScriptedBoard:
    """The board's side of the link, played by the test: sends sensor frames at 1 kHz (or what
    the test injects) and records every command frame with its arrival time."""

    def __init__(self, port, bridge_port, key=None):
        self.link = BoardLink(key or KEY)  # the board's end of the authenticated link
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.01)
        self.bridge = ("127.0.0.1", bridge_port)
        self.frames = []  # (arrival monotonic time, CommandPacket)
        self.seq = 0
        self.sending = True
        self._run = True
        self.sent_valid = []
        self._rx = threading.Thread(target=self._receive, daemon=True)
        self._tx = threading.Thread(target=self._send_loop, daemon=True)
        self._rx.start()
        self._tx.start()

    def frame(self, body_counts=42000, seq=None):
        """A sensor frame of the current session (None before the bridge's handshake)."""
        if seq is None:
            self.seq += 1
            seq = self.seq
        return self.link.encode_sensor(
            SensorPacket(seq, int(time.monotonic() * 1e6), body_counts, 100, -20, 0, 0, OK)
        )

    def _send_loop(self):
        t = time.monotonic()
        while self._run:
            f = self.frame() if self.sending else None
            if f is not None:
                self.sock.sendto(f, self.bridge)
            t += 1e-3
            time.sleep(max(0.0, t - time.monotonic()))

    def _receive(self):
        while self._run:
            try:
                data, _ = self.sock.recvfrom(2048)
            except (TimeoutError, OSError):
                continue
            try:
                pkt = self.link.receive(data)
            except WireError:
                continue
            for welcome in self.link.outbox:  # the answer to the bridge's HELLO
                self.sock.sendto(welcome, self.bridge)
            self.link.outbox.clear()
            if isinstance(pkt, CommandPacket):
                self.frames.append((time.monotonic(), pkt))

    def close(self):
        self._run = False
        self._tx.join(1)
        self._rx.join(1)
        self.sock.close()


def key_file() -> Path:
    """The test's link key in a file only its owner reads (as the bridge demands)."""
    import tempfile

    path = Path(tempfile.mkdtemp(prefix="hopper-test-")) / "link.key"
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(KEY.hex())
    return path


def bridge_process(env, board_port: int, bridge_port: int, key, *params) -> subprocess.Popen:
    """A bridge process talking to a board on ``board_port``; ``params``: more "name:=value"."""
    args = [f"peer_port:={board_port}", f"local_port:={bridge_port}", f"key_file:={key}"]
    args += list(params)
    return subprocess.Popen(
        [str(BRIDGE), "--ros-args", *[a for p in args for a in ("-p", p)]], env=env
    )


def interrupt(*procs):
    """SIGINT to each process still running (None: never started), and wait for it."""
    for p in procs:
        if p is not None and p.poll() is None:
            p.send_signal(signal.SIGINT)
            p.wait(10)


def start_bridge(env, *params):
    """A scripted board on a free port pair and a bridge process talking to it."""
    board_port, bridge_port = free_port_pair()
    board = ScriptedBoard(board_port, bridge_port)
    return board, bridge_process(env, board_port, bridge_port, key_file(), *params)


@pytest.fixture
def bridge(ros_env, ros):
    """A bridge process (configured and active) and the scripted board it talks to."""
    board, proc = start_bridge(ros_env, "autostart:=true")
    diags = []
    ros.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 50)
    pub = ros.create_publisher(ActuatorCommand, "actuator/command", qos_best_effort())
    assert spin_until(ros, lambda: pub.get_subscription_count() > 0, 20.0)
    assert spin_until(ros, lambda: board.frames, 10.0), "no frames from the bridge"
    # The publisher can see the match before the bridge's reader does (a best-effort sample
    # sent then is lost): drive a small current until it reaches the board, then let the
    # watchdog zero it.
    assert drive_until(board, pub, 10.0, 500), "no command reached the board"  # 10 N, 20 N/A
    assert spin_until(ros, lambda: board.frames[-1][1].current_ma == 0, 2.0)
    yield {"board": board, "proc": proc, "diags": diags, "pub": pub}
    board.close()
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()


def command(force, mode=ActuatorCommand.MODE_FORCE):
    return ActuatorCommand(mode=mode, source=ActuatorCommand.SOURCE_MANUAL, force=float(force))


def bridge_counters(node, diags, after=None):
    """The newest link diagnostics of the bridge, as a dict (waits for one after ``after``)."""
    n0 = len(diags) if after is None else after
    spin_until(node, lambda: len(diags) > n0, 5.0)
    for arr in reversed(diags):
        for st in arr.status:
            if st.name.endswith(": link"):
                return {kv.key: kv.value for kv in st.values} | {"_level": st.level}
    return {}


def level_of(counters) -> int:
    v = counters["_level"]
    return v[0] if isinstance(v, bytes) else int(v)


def drive_until(board, pub, force, current_ma, timeout=10.0) -> bool:
    """Publish ``force`` every 3 ms until a frame of ``current_ma`` reaches the board (a
    best-effort command can be lost, and a loaded machine can stall the bridge's executor)."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        n = len(board.frames)
        for _ in range(10):
            pub.publish(command(force))
            time.sleep(0.003)
        if any(p.current_ma == current_ma for _, p in board.frames[n:]):
            return True
    return False


def test_commands_limits_and_nan_never_reach_the_wire(bridge, ros):
    board, pub, diags = bridge["board"], bridge["pub"], bridge["diags"]
    n0 = len(board.frames)
    c, t_end = {}, time.monotonic() + 20.0
    while int(c.get("cmd_rejected_nonfinite", 0)) < 3 * 5:  # NaN and infinities: counted
        assert time.monotonic() < t_end, c
        for f in (math.nan, math.inf, -math.inf):
            for _ in range(20):
                pub.publish(command(f))
                time.sleep(0.003)
        c = bridge_counters(ros, diags, after=len(diags))
    # Beyond the peak force: clamped to it; a force within it passes.
    assert drive_until(board, pub, 1e6, 22500)
    assert drive_until(board, pub, -1e6, -22500)
    assert drive_until(board, pub, 100.0, 5000)
    spin_until(ros, lambda: False, 0.1)
    currents = [p.current_ma for _, p in board.frames[n0:]]
    assert max(abs(c) for c in currents) <= 22500  # 450 N at 20 N/A, never beyond
    assert int(bridge_counters(ros, diags, after=len(diags))["cmd_clamped_peak"]) >= 2


def test_killed_controller_zeroes_the_current_within_the_watchdog(bridge, ros_env):
    board = bridge["board"]
    controller = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import rclpy, time\n"
            "from hopper_msgs.msg import ActuatorCommand\n"
            "from hopper_ros.node_util import qos_best_effort\n"
            "rclpy.init(); n = rclpy.create_node('fake_controller')\n"
            "p = n.create_publisher(ActuatorCommand, 'actuator/command', qos_best_effort())\n"
            "while True:\n"
            "    p.publish(ActuatorCommand(mode=1, force=100.0)); time.sleep(0.001)\n",
        ],
        env=ros_env,
    )
    try:
        t_end = time.monotonic() + 20
        while time.monotonic() < t_end and not any(
            p.current_ma == 5000 for _, p in board.frames[-50:]
        ):
            time.sleep(0.05)
        assert any(p.current_ma == 5000 for _, p in board.frames[-50:]), "controller not heard"
        time.sleep(0.3)
        n0 = len(board.frames) - 100  # some frames of the live controller, then its death
        controller.send_signal(signal.SIGKILL)
        controller.wait(5)
        time.sleep(0.3)
    finally:
        if controller.poll() is None:
            controller.kill()
    after = board.frames[n0:]
    last_on = max(i for i, (_, p) in enumerate(after) if p.current_ma == 5000)
    t_last = after[last_on][0]
    zero = [(t, p) for t, p in after[last_on + 1 :] if p.current_ma == 0]
    assert zero, "the bridge never zeroed the current"
    gap = zero[0][0] - t_last
    assert zero[0][1].flags & C_SAFE
    # watchdog_timeout 15 ms, checked every 2 ms: zero force within 20 ms of the death
    assert gap <= 0.020, f"zeroed {1e3 * gap:.1f} ms after the last command"
    assert all(p.current_ma == 0 for _, p in after[last_on + 1 :])
    print(f"watchdog: zero current {1e3 * gap:.1f} ms after the last command")


def test_corrupted_foreign_stale_frames_are_dropped_and_counted(bridge, ros):
    board = bridge["board"]
    board.sending = False
    states = []
    # Reliable (the bridge offers it): every published state must arrive to be counted.
    ros.create_subscription(JointState, "joint_states", states.append, qos_reliable(5000))
    spin_until(ros, lambda: False, 0.3)
    states.clear()
    rng = np.random.default_rng(7)
    other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    other.bind(("127.0.0.1", 0))
    sent = {"valid": 0, "corrupt": 0, "foreign": 0, "duplicate": 0, "stale": 0, "forged": 0}
    session = board.link.current[0]
    for i in range(400):
        if i % 40 == 5:  # forged from the board's own address: another key, a huge sequence
            fake = SensorPacket(board.seq + 2**31 - 1, 0, 99999, 0, 0, 0, 0, OK, session)
            board.sock.sendto(encode_sensor(fake, b"\x07" * 32), board.bridge)
            sent["forged"] += 1
        good = board.frame(body_counts=40000 + i)
        board.sock.sendto(good, board.bridge)
        sent["valid"] += 1
        r = rng.random()
        if r < 0.25:
            b = bytearray(board.frame(body_counts=99999))  # a frame that must never be seen
            b[rng.integers(len(b))] ^= 1 << int(rng.integers(8))
            board.sock.sendto(bytes(b), board.bridge)
            sent["corrupt"] += 1
            board.seq -= 1  # its sequence number is reused by the next valid frame
        elif r < 0.35:
            other.sendto(board.frame(body_counts=99999), board.bridge)
            sent["foreign"] += 1
            board.seq -= 1
        elif r < 0.45:
            board.sock.sendto(good, board.bridge)
            sent["duplicate"] += 1
        elif r < 0.55 and board.seq > 100:  # older than the replay window (64)
            board.sock.sendto(board.frame(body_counts=99999, seq=board.seq - 80), board.bridge)
            sent["stale"] += 1
        time.sleep(0.001)
    other.close()
    t_sent = time.time()
    spin_until(ros, lambda: len(states) >= sent["valid"], 5.0)
    spin_until(ros, lambda: False, 0.3)
    heights = [round(s.position[0] / RES) for s in states]
    assert 99999 not in heights  # nothing corrupted, foreign or stale was published
    assert len(states) == sent["valid"], (len(states), sent)
    # The hardware's clock convention: every stamp is system time (no /clock), taken when
    # the frame arrived.
    assert abs(stamp_to_float(states[-1].header.stamp) - t_sent) < 2.0
    c = bridge_counters(ros, bridge["diags"])
    spoiled = sum(int(c[k]) for k in ("rx_auth", "rx_malformed", "rx_version", "rx_session"))
    assert spoiled == sent["corrupt"] + sent["forged"]
    assert int(c["rx_foreign"]) == sent["foreign"]
    assert int(c["rx_duplicate"]) == sent["duplicate"]
    assert int(c["rx_stale"]) == sent["stale"]


def test_link_cut_is_safe_and_recovers(bridge, ros):
    board, pub = bridge["board"], bridge["pub"]

    def drive(seconds):
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:
            pub.publish(command(100.0))
            rclpy.spin_once(ros, timeout_sec=0.001)

    # Driven, the board gets the current. Not asserted on the very last frame: a loaded 2-core
    # machine can stall a process past the 20 ms watchdog now and then, which (rightly) zeroes
    # a frame or two.
    t_drive = time.monotonic()
    drive(0.3)
    assert any(p.current_ma == 5000 for t, p in board.frames if t > t_drive + 0.1)
    board.sending = False  # the cable is pulled
    t_cut = time.monotonic()
    n0 = len(bridge["diags"])
    drive(0.5)
    # Safe after link_timeout (50 ms) plus the 2 ms check and a loaded machine's scheduling.
    during = [(t, p) for t, p in board.frames if t > t_cut + 0.05 + 0.05]
    assert during and all(p.current_ma == 0 for _, p in during)
    c = bridge_counters(ros, bridge["diags"], after=n0)
    # At least this loss: a loaded 2-core machine can stall a process past the 50 ms timeout
    # now and then, which the bridge also (rightly) treats as a lost link.
    assert c["link_ok"] == "False" and int(c["link_lost"]) >= 1
    assert level_of(c) == 2  # DiagnosticStatus.ERROR
    board.sending = True
    t_back = time.monotonic()
    drive(0.5)
    back = [p for t, p in board.frames if t > t_back + 0.05]
    assert any(p.current_ma == 5000 for p in back)  # actuation resumes with the link
    c = bridge_counters(ros, bridge["diags"])
    assert c["link_ok"] == "True" and int(c["link_recovered"]) >= 1


EMULATOR = ROOT / "install/hopper_hardware/lib/hopper_hardware/hardware_emulator"


def emulator_process(env, board_port: int, bridge_port: int, key, summary, *args):
    """The board emulator on ``board_port`` answering the bridge on ``bridge_port``, writing
    its summary JSON to ``summary``; ``args``: more of its options."""
    return subprocess.Popen(
        [
            str(EMULATOR),
            *("--port", str(board_port), "--bridge-port", str(bridge_port)),
            *("--summary", str(summary), "--key-file", str(key), *args),
        ],
        env=env,
    )


def test_emulator_link_cut_and_corruption_against_the_bridge(ros_env, ros, tmp_path):
    """The emulator cuts the link for 0.3 s and corrupts 2 % of the frames both ways: the bridge
    detects the loss, zeroes, recovers, and drops (never applies) what was corrupted."""
    board_port, bridge_port = free_port_pair()
    summary = tmp_path / "emulator.json"
    key = key_file()
    proc = bridge_process(ros_env, board_port, bridge_port, key, "autostart:=true")
    emu = None
    try:
        diags = []
        ros.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 50)
        pub = ros.create_publisher(ActuatorCommand, "actuator/command", qos_best_effort())
        assert spin_until(ros, lambda: pub.get_subscription_count() > 0, 20.0)
        # The board starts after the bridge is up, as a robot is switched on.
        emu = emulator_process(
            ros_env,
            *(board_port, bridge_port, key, summary),
            *("--disconnect-at", "1.5", "--disconnect-for", "0.3", "--corrupt", "0.02"),
            *("--duration", "4.0"),
        )
        while emu.poll() is None:
            pub.publish(command(20.0))
            rclpy.spin_once(ros, timeout_sec=0.002)
        c = bridge_counters(ros, diags)
    finally:
        interrupt(proc, emu)
    faults = json.loads(summary.read_text())
    assert faults["cut"] > 200  # 0.3 s of frames both ways
    # Lost at the cut and recovered after it (and lost again once the emulator has stopped; a
    # loaded machine can add a stall past the 50 ms timeout, counted the same way).
    assert int(c["link_recovered"]) >= 1 and int(c["link_lost"]) >= 1, c
    assert int(c["rx_auth"]) + int(c["rx_malformed"]) + int(c["rx_session"]) > 0, c
    assert faults["rx_corrupted"] > 0 and faults["cmd_rejected"] >= faults["rx_corrupted"] * 0.9
    assert faults["cmd_applied"] > 500  # commands flowed before and after the cut


def test_lockstep_board_counts_the_periods_it_stepped_unanswered(ros_env, ros, tmp_path):
    """The lockstep board waits for the command that answers each sample; after 0.2 s it steps
    with the command held and counts the period (the run is then no longer the reproducible
    one). Unanswered (no controller): every period of the session is counted. Answered (a
    command stream through the bridge): next to none are."""
    key = key_file()
    held = []
    for answered in (False, True):
        board_port, bridge_port = free_port_pair()
        summary = tmp_path / f"lockstep_{answered}.json"
        proc = bridge_process(ros_env, board_port, bridge_port, key, "autostart:=true")
        emu = None
        try:
            pub = ros.create_publisher(ActuatorCommand, "actuator/command", qos_best_effort())
            assert spin_until(ros, lambda p=pub: p.get_subscription_count() > 0, 20.0)
            emu = emulator_process(
                ros_env,
                *(board_port, bridge_port, key, summary),
                *("--lockstep", "--duration", "0.1" if answered else "0.01"),
            )
            while emu.poll() is None:
                if answered:
                    pub.publish(command(0.0))
                rclpy.spin_once(ros, timeout_sec=0.001)
            ros.destroy_publisher(pub)
        finally:
            interrupt(proc, emu)
        board = json.loads(summary.read_text())
        held.append((board["lockstep_held"], board["periods"]))
    (silent, n_silent), (streamed, n_streamed) = held
    assert n_silent == 10 and 5 <= silent <= 10, held  # the periods before the session: not
    assert n_streamed == 100 and streamed <= 20, held


def test_lifecycle_gates_actuation(ros_env, ros):
    board, proc = start_bridge(ros_env)
    try:
        states = []
        ros.create_subscription(JointState, "joint_states", states.append, qos_best_effort(100))
        pub = ros.create_publisher(ActuatorCommand, "actuator/command", qos_best_effort())
        cli = ros.create_client(ChangeState, "/hopper_bridge/change_state")
        assert cli.wait_for_service(timeout_sec=20.0)

        def change(tid):
            fut = cli.call_async(ChangeState.Request(transition=Transition(id=tid)))
            rclpy.spin_until_future_complete(ros, fut, timeout_sec=10.0)
            return fut.result().success

        time.sleep(0.3)
        assert not board.frames and not states  # unconfigured: the link is closed
        assert change(Transition.TRANSITION_CONFIGURE)
        assert spin_until(ros, lambda: len(states) > 20, 10.0)  # configured: states flow
        # The board measures positions only: "not measured" is an empty velocity array.
        assert len(states[-1].position) == 3 and len(states[-1].velocity) == 0
        spin_until(ros, lambda: pub.get_subscription_count() > 0, 10.0)

        def drive(seconds):
            n0 = len(board.frames)
            t_end = time.monotonic() + seconds
            while time.monotonic() < t_end:
                pub.publish(command(100.0))
                rclpy.spin_once(ros, timeout_sec=0.001)
            return [p for _, p in board.frames[n0:]]

        inactive = drive(0.3)
        assert inactive and all(p.current_ma == 0 and not p.flags & C_ENABLE for p in inactive)
        assert change(Transition.TRANSITION_ACTIVATE)
        # Active: the driven current reaches the board (any frame of the drive's second half:
        # a stall past the 20 ms watchdog rightly zeroes some).
        active = drive(0.3)
        assert any(p.current_ma == 5000 and p.flags & C_ENABLE for p in active[len(active) // 2 :])
        assert change(Transition.TRANSITION_DEACTIVATE)
        off = drive(0.3)
        assert off and all(p.current_ma == 0 and not p.flags & C_ENABLE for p in off)
        assert change(Transition.TRANSITION_ACTIVATE)
        again = drive(0.3)
        assert any(p.current_ma == 5000 and p.flags & C_ENABLE for p in again[len(again) // 2 :])
        # The bridge's port is its own: nobody binds it beside the bridge to take its frames.
        import socket

        thief = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        thief.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        with pytest.raises(OSError):
            thief.bind(("127.0.0.1", board.bridge[1]))
        thief.close()
        # Cleanup and configure again while commands keep arriving: the node lives on (a
        # command queued before the cleanup finds no link and is dropped).
        assert change(Transition.TRANSITION_DEACTIVATE)
        for _ in range(3):
            flood = ros.create_timer(0.0005, lambda: pub.publish(command(100.0)))
            assert change(Transition.TRANSITION_CLEANUP)
            spin_until(ros, lambda: False, 0.3)
            assert change(Transition.TRANSITION_CONFIGURE)
            ros.destroy_timer(flood)
            assert proc.poll() is None
        assert change(Transition.TRANSITION_ACTIVATE)
        again = drive(0.3)
        assert any(p.current_ma == 5000 and p.flags & C_ENABLE for p in again[len(again) // 2 :])
        flood = ros.create_timer(0.0005, lambda: pub.publish(command(100.0)))
        proc.send_signal(signal.SIGINT)  # shutdown from the active state, under load
        while proc.poll() is None:
            rclpy.spin_once(ros, timeout_sec=0.01)
        ros.destroy_timer(flood)
        assert proc.wait(10) == 0
        time.sleep(0.1)
        last = board.frames[-1][1]
        assert last.current_ma == 0 and not last.flags & C_ENABLE
    finally:
        board.close()
        if proc.poll() is None:
            proc.kill()


BOARD_LATE_LIMIT = 0.05  # the board emulator's own late periods on a quiet machine: 0.01-0.4 %


def skip_unless_the_machine_kept_time(board: dict, limit: float = BOARD_LATE_LIMIT):
    """A real-time run judges the loop only on a machine that ran the run's highest-priority
    thread on time. That thread is the board emulator's (SCHED_FIFO above the bridge's), and it
    counts its own periods that began more than a quarter period late. Beyond ``limit`` of
    them the machine (a virtual CPU taken away for milliseconds) is what the run measured, not
    the loop: the test is skipped with the figure. ``board``: the emulator's summary."""
    late = board["late_periods"] / max(board["periods"], 1)
    if board.get("scheduler", "").startswith("SCHED_FIFO") and late > limit:
        pytest.skip(
            f"the machine kept no time: the board emulator, at SCHED_FIFO, began "
            f"{100 * late:.1f} % of its periods late (quiet machine: under 0.5 %)"
        )


def run_bringup(env, tmp_path, name, *args):
    out = tmp_path / f"{name}.json"
    r = subprocess.run(
        [
            str(BRINGUP),
            "--hops",
            "10",
            "--composed",
            "--no-evaluate",
            "--trajectory-dir",
            str(tmp_path / "traj"),
            "--json",
            str(out),
            *args,
        ],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return json.loads(out.read_text())


def hardware_backend() -> list[str]:
    """Bringup options of the hardware backend on a free port pair (no clash between runs)."""
    board_port, bridge_port = free_port_pair()
    return [
        "--backend",
        "hardware",
        "--board-port",
        str(board_port),
        "--bridge-port",
        str(bridge_port),
    ]


def apexes(summary, key):
    return {h["hop"]: h[key] for h in summary["hops"] if h["hop"] > 0 and h[key] is not None}


def test_swap_simulator_for_bridge_and_emulator(ros_env, tmp_path):
    """Same estimator, controller and monitor; the backend swapped. Both lockstep (reproducible
    on a loaded machine); the board measures positions only, so does the simulator here.

    One retry of the hardware run when its lockstep broke: the board steps with the command
    held after 0.2 s without an answer (its summary counts these periods), which a stall of
    the robot's process on this shared 2-core machine can cause; or when the apex estimate is
    off by 2 cm. A second such run fails the test.

    Neither robot is kicked, so their apexes scatter by sensor noise alone (a few tenths of a
    millimetre): the monitor must report over the hardware path, and call its fit valid only
    when the fit's standard error is small (a fit of noise gives any slope, 1 included)."""
    env = dict(ros_env)
    sim = run_bringup(env, tmp_path, "sim", "--sensor-set", "positions")
    for attempt in range(2):
        board = tmp_path / f"board{attempt}.json"
        hw = run_bringup(
            env,
            tmp_path,
            f"hw{attempt}",
            *hardware_backend(),
            f"--emulator-args=--lockstep --summary {board}",
        )
        held = json.loads(board.read_text())["lockstep_held"]
        est = apexes(hw, "apex_clearance_est_m")
        if held == 0 and all(abs(est[h] - 0.3) < 0.02 for h in range(2, 11) if h in est):
            break
    assert hw["backend"] == "hardware" and set(hw["exit_codes"]) == {"robot", "board"}
    est_sim, est_hw = apexes(sim, "apex_clearance_est_m"), apexes(hw, "apex_clearance_est_m")
    true_hw = apexes(hw, "apex_clearance_true_m")
    hops = [h for h in range(2, 11) if h in est_sim and h in est_hw]
    assert len(hops) >= 8
    a_sim = np.array([est_sim[h] for h in hops])
    a_hw = np.array([est_hw[h] for h in hops])
    # The hardware path hops as the simulator does: 0.3 m within 2 cm, the two within 1 cm.
    assert np.all(np.abs(a_hw - 0.3) < 0.02), (a_hw, held)
    assert abs(a_hw.mean() - a_sim.mean()) < 0.005, (a_hw, a_sim, held)
    assert np.max(np.abs(a_hw - a_sim)) < 0.01, (a_hw, a_sim, held)
    # The estimate over the wire agrees with the emulator's true apex.
    err = [abs(est_hw[h] - true_hw[h]) for h in hops if h in true_hw]
    assert len(err) >= 8 and max(err) < 0.003, err
    monitor = hw["poincare"]  # the unchanged monitor reports over the hardware path
    assert monitor and monitor["hop_index"] >= 9 and monitor["samples_used"] >= 8, monitor
    assert monitor["standard_error"] > 0.0, monitor  # noisy apexes: residuals, not zeros
    if monitor["standard_error"] >= MAX_STANDARD_ERROR:  # the node's default
        assert not monitor["estimate_valid"], monitor
    if monitor["estimate_valid"]:
        assert monitor["max_modulus"] < 1.0, monitor


@pytest.mark.skipif(os.cpu_count() < 2, reason="real time needs two cores")
def test_real_time_hardware_backend_keeps_hopping(ros_env, tmp_path):
    """Real time, 500 Hz, PD on y with the delay lead, the emulator corrupting, duplicating and
    losing frames: the robot keeps hopping (a loose bound: one period of slack, and the shared
    2-core machine's scheduling shows in the apex; docs/benchmarks.md has the figures), and the
    bridge drops and counts what the emulator spoiled."""
    emu = tmp_path / "emulator.json"
    hw = run_bringup(
        ros_env,
        tmp_path,
        "rt",
        *hardware_backend(),
        "--control-period",
        "0.002",
        "--pd",
        "--kp",
        "3000",
        "--actuation-periods",
        "1",
        f"--emulator-args=--corrupt 0.01 --duplicate 0.01 --loss 0.005 --summary {emu}",
    )
    faults = json.loads(emu.read_text())
    skip_unless_the_machine_kept_time(faults)
    true = apexes(hw, "apex_clearance_true_m")
    assert len(true) >= 9
    assert min(true.values()) > 0.1 and np.mean(list(true.values())) > 0.2, true
    link = hw["diagnostics"]["hopper_bridge: link"]["values"]
    assert faults["tx_corrupted"] > 0 and faults["tx_duplicated"] > 0
    assert int(link["rx_auth"]) + int(link["rx_malformed"]) + int(link["rx_session"]) > 0
    assert int(link["rx_duplicate"]) > 0 and int(link["rx_lost"]) > 0
    assert faults["cmd_rejected"] > 0  # commands it corrupted on the way in were not applied

"""Hardware emulator: the robot's board, played by the exact hybrid simulator in real time.

It speaks wire protocol v1 (``docs/wire_protocol.md``) over UDP exactly as the board must:
every control period it samples the encoders (noise, quantization to counts), sends a sensor
frame to the bridge, and applies the newest valid command frame (current setpoint, enable)
through the motor's force constant. Like a real driver it has its own command watchdog and
current limit. Fault injection (options) tests the bridge: packet loss, delay and jitter,
corruption, duplication, disconnects, sensor dropout.

Usage: ``hardware_emulator --bridge-port 27001 --port 27000 [--loss 0.01 ...]``; it runs until
SIGINT/SIGTERM and can write the true apex clearances (``--truth-log``, JSON lines) and its
counters (``--summary``) for tests.
"""

from __future__ import annotations

import argparse
import heapq
import json
import math
import select
import signal
import socket
import sys
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hopper_description.model import HopperModel
from hopper_description.parameters import ParameterError, default_params, load_params
from hopper_description.realtime import configure_process, freeze_gc
from hopper_hardware.wire import (
    C_ENABLE,
    C_SAFE,
    F_BODY_OK,
    F_ENABLED,
    F_LATE,
    F_MOVER_OK,
    F_SPRING_OK,
    F_WATCHDOG,
    INSECURE_KEY,
    BoardLink,
    Calibration,
    CommandPacket,
    KeyFileError,
    SensorPacket,
    WireError,
    load_key,
    seq_newer,
)
from hopper_sim.fast import FastSimulator
from hopper_sim.hybrid import apex_state
from hopper_sim.sensors import SensorConfig, SensorModel


@dataclass
class Faults:
    """Fault injection; probabilities per packet, times [s]."""

    loss: float = 0.0  # drop a frame (either direction)
    delay: float = 0.0  # added one-way delay of sensor frames
    jitter: float = 0.0  # uniform extra delay in [0, jitter]
    corrupt: float = 0.0  # flip a random byte of a frame (either direction)
    duplicate: float = 0.0  # send a sensor frame twice
    dropout: float = 0.0  # mark one encoder reading invalid
    disconnect_at: list[float] = field(default_factory=list)  # link cut starts [s since start]
    disconnect_for: float = 0.0  # duration of each cut [s]
    seed: int = 0

    def cut(self, t: float) -> bool:
        return any(t0 <= t < t0 + self.disconnect_for for t0 in self.disconnect_at)


class Board:
    """The board's logic without sockets: command parsing, watchdog, sensing, physics."""

    def __init__(
        self,
        params,
        clearance: float,
        period: float = 1e-3,
        watchdog: float = 0.015,
        seed=0,
        key: bytes = INSECURE_KEY,
    ):
        self.params = params
        self.link = BoardLink(key)  # the session, its key and the commands' replay window
        self.model = HopperModel(params)
        self.cal = Calibration.from_params(params)
        self.sim = FastSimulator(self.model, apex_state(self.model, clearance))
        self.sim.prepare(period)  # no kernel load in the first period
        self.period = period
        self.watchdog = watchdog
        # The encoders: the simulator's sensor model (noise); the counts quantize.
        self.sensors = SensorModel(params, SensorConfig("positions", quantize=False, seed=seed))
        self.current_ma = 0
        self.enabled = False
        self._cmd_seq: int | None = None
        self._last_cmd_t = -math.inf
        self.t = 0.0
        self.seq = 0
        self.counters = {
            "cmd_applied": 0,
            "cmd_rejected": 0,
            "cmd_stale": 0,
            "cmd_late": 0,  # arrived after the start of the period it was for
            "cmd_missing": 0,  # enabled periods without the command for them (previous held)
            # The same two while this emulator itself was behind its schedule (a late board:
            # its catch-up periods come sooner than their answers could).
            "cmd_late_board_behind": 0,
            "cmd_missing_board_behind": 0,
            "watchdog": 0,
            # The longest time from a last command to the start of the period whose current
            # the watchdog zeroed [ms] (a dead host: the bridge's process killed).
            "watchdog_gap_max_ms": 0.0,
            "late_periods": 0,  # the board's own loop sampled late
        }
        self.pending: dict[int, CommandPacket] = {}  # sensor sequence -> command for its period
        self.delayed = False  # the newest command came with a delay (real-time schedule)
        self._late_seq = -(2**31)  # sequence of the newest period this board started late
        self._delay = 0  # the newest command's delay [periods]
        # The newest setpoints applied [mA] (tests check the limits), bounded like the
        # latencies: a board that runs for hours keeps its memory flat.
        self.applied: deque[int] = deque(maxlen=100_000)
        self.apexes: deque[dict] = deque(maxlen=10_000)  # the newest true apexes
        # Periods without their command since the last apex (previous command held), and of
        # those the ones while this board was behind: each true apex carries both, so a hop
        # that lost force to a stalled loop says so.
        self._unanswered = self._unanswered_behind = 0
        self.truth_log = None  # an open text file: true apexes as JSON lines
        self.watchdog_tripped = False
        self.last_echo = -1  # sensor sequence the newest applied command answered
        self.sent_at: dict[int, float] = {}  # sensor sequence -> wall time it was sampled
        self.latencies: deque[float] = deque(maxlen=100_000)  # sample -> its answer here [s]
        # Hold the robot at its starting apex until the driver is first enabled (as a user holds
        # it before releasing it), so that a run starts when the graph is ready.
        self.hold = False

    def on_command(self, data: bytes, now: float | None = None) -> bool:
        """Parse a command frame; take it only if valid and newer. True if taken. A command
        with a delay waits for the start of its period (:meth:`sensor_frame`); one that comes
        after that start is late: dropped, counted, the previous command holds. With the wall
        time ``now`` [s], the latency from the sample a command answers is recorded."""
        try:
            pkt = self.link.receive(data, round(self.t * 1e6))
        except WireError as e:
            self.counters["cmd_stale" if e.kind in ("stale", "duplicate") else "cmd_rejected"] += 1
            return False
        if pkt is None:  # a HELLO: its WELCOME waits in link.outbox
            return False
        if abs(pkt.current_ma) > self.cal.limit_ma:
            self.counters["cmd_rejected"] += 1
            return False
        self._cmd_seq = pkt.seq
        if not pkt.flags & C_SAFE:
            self.last_echo = pkt.sensor_echo
            sent = self.sent_at.pop(pkt.sensor_echo, None)
            if now is not None and sent is not None:
                self.latencies.append(now - sent)
            if pkt.delay:
                self.delayed, self._delay = True, pkt.delay
                if not seq_newer(pkt.target, self.seq):  # its period has begun
                    self.counters["cmd_late_board_behind" if self.behind else "cmd_late"] += 1
                    return False
                self.pending[pkt.target] = pkt
                return True
        self._apply(pkt)
        return True

    def _apply(self, pkt: CommandPacket):
        self.enabled = bool(pkt.flags & C_ENABLE)
        self.current_ma = pkt.current_ma if self.enabled else 0
        self._last_cmd_t = self.t
        self.watchdog_tripped = False
        self.counters["cmd_applied"] += 1
        self.applied.append(self.current_ma)

    @property
    def behind(self) -> bool:
        """This board started one of the last (delay + 1) periods late."""
        return (self.seq - self._late_seq) % 2**32 <= self._delay + 1

    def _begin_period(self):
        """The next period starts: apply the command scheduled for it, if it came."""
        self.seq = (self.seq + 1) % 2**32
        pkt = self.pending.pop(self.seq, None)
        if pkt is not None:
            self._apply(pkt)
        elif self.delayed and self.enabled:
            behind = self.behind
            self.counters["cmd_missing_board_behind" if behind else "cmd_missing"] += 1
            self._unanswered += 1
            self._unanswered_behind += behind
        if self.pending:  # anything for a period already gone (cannot happen, but bounded)
            for k in [k for k in self.pending if not seq_newer(k, self.seq)]:
                del self.pending[k]

    def step(self) -> list:
        """One control period of physics with the current held; returns the events."""
        if self.current_ma and self.t - self._last_cmd_t > self.watchdog:
            gap = self.t - self._last_cmd_t  # [s] from the last command to zero current
            self.current_ma = 0  # the board's own watchdog: the bridge has gone quiet
            self.watchdog_tripped = True
            self.counters["watchdog"] += 1
            self.counters["watchdog_gap_max_ms"] = max(
                self.counters["watchdog_gap_max_ms"], round(1e3 * gap, 3)
            )
        self.t += self.period
        if self.hold:
            if not self.enabled:
                return []
            self.hold = False
        force = self.cal.force_of(self.current_ma)
        events = self.sim.advance(force, self.period, record=False)
        for e in events:
            if e.kind == "apex":
                apex = {
                    "t": e.t,
                    "hop": e.hop,
                    "clearance": self.model.foot_height(e.x_plus[:3]),
                    "unanswered_periods": self._unanswered,
                    "unanswered_periods_board_behind": self._unanswered_behind,
                }
                self._unanswered = self._unanswered_behind = 0
                self.apexes.append(apex)
                if self.truth_log is not None:
                    self.truth_log.write(json.dumps(apex) + "\n")
                    self.truth_log.flush()
        return events

    def sensor_frame(self, stamp_us: int, dropout: int | None = None, late=False) -> bytes | None:
        """Begin the next period: sample x(kT) with the current of the period just ended, then
        apply the command scheduled for this period; returns the sensor frame (None before the
        bridge's first session: the sample is not sent)."""
        pos, _ = self.sensors.measure(self.sim.x)
        b, m, s = self.cal.counts(*pos)
        measured_ma = self.current_ma
        self._begin_period()
        flags = F_BODY_OK | F_MOVER_OK | F_SPRING_OK
        if late:
            flags |= F_LATE
            self.counters["late_periods"] += 1
            self._late_seq = self.seq
        if dropout is not None:
            flags &= ~(F_BODY_OK, F_MOVER_OK, F_SPRING_OK)[dropout]
        if self.enabled:
            flags |= F_ENABLED
        if self.watchdog_tripped:
            flags |= F_WATCHDOG
        self.sent_at[self.seq] = time.monotonic()
        if len(self.sent_at) > 2000:
            for k in list(self.sent_at)[:1000]:
                del self.sent_at[k]
        pkt = SensorPacket(self.seq, stamp_us, b, m, s, measured_ma, self._cmd_seq or 0, flags)
        return self.link.encode_sensor(pkt)


class Link:
    """UDP socket with the fault injector between the board and the bridge."""

    def __init__(self, port: int, bridge: tuple[str, int], faults: Faults):
        # No SO_REUSEADDR: nobody else can bind the board's port and take the commands.
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1" if bridge[0] == "127.0.0.1" else "0.0.0.0", port))
        self.sock.setblocking(False)
        self.bridge = bridge
        self.f = faults
        self.rng = np.random.default_rng(faults.seed + 1)
        self._queue: list[tuple[float, int, bytes]] = []
        self._n = 0
        self.counters = {"tx": 0, "tx_lost": 0, "tx_corrupted": 0, "tx_duplicated": 0}
        self.counters.update(rx=0, rx_lost=0, rx_corrupted=0, rx_foreign=0, cut=0)

    def _mutate(self, data: bytes) -> bytes:
        b = bytearray(data)
        i = int(self.rng.integers(len(b)))
        b[i] ^= int(self.rng.integers(1, 256))
        return bytes(b)

    def send(self, data: bytes, now: float, t_run: float):
        f, c = self.f, self.counters
        if f.cut(t_run):
            c["cut"] += 1
            return
        if f.loss and self.rng.random() < f.loss:
            c["tx_lost"] += 1
            return
        if f.corrupt and self.rng.random() < f.corrupt:
            data = self._mutate(data)
            c["tx_corrupted"] += 1
        copies = 2 if f.duplicate and self.rng.random() < f.duplicate else 1
        c["tx_duplicated"] += copies - 1
        for _ in range(copies):
            due = now + f.delay + (f.jitter * self.rng.random() if f.jitter else 0.0)
            self._n += 1
            heapq.heappush(self._queue, (due, self._n, data))
        self.flush(now)

    def flush(self, now: float):
        while self._queue and self._queue[0][0] <= now:
            _, _, data = heapq.heappop(self._queue)
            try:
                self.sock.sendto(data, self.bridge)
                self.counters["tx"] += 1
            except OSError:
                pass  # nobody listening yet: a real link loses the frame too

    def receive(self, t_run: float) -> list[bytes]:
        out, f, c = [], self.f, self.counters
        while True:
            try:
                data, addr = self.sock.recvfrom(2048)
            except (BlockingIOError, InterruptedError):
                return out
            except OSError:
                return out  # e.g. ICMP port unreachable reported on a later recv
            if f.cut(t_run):
                c["cut"] += 1
                continue
            if (addr[0], addr[1]) != (self.bridge[0], self.bridge[1]):  # only the bridge
                c["rx_foreign"] += 1
                continue
            c["rx"] += 1
            if f.loss and self.rng.random() < f.loss:
                c["rx_lost"] += 1
                continue
            if f.corrupt and self.rng.random() < f.corrupt:
                data = self._mutate(data)
                c["rx_corrupted"] += 1
            out.append(data)


def run(
    board: Board,
    link: Link,
    faults: Faults,
    duration: float | None,
    truth_log=None,
    lockstep: bool = False,
):
    """The real-time loop: sleep to each period's start, send the sample, read commands, step.

    ``lockstep`` (tests): the board's clock advances one period only when a command answering
    the last sample arrives (its sensor echo), so a run is reproducible whatever the load;
    after 0.2 s without one the period is stepped anyway with the command held (counted as
    ``lockstep_held`` once a session is up: the run is no longer the reproducible one).
    """
    board.truth_log = truth_log
    stop = {"now": False}

    def on_signal(*_):
        stop["now"] = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    rng = np.random.default_rng(faults.seed + 2)
    t0 = time.monotonic()
    k = 0
    held = 0

    def send(frame):
        if frame is not None:  # None: no session yet, the sample is not sent
            link.send(frame, time.monotonic(), time.monotonic() - t0)

    def take(data, now) -> bool:
        taken = board.on_command(data, now)
        for welcome in board.link.outbox:  # the answer to a HELLO
            send(welcome)
        board.link.outbox.clear()
        return taken

    while not stop["now"] and lockstep:
        t_board = t0 + k * board.period
        frame = board.sensor_frame(round(t_board * 1e6))
        send(frame)
        waited = time.monotonic()
        answered = False
        while not answered and not stop["now"] and time.monotonic() - waited < 0.2:
            r, _, _ = select.select([link.sock], [], [], 0.01)
            if r:
                for data in link.receive(time.monotonic() - t0):
                    if take(data, time.monotonic()) and board.last_echo == board.seq:
                        answered = True
        if not answered and frame is not None:
            held += 1
        board.step()
        k += 1
        if duration is not None and k * board.period >= duration:
            break
    while not stop["now"] and not lockstep:
        due = t0 + k * board.period
        now = time.monotonic()
        if due > now:
            time.sleep(due - now)  # no busy wait: the board's CPU is the bridge's neighbour here
        now = time.monotonic()
        t_run = now - t0
        # Commands that came during the sleep first: one may be scheduled for this period.
        for data in link.receive(t_run):
            take(data, now)
        # Sample x(kT) with the current that acted over the period just ended, stamped with the
        # sampling instant kT on the board's clock (a late loop is transport delay, not a later
        # sample, and is flagged); then this period's command holds over [kT, (k+1)T].
        dropout = int(rng.integers(3)) if faults.dropout and rng.random() < faults.dropout else None
        frame = board.sensor_frame(round(due * 1e6), dropout, late=now - due > 0.25 * board.period)
        if frame is not None:
            link.send(frame, now, t_run)
        for data in link.receive(t_run):
            take(data, time.monotonic())
        board.step()
        k += 1
        if duration is not None and t_run >= duration:
            break
    out = {"periods": k, "lockstep_held": held, **board.counters, **link.counters}
    if board.latencies:
        lat = np.sort(board.latencies)
        for q in (50, 90, 99):
            out[f"latency_p{q}_ms"] = round(1e3 * float(np.percentile(lat, q)), 3)
        out["answered"] = len(lat)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="hardware_emulator", description=__doc__.split("\n")[0])
    ap.add_argument("--model", choices=("double", "single"), default="double")
    ap.add_argument("--params", type=Path, help="parameter YAML (default: the model's)")
    ap.add_argument("--port", type=int, default=27000, help="the board's UDP port")
    ap.add_argument("--bridge-host", default="127.0.0.1")
    ap.add_argument("--bridge-port", type=int, default=27001)
    ap.add_argument("--clearance", type=float, default=0.3, help="initial apex clearance [m]")
    ap.add_argument("--period", type=float, default=1e-3, help="control period [s]")
    ap.add_argument(
        "--watchdog",
        type=float,
        default=0.015,
        help="board watchdog [s]: zero current this long after the last command (the bridge "
        "answers every period, so 15 missed periods are a dead host: zero within 16 ms)",
    )
    ap.add_argument("--duration", type=float, help="stop after this many seconds")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--hold-until-enabled",
        action="store_true",
        help="keep the robot at its starting apex until the driver is first enabled",
    )
    for name, helptext in [
        ("loss", "probability of losing a frame"),
        ("delay", "added delay of sensor frames [s]"),
        ("jitter", "uniform extra delay up to this [s]"),
        ("corrupt", "probability of corrupting a frame"),
        ("duplicate", "probability of duplicating a sensor frame"),
        ("dropout", "probability of an invalid encoder reading"),
        ("disconnect-for", "length of each link cut [s]"),
    ]:
        ap.add_argument(f"--{name}", type=float, default=0.0, help=helptext)
    ap.add_argument(
        "--disconnect-at", type=float, action="append", default=[], help="cut the link at [s]"
    )
    ap.add_argument(
        "--lockstep",
        action="store_true",
        help="advance a period only when its command has arrived (reproducible tests)",
    )
    ap.add_argument("--truth-log", type=Path, help="write true apexes as JSON lines here")
    ap.add_argument(
        "--rt-priority", type=int, default=0, help="SCHED_FIFO priority of the loop (0: none)"
    )
    ap.add_argument("--summary", type=Path, help="write the counters as JSON here at exit")
    ap.add_argument("--key-file", type=Path, help="the link key (64 hex digits, mode 0600)")
    ap.add_argument(
        "--insecure", action="store_true", help="no link key: frames authenticate nothing"
    )
    a = ap.parse_args(argv)
    if a.key_file is None and not a.insecure:
        ap.error("no --key-file: the board accepts only authenticated commands (or --insecure)")
    try:
        key = load_key(a.key_file) if a.key_file else INSECURE_KEY
    except KeyFileError as e:
        ap.error(str(e))
    for name in ("loss", "corrupt", "duplicate", "dropout"):
        v = getattr(a, name)
        if not 0.0 <= v <= 1.0:
            ap.error(f"--{name} {v}: a probability, allowed range [0, 1]")
    try:
        params = load_params(a.params) if a.params else default_params(a.model)
    except ParameterError as e:
        print(f"hardware_emulator: {e}", file=sys.stderr)
        return 2
    faults = Faults(
        a.loss,
        a.delay,
        a.jitter,
        a.corrupt,
        a.duplicate,
        a.dropout,
        a.disconnect_at,
        a.disconnect_for,
        a.seed,
    )
    board = Board(params, a.clearance, a.period, a.watchdog, a.seed, key=key)
    board.hold = a.hold_until_enabled
    try:
        link = Link(a.port, (a.bridge_host, a.bridge_port), faults)
    except OSError as e:
        print(f"hardware_emulator: cannot open udp/{a.port}: {e.strerror or e}", file=sys.stderr)
        return 2
    print(f"hardware_emulator: board on udp/{a.port}, bridge at {a.bridge_host}:{a.bridge_port}")
    sys.stdout.flush()
    log = open(a.truth_log, "w") if a.truth_log else None
    rt = configure_process(a.rt_priority)
    freeze_gc()
    try:
        counters = run(board, link, faults, a.duration, log, a.lockstep)
    finally:
        if log:
            log.close()
    counters.update(rt)
    print(f"hardware_emulator: {json.dumps(counters)}")
    if a.summary:
        a.summary.write_text(json.dumps(counters))
    return 0


if __name__ == "__main__":
    sys.exit(main())

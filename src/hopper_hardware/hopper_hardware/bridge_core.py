"""The hardware bridge's logic without ROS: packet checks, force -> current, limits, watchdog.

:class:`BridgeCore` is fed raw datagrams and force commands with the time they arrived and
returns what to publish and what to put on the wire. Every rejected packet and every limited
command is counted in ``counters`` (the node reports them on ``/diagnostics``). Safety rules:

- nothing but a finite setpoint within the (thermally derated) peak current is ever encoded;
- the setpoint is zero whenever the bridge is inactive, the link is lost, or no command came
  for ``watchdog_timeout`` [s];
- only frames from the configured peer whose tag verifies under the session key (wire v3:
  :class:`hopper_hardware.wire.BridgeLink`), of this protocol version and new to the replay
  window are used; without a session (before the handshake) nothing is sent but HELLOs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hopper_description.actuator import NONFINITE, OK, ActuatorLimits
from hopper_hardware.wire import (
    C_ENABLE,
    C_SAFE,
    F_BODY_OK,
    F_LATE,
    F_MOVER_OK,
    F_SPRING_OK,
    INSECURE_KEY,
    BridgeLink,
    Calibration,
    CommandPacket,
    WireError,
)

COUNTERS = (
    "rx_packets",
    "rx_foreign",  # from an address other than the peer
    "rx_malformed",
    "rx_auth",  # the tag did not verify: forged, corrupted, another key
    "rx_session",  # of no current session (an old one: a replay)
    "rx_handshake",  # a WELCOME to no HELLO of ours
    "rx_version",
    "rx_wrong_type",
    "rx_stale",  # older than the replay window
    "rx_duplicate",  # seen already (a replay inside the window)
    "rx_lost",  # sequence gaps
    "sensor_dropout",  # a channel the board marks invalid
    "samples_superseded",  # a newer sample followed before it could be answered in time
    "commands",
    "cmd_rejected_nonfinite",
    "cmd_clamped_peak",
    "cmd_derated_thermal",
    "cmd_unmatched",
    "board_late",
    "cmd_ignored_inactive",
    "watchdog_zeroed",
    "link_lost",
    "link_recovered",
    "sessions",  # handshakes completed
    "tx_hello",
    "tx_packets",
)


@dataclass
class BridgeConfig:
    peer_host: str = "127.0.0.1"
    peer_port: int = 27000  # the board's port
    watchdog_timeout: float = 0.015  # [s] zero the current when commands stop this long
    link_timeout: float = 0.05  # [s] no sensor frame this long: link lost
    keepalive_period: float = 0.01  # [s] zero frames while idle or in the safe state
    hello_period: float = 0.1  # [s] HELLOs while there is no session or the link is lost
    spring_sensor: bool = True  # the board measures the series-spring deflection
    # The board applies the answer to sample k at the start of period k + delay (wire v2): a
    # constant actuation delay the controller knows; 0 = as soon as it arrives (lockstep).
    actuation_delay_periods: int = 2
    period: float = 1e-3  # [s] the board's sample period


@dataclass
class Sample:
    """One accepted sensor frame in SI units."""

    stamp: float  # [s] on the bridge's clock, mapped from the board's
    positions: tuple[float, float, float]  # (z_b, y, delta) [m], NaN if invalid
    force: float  # measured motor force [N]
    flags: int
    seq: int


class BridgeCore:
    """``key``: the link key (:func:`hopper_hardware.wire.load_key`); the default, the public
    insecure key, authenticates nothing (``authenticated`` is False)."""

    def __init__(self, params, cfg: BridgeConfig | None = None, key: bytes = INSECURE_KEY):
        self.cfg = cfg or BridgeConfig()
        self.link = BridgeLink(key)
        self.authenticated = key != INSECURE_KEY
        self._last_hello = -math.inf
        self.cal = Calibration.from_params(params)
        self.limits = ActuatorLimits(params)  # NaN, peak and thermal limits of every command
        self.counters = dict.fromkeys(COUNTERS, 0)
        self.active = False  # lifecycle: actuation allowed
        self.link_ok = False
        self._last_rx = -math.inf
        self._last_cmd = -math.inf
        self._last_tx = -math.inf
        self._rx_seq: int | None = None  # newest accepted sensor sequence
        self._offset: float | None = None  # bridge clock - board clock [s] (minimum seen)
        self._last_board = -math.inf  # newest board stamp [s]
        self.setpoint_ma = 0  # last setpoint put on the wire
        self.last_cmd_echo = 0
        self.last_flags = 0
        self.latency_samples: list[float] = []  # command send -> echoed by the board [s]
        self._sent_at: dict[int, float] = {}
        # Published stamp [10 us] -> sensor sequence (10 us: a stamp that went through a
        # message and back may differ in its last microsecond; samples are a period apart).
        self._seq_of_stamp: dict[int, int] = {}

    def answerable(self, sample: Sample, now: float) -> bool:
        """Whether an answer to ``sample`` begun at ``now`` [s] (bridge clock) still acts in
        time: the board applies it at the start of period k + actuation_delay_periods, so its
        age must leave a period for the answer to be computed and carried."""
        return now - sample.stamp < (self.cfg.actuation_delay_periods - 1) * self.cfg.period

    # -- receive ---------------------------------------------------------------------------
    def receive(self, data: bytes, addr, now: float) -> Sample | None:
        """A datagram from ``addr`` = (host, port) at bridge time ``now`` [s]."""
        c = self.counters
        if (addr[0], addr[1]) != (self.cfg.peer_host, self.cfg.peer_port):
            c["rx_foreign"] += 1
            return None
        session = self.link.session
        try:
            pkt = self.link.receive(data)
        except WireError as e:
            c["rx_" + e.kind] += 1
            return None
        if pkt is None:  # a WELCOME: a new session (the board's frames start anew)
            c["sessions"] += 1
            self._rx_seq = None
            return None
        if session != self.link.session:
            self._rx_seq = None
        c["rx_lost"] += self.link.lost
        if self._rx_seq is None or pkt.seq > self._rx_seq:
            self._rx_seq = pkt.seq
        c["rx_packets"] += 1
        board = 1e-6 * pkt.stamp_us
        if not self.link_ok:
            if self._last_rx > -math.inf:
                c["link_recovered"] += 1
            self.link_ok = True
        if board < self._last_board:
            self._offset = None  # the board's clock went back (a reboot): learn it again
        self._last_board = board
        self._last_rx = now
        # The smallest (arrival - board stamp) is the fixed clock offset plus the least delay:
        # stamps mapped with it carry the board's timing, not the network jitter.
        # Learned while inactive only: while the motor is driven the mapping stays fixed, so
        # consecutive samples keep the board's exact spacing (a mapping that moved while active
        # would shift or compress the time since touchdown the controller plays against).
        if self._offset is None or (not self.active and now - board < self._offset):
            self._offset = now - board
        ok = pkt.flags & F_BODY_OK and pkt.flags & F_MOVER_OK
        if not ok or (self.cfg.spring_sensor and not pkt.flags & F_SPRING_OK):
            c["sensor_dropout"] += 1
        sent = self._sent_at.pop(pkt.cmd_echo, None)
        if sent is not None:
            self.latency_samples.append(now - sent)
            if len(self.latency_samples) > 100_000:
                del self.latency_samples[:50_000]
        self.last_cmd_echo = pkt.cmd_echo
        self.last_flags = pkt.flags
        if pkt.flags & F_LATE:
            c["board_late"] += 1
        stamp = board + self._offset
        self._seq_of_stamp[round(stamp * 1e5)] = pkt.seq
        if len(self._seq_of_stamp) > 512:
            for k in list(self._seq_of_stamp)[:256]:
                del self._seq_of_stamp[k]
        return Sample(
            stamp,
            self.cal.positions(pkt),
            self.cal.force_of(pkt.current_ma),
            pkt.flags,
            pkt.seq,
        )

    # -- command ---------------------------------------------------------------------------
    def command(
        self, force: float, now: float, safe: bool = False, answers: float | None = None
    ) -> bytes:
        """A force command [N] from the controller: the frame to send (always a safe one; None
        before the handshake).
        ``safe``: the controller's own safe-state command (not an answer to a sample);
        ``answers``: the stamp [s] of the sample it answers (the board applies it
        ``actuation_delay_periods`` after that sample); None: the newest sample."""
        c = self.counters
        echo = self._rx_seq or 0  # the sample it answers
        if answers is not None:
            k = round(answers * 1e5)
            seq = self._seq_of_stamp.get(k)
            if seq is None:  # a stamp on the edge of its 10 us bin
                seq = self._seq_of_stamp.get(k - 1, self._seq_of_stamp.get(k + 1))
            if seq is None:
                c["cmd_unmatched"] += 1  # not a sample we published: the newest one
            else:
                echo = seq
        c["commands"] += 1
        self.limits.advance(now)
        f = self.limits.limited(force)
        if self.limits.verdict != OK:
            c["cmd_" + self.limits.verdict] += 1
        if self.limits.verdict == NONFINITE:
            return self._frame(0, now, safe=True)
        self._last_cmd = now
        if not self.active:
            c["cmd_ignored_inactive"] += 1
            return self._frame(0, now, safe=safe, echo=echo)
        if not self.link_ok:
            return self._frame(0, now, safe=True)
        return self._frame(self.cal.current_ma_of(f), now, safe=safe, echo=echo)

    def tick(self, now: float) -> bytes | None:
        """Called often (every few ms): link and command watchdogs, the handshake; a frame to
        send or None."""
        if self.link_ok and now - self._last_rx > self.cfg.link_timeout:
            self.link_ok = False
            self.counters["link_lost"] += 1
        no_session = self.link.session is None
        if (no_session or not self.link_ok) and now - self._last_hello >= self.cfg.hello_period:
            self._last_hello = now  # a (new) session: the board may have rebooted
            self.counters["tx_hello"] += 1
            return self.link.hello(int(now * 1e6))
        if no_session:
            return None
        stale_cmd = now - self._last_cmd > self.cfg.watchdog_timeout
        if self.setpoint_ma != 0 and (stale_cmd or not self.link_ok or not self.active):
            if stale_cmd:
                self.counters["watchdog_zeroed"] += 1
            return self._frame(0, now, safe=True)
        if (stale_cmd or not self.link_ok) and now - self._last_tx > self.cfg.keepalive_period:
            return self._frame(0, now, safe=True)  # keep the board informed and its watchdog fed
        return None

    def safe_frame(self, now: float) -> bytes | None:
        """Zero current, driver disabled (deactivate, shutdown); None without a session."""
        self.active = False
        return self._frame(0, now, safe=True)

    @property
    def enabled(self) -> bool:
        return self.active and self.link_ok

    def _frame(self, current_ma: int, now: float, safe: bool = False, echo=None) -> bytes | None:
        """A command frame; ``echo``: the sample it answers (None: the newest), applied
        ``actuation_delay_periods`` after it unless ``safe`` (at once). None without a
        session (nothing reaches the board then, and nothing drives it)."""
        if self.link.session is None:
            return None
        self.limits.hold(self.cal.force_of(current_ma), now)  # the winding heats with what is sent
        self.setpoint_ma = current_ma
        # A lost link disables the driver (zero current with the driver enabled still holds
        # the winding in the loop; disabled is the safer state for a robot out of reach).
        flags = (C_ENABLE if self.active and self.link_ok else 0) | (C_SAFE if safe else 0)
        if safe or echo is None:
            echo = self._rx_seq or 0
        delay = 0 if safe else self.cfg.actuation_delay_periods
        pkt = CommandPacket(0, int(now * 1e6), current_ma, flags, echo, delay)
        frame = self.link.encode_command(pkt, self.cal.limit_ma)
        self.counters["tx_packets"] += 1
        self._last_tx = now
        self._sent_at[self.link.tx_seq] = now
        if len(self._sent_at) > 1000:
            for k in list(self._sent_at)[:500]:
                del self._sent_at[k]
        return frame


class RecentFaults:
    """What went wrong on the link lately, for a status: counters compared with their values
    at the previous call; a rise is said (by name and count) for ``hold`` [s], then the status
    is clean again."""

    def __init__(self, hold: float = 5.0):
        self.hold = hold
        self._before: dict[str, int] = {}
        self._said, self._until = "", -math.inf

    def update(self, now: float, **counters: int) -> str:
        """``now`` [s]; ``counters``: name -> running count. Returns "" or what rose, e.g.
        "watchdog zeroings +1 in the last 5 s"."""
        before = self._before or {}  # the first call: everything counted since the start
        self._before = dict(counters)
        rose = [
            f"{name.replace('_', ' ')} +{n - before.get(name, 0)}"
            for name, n in counters.items()
            if n > before.get(name, 0)
        ]
        if rose:
            self._said, self._until = (
                f"{', '.join(rose)} in the last {self.hold:g} s",
                now + self.hold,
            )
        return self._said if now < self._until else ""

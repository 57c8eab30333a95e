"""The hardware bridge's logic without ROS: packet checks, force -> current, limits, watchdog.

:class:`BridgeCore` is fed raw datagrams and force commands with the time they arrived and
returns what to publish and what to put on the wire. Every rejected packet and every limited
command is counted in ``counters`` (the node reports them on ``/diagnostics``). Safety rules:

- nothing but a finite setpoint within the (thermally derated) peak current is ever encoded;
- the setpoint is zero whenever the bridge is inactive, the link is lost, or no command came
  for ``watchdog_timeout`` [s];
- only frames from the configured peer, with a valid CRC, protocol version and a sequence
  newer than the last accepted one are used.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hopper_hardware.wire import (
    C_ENABLE,
    C_SAFE,
    F_BODY_OK,
    F_MOVER_OK,
    F_SPRING_OK,
    Calibration,
    CommandPacket,
    SensorPacket,
    WireError,
    decode,
    encode_command,
    seq_newer,
)

COUNTERS = (
    "rx_packets",
    "rx_foreign",  # from an address other than the peer
    "rx_malformed",
    "rx_crc",
    "rx_version",
    "rx_wrong_type",
    "rx_stale",  # older than the newest accepted (out of order)
    "rx_duplicate",
    "rx_lost",  # sequence gaps
    "sensor_dropout",  # a channel the board marks invalid
    "commands",
    "cmd_rejected_nonfinite",
    "cmd_clamped_peak",
    "cmd_derated_thermal",
    "cmd_ignored_inactive",
    "watchdog_zeroed",
    "link_lost",
    "link_recovered",
    "tx_packets",
)


class ThermalModel:
    """I^2 t model of the winding: theta' = ((I/I_cont)^2 - theta) / tau.

    theta = 1 is the steady temperature rise at the continuous current, the most allowed.
    Above ``derate_start`` the current limit falls linearly from the peak to the continuous
    current, which it reaches at theta = 1; holding the continuous current keeps theta <= 1.
    """

    def __init__(self, i_peak: float, i_cont: float, tau: float, derate_start: float = 0.8):
        self.i_peak, self.i_cont, self.tau = i_peak, i_cont, tau
        self.derate_start = derate_start
        self.theta = 0.0

    def update(self, current: float, dt: float):
        """Advance by dt [s] with the current [A] held (exact for a constant current)."""
        target = (current / self.i_cont) ** 2
        self.theta = target + (self.theta - target) * math.exp(-max(dt, 0.0) / self.tau)

    def limit(self) -> float:
        """The current limit [A] now."""
        if self.theta <= self.derate_start:
            return self.i_peak
        s = min(1.0, (self.theta - self.derate_start) / (1.0 - self.derate_start))
        return self.i_peak - s * (self.i_peak - self.i_cont)


@dataclass
class BridgeConfig:
    peer_host: str = "127.0.0.1"
    peer_port: int = 27000  # the board's port
    watchdog_timeout: float = 0.02  # [s] zero the current when commands stop this long
    link_timeout: float = 0.05  # [s] no sensor frame this long: link lost
    keepalive_period: float = 0.01  # [s] zero frames while idle or in the safe state
    spring_sensor: bool = True  # the board measures the series-spring deflection


@dataclass
class Sample:
    """One accepted sensor frame in SI units."""

    stamp: float  # [s] on the bridge's clock, mapped from the board's
    positions: tuple[float, float, float]  # (z_b, y, delta) [m], NaN if invalid
    force: float  # measured motor force [N]
    flags: int
    seq: int


class BridgeCore:
    def __init__(self, params, cfg: BridgeConfig | None = None):
        self.cfg = cfg or BridgeConfig()
        self.cal = Calibration.from_params(params)
        k = params.motor_k_force
        self.thermal = ThermalModel(
            params.f_peak / k, params.f_continuous / k, params.motor_thermal_tau
        )
        self.counters = dict.fromkeys(COUNTERS, 0)
        self.active = False  # lifecycle: actuation allowed
        self.link_ok = False
        self._last_rx = -math.inf
        self._last_cmd = -math.inf
        self._last_tx = -math.inf
        self._rx_seq: int | None = None
        self._tx_seq = 0
        self._offset: float | None = None  # bridge clock - board clock [s] (minimum seen)
        self._last_board = -math.inf  # newest board stamp [s]
        self.setpoint_ma = 0  # last setpoint put on the wire
        self._thermal_t: float | None = None
        self.last_cmd_echo = 0
        self.last_flags = 0
        self.latency_samples: list[float] = []  # command send -> echoed by the board [s]
        self._sent_at: dict[int, float] = {}

    # -- receive ---------------------------------------------------------------------------
    def receive(self, data: bytes, addr, now: float) -> Sample | None:
        """A datagram from ``addr`` = (host, port) at bridge time ``now`` [s]."""
        c = self.counters
        if (addr[0], addr[1]) != (self.cfg.peer_host, self.cfg.peer_port):
            c["rx_foreign"] += 1
            return None
        try:
            pkt = decode(data)
        except WireError as e:
            c["rx_" + e.kind] += 1
            return None
        if not isinstance(pkt, SensorPacket):
            c["rx_wrong_type"] += 1
            return None
        if self._rx_seq is not None:
            if pkt.seq == self._rx_seq:
                c["rx_duplicate"] += 1
                return None
            if not seq_newer(pkt.seq, self._rx_seq):
                c["rx_stale"] += 1
                return None
            c["rx_lost"] += (pkt.seq - self._rx_seq) % 2**32 - 1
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
        if self._offset is None or now - board < self._offset:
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
        return Sample(
            board + self._offset,
            self.cal.positions(pkt),
            self.cal.force_of(pkt.current_ma),
            pkt.flags,
            pkt.seq,
        )

    # -- command ---------------------------------------------------------------------------
    def command(self, force: float, now: float, safe: bool = False) -> bytes:
        """A force command [N] from the controller: the frame to send (always a safe one).
        ``safe``: the controller's own safe-state command (not an answer to a sample)."""
        c = self.counters
        c["commands"] += 1
        if not math.isfinite(force):
            c["cmd_rejected_nonfinite"] += 1
            return self._frame(0, now, safe=True)
        self._last_cmd = now
        if not self.active:
            c["cmd_ignored_inactive"] += 1
            return self._frame(0, now, safe=safe)
        if not self.link_ok:
            return self._frame(0, now, safe=True)
        self._heat(now)
        want = 1e3 * force / self.cal.k_force
        peak = self.cal.limit_ma
        lim = min(peak, int(1e3 * self.thermal.limit()))
        if abs(want) > peak:
            c["cmd_clamped_peak"] += 1
        elif abs(want) > lim:
            c["cmd_derated_thermal"] += 1
        return self._frame(max(-lim, min(lim, round(want))), now, safe=safe)

    def tick(self, now: float) -> bytes | None:
        """Called often (every few ms): link and command watchdogs; a frame to send or None."""
        if self.link_ok and now - self._last_rx > self.cfg.link_timeout:
            self.link_ok = False
            self.counters["link_lost"] += 1
        stale_cmd = now - self._last_cmd > self.cfg.watchdog_timeout
        if self.setpoint_ma != 0 and (stale_cmd or not self.link_ok or not self.active):
            if stale_cmd:
                self.counters["watchdog_zeroed"] += 1
            return self._frame(0, now, safe=True)
        if (stale_cmd or not self.link_ok) and now - self._last_tx > self.cfg.keepalive_period:
            return self._frame(0, now, safe=True)  # keep the board informed and its watchdog fed
        return None

    def safe_frame(self, now: float) -> bytes:
        """Zero current, driver disabled (deactivate, shutdown)."""
        self.active = False
        return self._frame(0, now, safe=True)

    @property
    def enabled(self) -> bool:
        return self.active and self.link_ok

    def _frame(self, current_ma: int, now: float, safe: bool = False) -> bytes:
        self._heat(now)
        self._tx_seq = (self._tx_seq + 1) % 2**32
        self.setpoint_ma = current_ma
        flags = (C_ENABLE if self.active else 0) | (C_SAFE if safe else 0)
        pkt = CommandPacket(self._tx_seq, int(now * 1e6), current_ma, flags, self._rx_seq or 0)
        frame = encode_command(pkt, self.cal.limit_ma)
        self.counters["tx_packets"] += 1
        self._last_tx = now
        self._sent_at[self._tx_seq] = now
        if len(self._sent_at) > 1000:
            for k in list(self._sent_at)[:500]:
                del self._sent_at[k]
        return frame

    def _heat(self, now: float):
        if self._thermal_t is not None:
            self.thermal.update(1e-3 * self.setpoint_ma, now - self._thermal_t)
        self._thermal_t = now

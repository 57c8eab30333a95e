"""Wire protocol v2 between the hardware bridge and the robot's board (ROS-free).

Specification: ``docs/wire_protocol.md``. Every packet is one frame::

    header  magic b"HP" | version u8 | type u8 | sequence u32 | stamp_us u64     (16 bytes)
    payload fixed size per type                                                   (see below)
    crc     CRC-32 (IEEE 802.3, zlib.crc32) of header + payload, u32

all little-endian. Over UDP one datagram carries one frame; over a byte stream (serial)
frames are sent back to back and :class:`StreamDecoder` resynchronises on the magic.

Quantities on the wire are integers (encoder counts, milliamperes), so a NaN cannot be encoded
at all; :class:`Calibration` is the one place that converts them to and from SI units, with the
constants of the parameter set (``enc_*_resolution`` [m/count], ``motor_k_force`` [N/A]).
"""

from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass

MAGIC = b"HP"
VERSION = 2
SENSOR = 1  # board -> bridge
COMMAND = 2  # bridge -> board

_HEADER = struct.Struct("<2sBBIQ")
_SENSOR = struct.Struct("<iiiiIHH")  # body, mover, spring [counts], current [mA], echo, flags, pad
_COMMAND = struct.Struct("<iHHI")  # current setpoint [mA], flags, delay [periods], sensor echo
_CRC = struct.Struct("<I")
SENSOR_SIZE = _HEADER.size + _SENSOR.size + _CRC.size  # 44 bytes
COMMAND_SIZE = _HEADER.size + _COMMAND.size + _CRC.size  # 32 bytes
SIZE_OF = {SENSOR: SENSOR_SIZE, COMMAND: COMMAND_SIZE}

# Sensor flags (bits of SensorPacket.flags).
F_ENABLED = 1 << 0  # motor driver enabled
F_CONTACT = 1 << 1  # foot contact switch closed (boards without a spring sensor)
F_BODY_OK = 1 << 2  # body height encoder reading valid
F_MOVER_OK = 1 << 3  # mover encoder reading valid
F_SPRING_OK = 1 << 4  # series-spring deflection reading valid
F_WATCHDOG = 1 << 5  # the board's own command watchdog has zeroed the current
F_FAULT = 1 << 6  # driver fault (over-current, over-temperature)
F_LATE = 1 << 7  # the board's own loop sampled this period late (more than a quarter period)
# Command flags.
C_ENABLE = 1 << 0  # enable the motor driver; 0 = disabled, current ignored
C_SAFE = 1 << 1  # sent by the bridge's own timer (watchdog, keepalive, safe state), not an
# answer to a sensor frame

I32 = 2**31 - 1
U32 = 2**32


class WireError(ValueError):
    """A frame was rejected; ``kind`` names the counter it goes to."""

    def __init__(self, kind: str, detail: str):
        super().__init__(f"{kind}: {detail}")
        self.kind = kind


@dataclass(frozen=True)
class SensorPacket:
    seq: int
    stamp_us: int  # board clock [us]
    body_counts: int
    mover_counts: int
    spring_counts: int
    current_ma: int  # measured motor current [mA]
    cmd_echo: int  # sequence of the last command the board applied
    flags: int


@dataclass(frozen=True)
class CommandPacket:
    seq: int
    stamp_us: int  # bridge clock [us]
    current_ma: int  # current setpoint [mA]
    flags: int
    sensor_echo: int  # sequence of the sensor packet this command answers
    # Periods after that sample at whose start the board applies it: at the start of the
    # period of sensor packet ``sensor_echo + delay``; 0: as soon as it arrives (safe frames,
    # lockstep). A command that arrives after its period began is late: dropped and counted.
    delay: int = 0

    @property
    def target(self) -> int:
        """Sequence of the sensor packet whose period the command is for."""
        return (self.sensor_echo + self.delay) % U32


def _frame(kind: int, seq: int, stamp_us: int, payload: bytes) -> bytes:
    head = _HEADER.pack(MAGIC, VERSION, kind, seq % U32, stamp_us % 2**64)
    return head + payload + _CRC.pack(zlib.crc32(head + payload))


def encode_sensor(p: SensorPacket) -> bytes:
    payload = _SENSOR.pack(
        _sat(p.body_counts),
        _sat(p.mover_counts),
        _sat(p.spring_counts),
        _sat(p.current_ma),
        p.cmd_echo % U32,
        p.flags & 0xFFFF,
        0,
    )
    return _frame(SENSOR, p.seq, p.stamp_us, payload)


def encode_command(p: CommandPacket, limit_ma: int) -> bytes:
    """Frame a command; refuses (ValueError) a setpoint beyond ``limit_ma``: nothing out of
    range is ever put on the wire."""
    if not isinstance(p.current_ma, int) or abs(p.current_ma) > limit_ma:
        raise ValueError(f"current setpoint {p.current_ma!r} mA outside +-{limit_ma} mA")
    if not 0 <= p.delay <= 0xFFFF:
        raise ValueError(f"delay {p.delay!r} periods outside [0, 65535]")
    payload = _COMMAND.pack(p.current_ma, p.flags & 0xFFFF, p.delay, p.sensor_echo % U32)
    return _frame(COMMAND, p.seq, p.stamp_us, payload)


def decode(data: bytes) -> SensorPacket | CommandPacket:
    """Parse and check one frame; raises WireError(kind) for anything not a valid frame of
    this version."""
    n = len(data)
    if n < _HEADER.size + _CRC.size:
        raise WireError("malformed", f"{n} bytes is shorter than a frame")
    magic, version, kind, seq, stamp = _HEADER.unpack_from(data)
    if magic != MAGIC:
        raise WireError("malformed", f"bad magic {magic!r}")
    if kind not in SIZE_OF:
        raise WireError("malformed", f"unknown packet type {kind}")
    if n != SIZE_OF[kind]:
        raise WireError("malformed", f"type {kind} needs {SIZE_OF[kind]} bytes, got {n}")
    (crc,) = _CRC.unpack_from(data, n - _CRC.size)
    if crc != zlib.crc32(data[: n - _CRC.size]):
        raise WireError("crc", "checksum mismatch")
    if version != VERSION:  # after the CRC: a corrupted version byte is a CRC error
        raise WireError("version", f"protocol version {version}, this bridge speaks {VERSION}")
    if kind == SENSOR:
        b, m, s, i, echo, flags, _ = _SENSOR.unpack_from(data, _HEADER.size)
        return SensorPacket(seq, stamp, b, m, s, i, echo, flags)
    cur, flags, delay, echo = _COMMAND.unpack_from(data, _HEADER.size)
    return CommandPacket(seq, stamp, cur, flags, echo, delay)


def _sat(v: int) -> int:
    return max(-I32, min(I32, int(v)))


def seq_newer(a: int, b: int) -> bool:
    """True if sequence a comes after b (32-bit wrap-around, RFC 1982 style)."""
    return 0 < (a - b) % U32 < U32 // 2


class StreamDecoder:
    """Frames from a byte stream (serial): resynchronises on the magic after any bad byte."""

    def __init__(self):
        self._buf = bytearray()
        self.errors: dict[str, int] = {}

    def feed(self, chunk: bytes) -> list[SensorPacket | CommandPacket]:
        self._buf += chunk
        out = []
        while True:
            i = self._buf.find(MAGIC)
            if i < 0:
                del self._buf[: max(0, len(self._buf) - 1)]
                return out
            if i:
                self._count("malformed")
                del self._buf[:i]
            if len(self._buf) < 4:
                return out
            size = SIZE_OF.get(self._buf[3])
            if size is None:
                self._count("malformed")
                del self._buf[:1]
                continue
            if len(self._buf) < size:
                return out
            try:
                out.append(decode(bytes(self._buf[:size])))
                del self._buf[:size]
            except WireError as e:
                self._count(e.kind)
                del self._buf[:1]  # a false magic inside data: slide by one byte

    def _count(self, kind):
        self.errors[kind] = self.errors.get(kind, 0) + 1


@dataclass(frozen=True)
class Calibration:
    """Counts and milliamperes <-> SI, from the parameter set (the only conversion there is)."""

    body_m_per_count: float
    mover_m_per_count: float
    spring_m_per_count: float
    k_force: float  # [N/A]
    f_peak: float  # [N]
    f_continuous: float  # [N]

    @classmethod
    def from_params(cls, p) -> Calibration:
        return cls(
            p.enc_body_resolution,
            p.enc_mover_resolution,
            p.enc_spring_resolution,
            p.motor_k_force,
            p.f_peak,
            p.f_continuous,
        )

    @property
    def limit_ma(self) -> int:
        """Peak current [mA]: the largest setpoint the wire carries."""
        return math.floor(1e3 * self.f_peak / self.k_force)

    def positions(self, s: SensorPacket) -> tuple[float, float, float]:
        """(z_b, y, delta) [m]; NaN for a channel the board marks invalid."""
        nan = float("nan")
        return (
            s.body_counts * self.body_m_per_count if s.flags & F_BODY_OK else nan,
            s.mover_counts * self.mover_m_per_count if s.flags & F_MOVER_OK else nan,
            s.spring_counts * self.spring_m_per_count if s.flags & F_SPRING_OK else nan,
        )

    def counts(self, z_b: float, y: float, delta: float) -> tuple[int, int, int]:
        return (
            round(z_b / self.body_m_per_count),
            round(y / self.mover_m_per_count),
            round(delta / self.spring_m_per_count),
        )

    def force_of(self, current_ma: int) -> float:
        return 1e-3 * current_ma * self.k_force

    def current_ma_of(self, force: float) -> int:
        """Setpoint [mA] of a finite force [N], saturated at the peak current."""
        if not math.isfinite(force):
            raise ValueError(f"force {force!r} N is not finite")
        lim = self.limit_ma
        return max(-lim, min(lim, round(1e3 * force / self.k_force)))

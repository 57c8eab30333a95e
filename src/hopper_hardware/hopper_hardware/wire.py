"""Wire protocol v3 between the hardware bridge and the robot's board (ROS-free).

Specification and threat model: ``docs/wire_protocol.md``. Every packet is one frame::

    header  magic b"HP" | version u8 | type u8 | session u32 | sequence u32 | stamp_us u64
    payload fixed size per type                                                   (see below)
    tag     HMAC-SHA256 of header + payload, truncated to 16 bytes

all little-endian. The tag's key is the link key (a 32-byte secret provisioned to both ends
from a file, :func:`load_key`) for the handshake (HELLO, WELCOME, session 0), and the session
key derived from it and both ends' fresh nonces for sensor and command frames
(:class:`BridgeLink`, :class:`BoardLink`). A frame whose tag does not verify is dropped before
anything of it is used; an anti-replay window (:class:`ReplayWindow`, RFC 4303 style) then
refuses repeated and too old sequence numbers without letting a frame move the window that did
not verify. Over UDP one datagram carries one frame; over a byte stream (serial) frames are sent
back to back and :class:`StreamDecoder` resynchronises on the magic.

Quantities on the wire are integers (encoder counts, milliamperes), so a NaN cannot be encoded
at all; :class:`Calibration` is the one place that converts them to and from SI units, with the
constants of the parameter set (``enc_*_resolution`` [m/count], ``motor_k_force`` [N/A]).
"""

from __future__ import annotations

import hashlib
import hmac
import math
import os
import stat
import struct
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

MAGIC = b"HP"
VERSION = 3
SENSOR = 1  # board -> bridge
COMMAND = 2  # bridge -> board
HELLO = 3  # bridge -> board: the bridge's nonce, starts a session (link key)
WELCOME = 4  # board -> bridge: both nonces (link key)

_HEADER = struct.Struct("<2sBBIIQ")  # magic, version, type, session, sequence, stamp [us]
_SENSOR = struct.Struct("<iiiiIHH")  # body, mover, spring [counts], current [mA], echo, flags, pad
_COMMAND = struct.Struct("<iHHI")  # current setpoint [mA], flags, delay [periods], sensor echo
_HELLO = struct.Struct("<16s")  # the bridge's nonce
_WELCOME = struct.Struct("<16s16s")  # the bridge's nonce (echoed), the board's nonce
TAG_SIZE = 16  # HMAC-SHA256 truncated to 128 bits (as HMAC-SHA-256-128, RFC 4868)
NONCE_SIZE = 16
KEY_SIZE = 32
SENSOR_SIZE = _HEADER.size + _SENSOR.size + TAG_SIZE  # 60 bytes
COMMAND_SIZE = _HEADER.size + _COMMAND.size + TAG_SIZE  # 48 bytes
HELLO_SIZE = _HEADER.size + _HELLO.size + TAG_SIZE  # 52 bytes
WELCOME_SIZE = _HEADER.size + _WELCOME.size + TAG_SIZE  # 68 bytes
SIZE_OF = {SENSOR: SENSOR_SIZE, COMMAND: COMMAND_SIZE, HELLO: HELLO_SIZE, WELCOME: WELCOME_SIZE}
# A link without a provisioned key (explicitly insecure): the frames keep their form, the key
# is public, so they authenticate nothing. Said on the bridge's diagnostics.
INSECURE_KEY = bytes(KEY_SIZE)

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
    session: int = 0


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
    session: int = 0

    @property
    def target(self) -> int:
        """Sequence of the sensor packet whose period the command is for."""
        return (self.sensor_echo + self.delay) % U32


@dataclass(frozen=True)
class Hello:
    nonce: bytes  # the bridge's, fresh per handshake
    stamp_us: int = 0


@dataclass(frozen=True)
class Welcome:
    bridge_nonce: bytes  # the HELLO's, echoed
    board_nonce: bytes  # the board's, fresh
    stamp_us: int = 0


def _tag(key: bytes, data: bytes) -> bytes:
    return hmac.new(key, data, hashlib.sha256).digest()[:TAG_SIZE]


def _frame(kind: int, session: int, seq: int, stamp_us: int, payload: bytes, key: bytes):
    head = _HEADER.pack(MAGIC, VERSION, kind, session % U32, seq % U32, stamp_us % 2**64)
    return head + payload + _tag(key, head + payload)


def encode_sensor(p: SensorPacket, key: bytes = INSECURE_KEY) -> bytes:
    payload = _SENSOR.pack(
        _sat(p.body_counts),
        _sat(p.mover_counts),
        _sat(p.spring_counts),
        _sat(p.current_ma),
        p.cmd_echo % U32,
        p.flags & 0xFFFF,
        0,
    )
    return _frame(SENSOR, p.session, p.seq, p.stamp_us, payload, key)


def encode_command(p: CommandPacket, limit_ma: int, key: bytes = INSECURE_KEY) -> bytes:
    """Frame a command; refuses (ValueError) a setpoint beyond ``limit_ma``: nothing out of
    range is ever put on the wire."""
    if not isinstance(p.current_ma, int) or abs(p.current_ma) > limit_ma:
        raise ValueError(f"current setpoint {p.current_ma!r} mA outside +-{limit_ma} mA")
    if not 0 <= p.delay <= 0xFFFF:
        raise ValueError(f"delay {p.delay!r} periods outside [0, 65535]")
    payload = _COMMAND.pack(p.current_ma, p.flags & 0xFFFF, p.delay, p.sensor_echo % U32)
    return _frame(COMMAND, p.session, p.seq, p.stamp_us, payload, key)


def encode_hello(h: Hello, key: bytes) -> bytes:
    return _frame(HELLO, 0, 0, h.stamp_us, _HELLO.pack(h.nonce), key)


def encode_welcome(w: Welcome, key: bytes) -> bytes:
    return _frame(WELCOME, 0, 0, w.stamp_us, _WELCOME.pack(w.bridge_nonce, w.board_nonce), key)


def decode(data: bytes, keys: Mapping[int, bytes] | None = None):
    """Parse and authenticate one frame; ``keys``: session -> key (session 0: the link key;
    default: the insecure key for session 0). Raises WireError(kind) for anything that is not a
    frame of this version whose tag verifies under the key of its session."""
    keys = {0: INSECURE_KEY} if keys is None else keys
    n = len(data)
    if n < _HEADER.size + TAG_SIZE:
        raise WireError("malformed", f"{n} bytes is shorter than a frame")
    magic, version, kind, session, seq, stamp = _HEADER.unpack_from(data)
    if magic != MAGIC:
        raise WireError("malformed", f"bad magic {magic!r}")
    if version != VERSION:
        raise WireError("version", f"protocol version {version}, this end speaks {VERSION}")
    if kind not in SIZE_OF:
        raise WireError("malformed", f"unknown packet type {kind}")
    if n != SIZE_OF[kind]:
        raise WireError("malformed", f"type {kind} needs {SIZE_OF[kind]} bytes, got {n}")
    if (session == 0) != (kind in (HELLO, WELCOME)):
        raise WireError("session", f"type {kind} in session {session}")
    key = keys.get(session)
    if key is None:
        raise WireError("session", f"unknown session {session:#010x}")
    body = data[: n - TAG_SIZE]
    if not hmac.compare_digest(data[n - TAG_SIZE :], _tag(key, body)):
        raise WireError("auth", "the tag does not verify (forged, corrupted or another key)")
    h = _HEADER.size
    if kind == SENSOR:
        b, m, s, i, echo, flags, _ = _SENSOR.unpack_from(data, h)
        return SensorPacket(seq, stamp, b, m, s, i, echo, flags, session)
    if kind == COMMAND:
        cur, flags, delay, echo = _COMMAND.unpack_from(data, h)
        return CommandPacket(seq, stamp, cur, flags, echo, delay, session)
    if kind == HELLO:
        return Hello(_HELLO.unpack_from(data, h)[0], stamp)
    nb, na = _WELCOME.unpack_from(data, h)
    return Welcome(nb, na, stamp)


def _sat(v: int) -> int:
    return max(-I32, min(I32, int(v)))


def seq_newer(a: int, b: int) -> bool:
    """True if sequence a comes after b (32-bit wrap-around, RFC 1982 style); for the board's
    period numbers (a command's target period), not for accepting frames."""
    return 0 < (a - b) % U32 < U32 // 2


# -- keys, sessions, replay protection -------------------------------------------------------
class KeyFileError(ValueError):
    """The link key file is missing, unreadable, readable by others or not a key."""


def load_key(path: str | Path) -> bytes:
    """The 32-byte link key from a file of 64 hex digits that only its owner may read or
    write (mode 0600 or stricter)."""
    from hopper_description.bounded_io import UnsafeFileError, read_text_bounded

    path = Path(path)
    try:
        st = path.stat()
        text = read_text_bounded(path, 4096, "link key file").strip()  # a key is 64 digits
    except (OSError, UnsafeFileError) as e:
        raise KeyFileError(f"link key file {path}: cannot read it ({e})") from None
    if st.st_mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise KeyFileError(
            f"link key file {path}: mode {stat.S_IMODE(st.st_mode):04o} lets others read or "
            "change it; chmod 600 it"
        )
    try:
        key = bytes.fromhex(text)
    except ValueError:
        key = b""
    if len(key) != KEY_SIZE:
        raise KeyFileError(f"link key file {path}: expected {2 * KEY_SIZE} hex digits")
    return key


def write_key(path: str | Path) -> bytes:
    """Make a new random link key file (mode 0600, refused if the file exists)."""
    key = os.urandom(KEY_SIZE)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(key.hex() + "\n")
    return key


def session_key(key: bytes, bridge_nonce: bytes, board_nonce: bytes) -> tuple[int, bytes]:
    """(session id, session key) of a handshake: fresh for every pair of nonces, so frames of
    an earlier session (a replay) verify under no current key."""
    k = hmac.new(key, b"hopper-link-v3 session" + bridge_nonce + board_nonce, "sha256").digest()
    sid = int.from_bytes(hmac.new(k, b"id", "sha256").digest()[:4], "little")
    return (sid or 1), k


class ReplayWindow:
    """Anti-replay window over the sequence numbers of one session (RFC 4303, 3.4.3): the
    newest accepted number and a bitmap of the ``size`` before it. A number above the newest is
    new; one inside the window is new if not seen; anything older is refused. Check after the
    tag verified, and only then :meth:`accept`: a forged frame can neither pass nor move it.
    The links use only what is newer than the newest (a late genuine frame is marked seen and
    refused as stale: an old sample or command is of no use to a control loop)."""

    def __init__(self, size: int = 64):
        self.size = size
        self.top = 0  # numbers start at 1
        self.bits = 0

    def check(self, seq: int) -> str | None:
        """None if ``seq`` is new, else "stale" (older than the window) or "duplicate"."""
        if seq == 0:
            return "stale"
        if seq > self.top:
            return None
        off = self.top - seq
        if off >= self.size:
            return "stale"
        return "duplicate" if self.bits >> off & 1 else None

    def accept(self, seq: int) -> int:
        """Mark ``seq`` seen; returns how many numbers it skipped (lost or still to come)."""
        if seq > self.top:
            shift = seq - self.top
            skipped = shift - 1 if self.top else 0
            self.bits = ((self.bits << shift) | 1) & ((1 << self.size) - 1)
            self.top = seq
            return skipped
        self.bits |= 1 << (self.top - seq)
        return 0


class BridgeLink:
    """The bridge's end of the link: the handshake (HELLO out, WELCOME in), the session key,
    the replay window of the board's frames and the sequence numbers of its own."""

    def __init__(self, key: bytes):
        self.key = key
        self.session: int | None = None
        self._skey: bytes | None = None
        self._nonce: bytes | None = None
        self.window = ReplayWindow()
        self.tx_seq = 0
        self.lost = 0  # sequence numbers the newest accepted frame skipped
        self.sessions = 0  # handshakes completed

    @property
    def keys(self) -> dict[int, bytes]:
        k = {0: self.key}
        if self.session is not None:
            k[self.session] = self._skey
        return k

    def hello(self, stamp_us: int) -> bytes:
        """A HELLO with a fresh nonce: the board answers with a new session."""
        self._nonce = os.urandom(NONCE_SIZE)
        return encode_hello(Hello(self._nonce, stamp_us), self.key)

    def receive(self, data: bytes) -> SensorPacket | None:
        """A verified, new sensor frame of the current session, or None after a WELCOME that
        started one; raises WireError(kind) for anything else (kind: malformed, version,
        session, auth, wrong_type, handshake, stale, duplicate)."""
        pkt = decode(data, self.keys)
        if isinstance(pkt, Welcome):
            if self._nonce is None or not hmac.compare_digest(pkt.bridge_nonce, self._nonce):
                raise WireError("handshake", "a WELCOME to no HELLO of ours (a replay)")
            self.session, self._skey = session_key(self.key, self._nonce, pkt.board_nonce)
            self._nonce = None
            self.window = ReplayWindow()
            self.tx_seq = 0
            self.sessions += 1
            return None
        if not isinstance(pkt, SensorPacket):
            raise WireError("wrong_type", f"{type(pkt).__name__} from the board")
        verdict = self.window.check(pkt.seq)
        if verdict is not None:
            raise WireError(verdict, f"sequence {pkt.seq}, newest {self.window.top}")
        late = pkt.seq < self.window.top
        self.lost = self.window.accept(pkt.seq)
        if late:  # genuine but older than the newest sample: of no use to the control loop
            raise WireError("stale", f"sequence {pkt.seq} after {self.window.top}")
        return pkt

    def encode_command(self, p: CommandPacket, limit_ma: int) -> bytes | None:
        """The command in the current session with the next sequence number (its ``seq`` and
        ``session`` are set here); None without a session (nothing can be sent yet)."""
        if self.session is None:
            return None
        self.tx_seq += 1
        p = CommandPacket(
            self.tx_seq, p.stamp_us, p.current_ma, p.flags, p.sensor_echo, p.delay, self.session
        )
        return encode_command(p, limit_ma, self._skey)


class BoardLink:
    """The board's end: answers a HELLO with a WELCOME and a *pending* session that becomes
    current with the first command that verifies under it (so a replayed HELLO, answered by a
    session nobody can use, does not disturb the current one); the replay window of the
    bridge's commands."""

    def __init__(self, key: bytes):
        self.key = key
        self.current: tuple[int, bytes] | None = None
        self.pending: tuple[int, bytes] | None = None
        self.window = ReplayWindow()
        self.outbox: list[bytes] = []  # WELCOMEs to send

    @property
    def keys(self) -> dict[int, bytes]:
        k = {0: self.key}
        for s in (self.current, self.pending):
            if s is not None:
                k[s[0]] = s[1]
        return k

    def receive(self, data: bytes, stamp_us: int = 0) -> CommandPacket | None:
        """A verified, new command of the current session (promoting a pending one), or None
        after a HELLO (its WELCOME is in ``outbox``); raises WireError(kind) otherwise."""
        pkt = decode(data, self.keys)
        if isinstance(pkt, Hello):
            na = os.urandom(NONCE_SIZE)
            self.pending = session_key(self.key, pkt.nonce, na)
            self.outbox.append(encode_welcome(Welcome(pkt.nonce, na, stamp_us), self.key))
            return None
        if not isinstance(pkt, CommandPacket):
            raise WireError("wrong_type", f"{type(pkt).__name__} from the bridge")
        if self.pending is not None and pkt.session == self.pending[0]:
            self.current, self.pending = self.pending, None
            self.window = ReplayWindow()
        elif self.current is None or pkt.session != self.current[0]:
            raise WireError("session", f"session {pkt.session:#010x} is not the current one")
        verdict = self.window.check(pkt.seq)
        if verdict is not None:
            raise WireError(verdict, f"sequence {pkt.seq}, newest {self.window.top}")
        late = pkt.seq < self.window.top
        self.window.accept(pkt.seq)
        if late:  # genuine but older than the newest command: it must not undo it
            raise WireError("stale", f"sequence {pkt.seq} after {self.window.top}")
        return pkt

    def encode_sensor(self, p: SensorPacket) -> bytes | None:
        """The sample in the current session (``session`` set here; its ``seq`` is the board's
        period number, which the commands name); None without a session."""
        if self.current is None:
            return None
        p = SensorPacket(
            p.seq,
            p.stamp_us,
            p.body_counts,
            p.mover_counts,
            p.spring_counts,
            p.current_ma,
            p.cmd_echo,
            p.flags,
            self.current[0],
        )
        return encode_sensor(p, self.current[1])


class StreamDecoder:
    """Frames from a byte stream (serial): resynchronises on the magic after any bad byte.
    ``keys``: as for :func:`decode` (a mapping, or a callable returning one)."""

    def __init__(self, keys=None):
        self._keys = keys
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
            keys = self._keys() if callable(self._keys) else self._keys
            try:
                out.append(decode(bytes(self._buf[:size]), keys))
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

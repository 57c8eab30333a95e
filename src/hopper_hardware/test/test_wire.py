"""Wire protocol, bridge core and board logic without sockets or ROS."""

import math

import numpy as np
import pytest

from hopper_description.actuator import ThermalModel
from hopper_description.parameters import default_params
from hopper_hardware.bridge_core import BridgeConfig, BridgeCore
from hopper_hardware.hardware_emulator import Board
from hopper_hardware.wire import (
    C_ENABLE,
    C_SAFE,
    COMMAND_SIZE,
    F_BODY_OK,
    F_MOVER_OK,
    F_SPRING_OK,
    HELLO,
    SENSOR_SIZE,
    VERSION,
    BoardLink,
    BridgeLink,
    Calibration,
    CommandPacket,
    ReplayWindow,
    SensorPacket,
    StreamDecoder,
    WireError,
    decode,
    encode_command,
    encode_sensor,
)

P = default_params("double")
PEER = ("127.0.0.1", 27000)
ALL_OK = F_BODY_OK | F_MOVER_OK | F_SPRING_OK
KEY = bytes(range(32))
_NOW = {}  # the pair of the running test: {"core": BridgeCore, "end": BoardLink}


def connect(core: BridgeCore) -> BoardLink:
    """The handshake of a bridge core with a board end (HELLO, WELCOME, a first command that
    makes the session the board's current one)."""
    end = BoardLink(core.link.key)
    assert end.receive(core.tick(0.0)) is None  # HELLO: a WELCOME in the outbox
    assert core.receive(end.outbox.pop(), PEER, 0.0) is None  # WELCOME: the session
    assert end.receive(core.tick(0.0)) is not None  # a keepalive in the new session
    _NOW.update(core=core, end=end)
    return end


def new_core(cfg=None, key=KEY) -> BridgeCore:
    core = BridgeCore(P, BridgeConfig(**(cfg or {})), key)
    connect(core)
    return core


def sensor(seq, stamp_us=None, counts=(30000, 100, -50), current=0, flags=ALL_OK, echo=0):
    stamp_us = seq * 1000 if stamp_us is None else stamp_us
    pkt = SensorPacket(seq, stamp_us, *counts, current, echo, flags)
    return _NOW["end"].encode_sensor(pkt)


def active_core(**cfg):
    core = new_core(cfg)
    core.active = True
    core.receive(sensor(1), PEER, 0.0)
    return core


def setpoint(frame):
    return decode(frame, _NOW["core"].link.keys).current_ma


def cmd_of(frame):
    return decode(frame, _NOW["core"].link.keys)


def board_link(board: Board) -> BridgeLink:
    """A bridge end in session with an emulated board (for its command tests)."""
    bl = BridgeLink(board.link.key)
    assert not board.on_command(bl.hello(0))
    assert bl.receive(board.link.outbox.pop()) is None
    return bl


def test_round_trip_and_sizes():
    s = SensorPacket(7, 123456789, -5, 65000, 12, -3000, 6, ALL_OK, session=9)
    c = CommandPacket(2**32 - 1, 99, -22500, C_ENABLE, 7, session=9)
    keys = {9: KEY}
    assert len(encode_sensor(s, KEY)) == SENSOR_SIZE == 60
    assert len(encode_command(c, 22500, KEY)) == COMMAND_SIZE == 48
    assert decode(encode_sensor(s, KEY), keys) == s
    assert decode(encode_command(c, 22500, KEY), keys) == c


def test_every_single_bit_error_and_every_other_key_is_caught():
    new_core()
    frame = sensor(5)
    keys = _NOW["core"].link.keys
    assert decode(frame, keys).seq == 5
    for i in range(len(frame)):
        for bit in range(8):
            b = bytearray(frame)
            b[i] ^= 1 << bit
            with pytest.raises(WireError):
                decode(bytes(b), keys)
    other = {k: bytes(32) for k in keys}
    with pytest.raises(WireError) as e:
        decode(frame, other)
    assert e.value.kind == "auth"


def test_version_session_and_length_are_checked():
    new_core()
    keys = _NOW["core"].link.keys
    frame = bytearray(sensor(5))
    frame[2] = VERSION + 1
    with pytest.raises(WireError) as e:
        decode(bytes(frame), keys)
    assert e.value.kind == "version"
    frame = bytearray(sensor(5))
    frame[4] ^= 1  # another session: no key for it
    with pytest.raises(WireError) as e:
        decode(bytes(frame), keys)
    assert e.value.kind == "session"
    for bad in (b"", b"HP", sensor(6)[:-1], sensor(7) + b"\0"):
        with pytest.raises(WireError) as e:
            decode(bad, keys)
        assert e.value.kind == "malformed"


def test_replay_window():
    w = ReplayWindow(64)
    assert w.check(0) == "stale" and w.check(1) is None
    assert w.accept(1) == 0 and w.accept(5) == 3  # 2, 3, 4 skipped
    assert w.check(5) == "duplicate" and w.check(3) is None  # late but unseen
    w.accept(3)
    assert w.check(3) == "duplicate"
    assert w.accept(5 + 2**31) == 2**31 - 1  # a genuine jump (the tag verified first)
    assert w.check(5) == "stale" and w.check(5 + 2**31 - 63) is None


def test_out_of_range_setpoint_is_never_encoded():
    with pytest.raises(ValueError):
        encode_command(CommandPacket(1, 0, 22501, C_ENABLE, 0), 22500)
    cal = Calibration.from_params(P)
    assert cal.limit_ma == 22500  # 450 N / 20 N/A
    with pytest.raises(ValueError):
        cal.current_ma_of(float("nan"))
    assert cal.current_ma_of(1e9) == 22500 and cal.current_ma_of(-1e9) == -22500


def test_calibration_is_the_parameter_set():
    cal = Calibration.from_params(P)
    new_core()
    pkt = cmd_of(sensor(1, counts=(41000, 2500, -300)))
    z, y, d = cal.positions(pkt)
    assert z == pytest.approx(41000 * P.enc_body_resolution)
    assert y == pytest.approx(2500 * P.enc_mover_resolution)
    assert d == pytest.approx(-300 * P.enc_spring_resolution)
    assert cal.counts(z, y, d) == (41000, 2500, -300)
    assert cal.force_of(1500) == pytest.approx(1.5 * P.motor_k_force)


def test_stream_decoder_resynchronises():
    new_core()
    frames = [sensor(i) for i in range(1, 6)]
    garbage = b"\x00HPx\x01" + b"HP" + bytes(10)
    blob = garbage + frames[0] + frames[1][:9] + b"\xff" + frames[2] + frames[3] + frames[4]
    dec = StreamDecoder(_NOW["core"].link.keys)
    got = []
    for i in range(0, len(blob), 7):  # arbitrary chunking, as a UART delivers it
        got += dec.feed(blob[i : i + 7])
    assert [p.seq for p in got] == [1, 3, 4, 5]
    assert sum(dec.errors.values()) > 0


def test_bridge_accepts_only_the_peer_in_order():
    core = new_core()
    assert core.receive(sensor(1), ("127.0.0.1", 27999), 0.0) is None
    assert core.receive(sensor(1), ("10.0.0.9", 27000), 0.0) is None
    assert core.counters["rx_foreign"] == 2
    first = sensor(1)
    s = core.receive(first, PEER, 0.0)
    assert s is not None and s.positions[0] == pytest.approx(0.3)
    assert core.receive(first, PEER, 0.001) is None  # a replay of the same frame
    assert core.receive(sensor(4), PEER, 0.002) is not None
    assert core.receive(sensor(3), PEER, 0.003) is None  # late: older than the newest
    assert core.receive(sensor(3), PEER, 0.003) is None  # and then a replay
    assert core.counters["rx_duplicate"] == 2
    assert core.counters["rx_stale"] == 1
    assert core.counters["rx_lost"] == 2
    assert core.counters["rx_packets"] == 2


def test_no_frame_before_the_handshake_and_a_replayed_welcome_is_refused():
    core = BridgeCore(P, BridgeConfig(), KEY)
    assert core.command(100.0, 0.0) is None and core.safe_frame(0.0) is None
    end = BoardLink(KEY)
    hello = core.tick(0.0)
    end.receive(hello)
    welcome = end.outbox.pop()
    assert core.receive(welcome, PEER, 0.0) is None and core.link.session is not None
    sid = core.link.session
    assert core.receive(welcome, PEER, 0.01) is None  # a replay: no second session
    assert core.counters["rx_handshake"] == 1 and core.link.session == sid
    # A replayed HELLO gives the board a pending session nobody completes: the current stays.
    end.receive(core.tick(0.0))  # promotes the current one
    current = end.current
    end.receive(hello)
    assert end.current == current and end.pending is not None
    assert end.receive(core.tick(0.011)) is not None  # the bridge's frames still verify


def test_a_rebooted_board_gets_a_new_session():
    core = active_core(link_timeout=0.05)
    old = core.link.session
    fresh = BoardLink(KEY)  # the board rebooted: no session, it ignores the old one's frames
    t, hello = 0.0, None
    while hello is None and t < 1.0:
        t += 0.002
        f = core.tick(t)  # keepalives; once the link is lost (50 ms), HELLOs again
        if f is not None and f[3] == HELLO:
            hello = f
    assert hello is not None and not core.link_ok
    fresh.receive(hello)
    core.receive(fresh.outbox.pop(), PEER, t)
    assert core.link.session not in (None, old) and core.counters["sessions"] == 2
    fresh.receive(core.tick(t + 0.011))  # a keepalive: the board's session
    _NOW["end"] = fresh
    assert core.receive(sensor(1), PEER, t + 0.012) is not None and core.link_ok


def test_stamps_follow_the_board_clock_not_the_jitter():
    core = new_core()
    rng = np.random.default_rng(1)
    stamps, arrivals = [], []
    for k in range(1, 500):
        arrivals.append(5.0 + 1e-3 * k + 1e-4 + abs(rng.normal(0, 3e-4)))
        stamps.append(core.receive(sensor(k, stamp_us=k * 1000), PEER, arrivals[-1]).stamp)
    d = np.diff(stamps)
    # Steps only when a smaller delay is seen: 9 in 10 intervals exact, spread 10x below.
    assert np.mean(np.abs(d - 1e-3) < 1e-9) > 0.9
    assert np.std(d) < 0.1 * np.std(np.diff(arrivals))
    assert 0.0 < stamps[-1] - (5.0 + 0.499 + 1e-4) < 1e-4


def test_commands_are_limited_and_nan_never_reaches_the_wire():
    core = active_core()
    assert setpoint(core.command(100.0, 0.001)) == 5000  # 100 N / 20 N/A
    for bad in (math.nan, math.inf, -math.inf):
        assert setpoint(core.command(bad, 0.002)) == 0
    assert core.counters["cmd_rejected_nonfinite"] == 3
    assert setpoint(core.command(1e6, 0.003)) == 22500
    assert setpoint(core.command(-1e6, 0.004)) == -22500
    assert core.counters["cmd_clamped_peak"] == 2


def test_inactive_bridge_sends_zero_disabled():
    core = new_core()
    core.receive(sensor(1), PEER, 0.0)
    f = cmd_of(core.command(200.0, 0.001))
    assert f.current_ma == 0 and not f.flags & C_ENABLE
    assert core.counters["cmd_ignored_inactive"] == 1


def test_watchdog_zeroes_after_the_timeout():
    core = active_core(watchdog_timeout=0.02)
    core.command(200.0, 0.0)
    t = 0.0
    for k in range(1, 40):
        t = 1e-3 * k
        core.receive(sensor(k + 1), PEER, t)  # the link stays up
        frame = core.tick(t)
        if frame is not None:
            break
    assert setpoint(frame) == 0 and 0.02 < t <= 0.022
    assert core.counters["watchdog_zeroed"] == 1


def test_link_loss_is_safe_and_recovers():
    core = active_core(link_timeout=0.05)
    core.command(100.0, 0.001)
    frame = None
    for k in range(2, 80):
        t = 1e-3 * k
        core.command(100.0, t)  # the controller keeps commanding
        frame = core.tick(t) or frame
    assert not core.link_ok and core.counters["link_lost"] == 1
    assert setpoint(frame) == 0
    lost = cmd_of(core.command(100.0, 0.081))
    assert lost.current_ma == 0 and not lost.flags & C_ENABLE  # the driver disabled
    core.receive(sensor(90), PEER, 0.09)
    assert core.link_ok and core.counters["link_recovered"] == 1
    assert setpoint(core.command(100.0, 0.091)) == 5000


def test_thermal_model_derates_to_the_continuous_current():
    th = ThermalModel(f_peak=22.5, f_cont=3.75, tau=30.0)
    assert th.limit() == 22.5
    t = 0.0
    while t < 600.0:  # demand the peak for ten minutes, get what the limit allows
        th.update(th.limit(), 0.1)
        t += 0.1
    assert th.limit() == pytest.approx(3.75, rel=1e-3)
    assert th.theta <= 1.0 + 1e-6
    # The double-spring hop (about 40 N rms) stays far below the derating.
    th2 = ThermalModel(22.5, 3.75, 30.0)
    th2.update(2.0, 1e4)
    assert th2.limit() == 22.5


def test_bridge_derates_under_sustained_force():
    core = active_core(link_timeout=1e9, watchdog_timeout=1e9)
    for k in range(1, 200_000, 50):
        core.command(300.0, 1e-3 * k)  # 300 N = 4x the continuous force for 200 s
    assert abs(setpoint(core.command(300.0, 200.0))) <= 3750 + 1
    assert core.counters["cmd_derated_thermal"] > 0


def test_board_applies_only_valid_newer_commands():
    board = Board(P, 0.3, key=KEY)
    bl = board_link(board)
    f1 = bl.encode_command(CommandPacket(0, 0, 2000, C_ENABLE, 0), 22500)
    f2 = bl.encode_command(CommandPacket(0, 0, 1000, C_ENABLE, 0), 22500)
    assert board.on_command(f2) and board.current_ma == 1000
    assert not board.on_command(f2)  # replay
    assert not board.on_command(f1) and board.current_ma == 1000  # older
    forged = encode_command(CommandPacket(3, 0, 22500, C_ENABLE, 0, session=bl.session), 22500)
    assert not board.on_command(forged) and board.current_ma == 1000  # not the session key
    off = bl.encode_command(CommandPacket(0, 0, 3000, 0, 0), 22500)
    assert board.on_command(off) and board.current_ma == 0  # disabled: no current
    assert board.counters["cmd_stale"] == 2 and board.counters["cmd_rejected"] == 1


def test_board_watchdog():
    board = Board(P, 0.3, watchdog=0.05, key=KEY)
    bl = board_link(board)
    board.on_command(bl.encode_command(CommandPacket(0, 0, 1000, C_ENABLE, 0), 22500))
    for _ in range(60):
        board.step()
    assert board.current_ma == 0 and board.counters["watchdog"] == 1


def test_fuzz_parsers_never_accept_a_bad_frame():
    """10^5 random, mutated, forged and replayed frames into the bridge's and the board's
    parsers: none is accepted but a genuine frame, each genuine frame at most once."""
    rng = np.random.default_rng(2026)
    core = new_core()
    core.active = True
    board = Board(P, 0.3, key=KEY)
    bl = board_link(board)
    seeds_s = [sensor(k, counts=(30000 + k, k, -k), current=k) for k in range(1, 50)]
    seeds_c = [
        bl.encode_command(CommandPacket(0, k, int(v), C_ENABLE, 0), 22500)
        for k, v in enumerate(rng.integers(-22500, 22501, 49), 1)
    ]
    sid_s, sid_c = _NOW["core"].link.session, bl.session
    valid = set(seeds_s) | set(seeds_c)
    taken: set[bytes] = set()
    accepted_bad = 0
    n = 100_000
    for i in range(n):
        pick = rng.integers(7)
        sensor_side = bool(i % 2)
        base = (seeds_s if sensor_side else seeds_c)[rng.integers(49)]
        if pick == 0:  # random bytes of a plausible or random length
            data = rng.bytes(int(rng.choice([SENSOR_SIZE, COMMAND_SIZE, rng.integers(0, 80)])))
        elif pick == 1:  # bit flips
            b = bytearray(base)
            for _ in range(rng.integers(1, 4)):
                b[rng.integers(len(b))] ^= 1 << int(rng.integers(8))
            data = bytes(b)
        elif pick == 2:  # truncation or extension
            data = base[: rng.integers(len(base))] if rng.random() < 0.5 else base + rng.bytes(3)
        elif pick == 3:  # a valid frame's header on random payload and tag
            data = base[:20] + rng.bytes(len(base) - 20)
        elif pick == 4:  # forged: right form and session, a huge sequence, a guessed key
            seq = int(rng.integers(1, 2**32))
            key = rng.bytes(32)
            if sensor_side:
                fake = SensorPacket(seq, 0, 99999, 0, 0, 0, 0, ALL_OK, sid_s)
                data = encode_sensor(fake, key)
            else:
                fake = CommandPacket(seq, 0, 22500, C_ENABLE, 0, 0, sid_c)
                data = encode_command(fake, 22500, key)
        elif pick == 5:  # forged tag on a genuine body
            data = base[:-16] + rng.bytes(16)
        else:  # a replay of a genuine frame (inside or outside the window by now)
            data = base
        before = core.counters["rx_packets"]
        core.receive(data, PEER, 1e-3 * i)
        if core.counters["rx_packets"] > before:
            accepted_bad += data not in valid or data in taken
            taken.add(data)
        b0 = board.counters["cmd_applied"]
        board.on_command(data)
        if board.counters["cmd_applied"] > b0:
            accepted_bad += data not in valid or data in taken
            taken.add(data)
    assert accepted_bad == 0
    assert all(abs(c) <= 22500 for c in board.applied)
    c = core.counters
    rejected = sum(c[k] for k in ("rx_malformed", "rx_auth", "rx_version", "rx_session"))
    assert rejected > 0.75 * n and c["rx_duplicate"] + c["rx_stale"] > 0


def test_emulator_link_injects_the_faults_it_is_asked_for():
    import socket

    from hopper_hardware.hardware_emulator import Faults, Link

    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(0.2)
    faults = Faults(loss=0.1, corrupt=0.1, duplicate=0.1, disconnect_at=[1.0], disconnect_for=0.5)
    link = Link(0, ("127.0.0.1", rx.getsockname()[1]), faults)
    new_core()
    keys = _NOW["core"].link.keys
    frames = [sensor(k) for k in range(1, 2001)]
    got = []

    def drain(timeout):
        rx.settimeout(timeout)
        while True:
            try:
                got.append(rx.recvfrom(2048)[0])
            except (TimeoutError, BlockingIOError):
                return

    for k, f in enumerate(frames):
        link.send(f, now=0.0, t_run=k * 1e-3)  # t_run 1.0-1.5 s: the link is cut
        drain(0.0)  # read as they come: the socket buffer holds only a few hundred
    drain(0.2)
    link.sock.close()
    rx.close()
    c = link.counters
    assert c["cut"] == 500
    assert abs(c["tx_lost"] - 150) < 50 and abs(c["tx_corrupted"] - 135) < 50
    assert len(got) == c["tx"] == 1500 - c["tx_lost"] + c["tx_duplicated"]
    bad = 0
    for g in got:
        try:
            decode(g, keys)
        except WireError:
            bad += 1
    # Every corrupted frame fails its tag (a duplicate of one is sent twice).
    assert c["tx_corrupted"] <= bad <= 2 * c["tx_corrupted"]
    assert all(g not in frames[1000:1500] for g in got)  # nothing sent during the cut


def test_sensor_dropout_is_counted_and_marked_invalid():
    core = new_core()
    s = core.receive(sensor(1, flags=F_BODY_OK | F_SPRING_OK), PEER, 0.0)
    assert s is not None and math.isnan(s.positions[1]) and math.isfinite(s.positions[0])
    assert core.counters["sensor_dropout"] == 1
    no_spring = new_core({"spring_sensor": False})
    assert no_spring.receive(sensor(1, flags=F_BODY_OK | F_MOVER_OK), PEER, 0.0) is not None
    assert no_spring.counters["sensor_dropout"] == 0  # a board without the sensor


def test_command_names_the_sample_it_answers_and_the_delay():
    core = active_core(actuation_delay_periods=2, watchdog_timeout=1e9, link_timeout=1e9)
    s2 = core.receive(sensor(2), PEER, 0.002)
    core.receive(sensor(3), PEER, 0.003)
    pkt = cmd_of(core.command(10.0, 0.0031, answers=s2.stamp))
    assert pkt.sensor_echo == 2 and pkt.delay == 2 and pkt.target == 4
    again = cmd_of(core.command(10.0, 0.0031, answers=s2.stamp + 8e-7))  # via a message
    assert again.sensor_echo == 2 and core.counters["cmd_unmatched"] == 0
    newest = cmd_of(core.command(10.0, 0.0032))  # no stamp: the newest sample
    assert newest.sensor_echo == 3
    unknown = cmd_of(core.command(10.0, 0.0033, answers=123.0))
    assert unknown.sensor_echo == 3 and core.counters["cmd_unmatched"] == 1
    safe = cmd_of(core.command(0.0, 0.0034, safe=True))
    assert safe.delay == 0 and safe.flags & C_SAFE


def test_a_sample_is_answerable_while_its_answer_can_still_act():
    """The board applies the answer to sample k at the start of period k + delay: begun later
    than (delay - 1) periods after the sample, the answer comes too late to act."""
    for delay, period in ((3, 1e-3), (2, 2e-3)):
        core = active_core(
            actuation_delay_periods=delay, period=period, watchdog_timeout=1e9, link_timeout=1e9
        )
        s = core.receive(sensor(2), PEER, 0.010)
        last = (delay - 1) * period
        assert core.answerable(s, s.stamp)
        assert core.answerable(s, s.stamp + 0.99 * last)
        assert not core.answerable(s, s.stamp + 1.01 * last)
    core = active_core(actuation_delay_periods=1, watchdog_timeout=1e9, link_timeout=1e9)
    s = core.receive(sensor(2), PEER, 0.010)
    assert not core.answerable(s, s.stamp)  # one period: the next sample is already its time


def board_command(seq, ma, echo, delay, flags=C_ENABLE):
    """A command of the board's session (``seq`` as the bridge numbers its frames)."""
    bl = _NOW["bl"]
    bl.tx_seq = seq - 1
    return bl.encode_command(CommandPacket(0, 0, ma, flags, echo, delay), 22500)


def session_board() -> Board:
    board = Board(P, 0.3, key=KEY)
    _NOW["bl"] = board_link(board)
    return board


def test_board_applies_a_delayed_command_at_the_start_of_its_period():
    board = session_board()
    board.sensor_frame(0)  # sample 1
    assert board.on_command(board_command(1, 1000, echo=1, delay=2))  # for period 3
    assert board.current_ma == 0
    board.step()
    board.sensor_frame(0)  # sample 2: nothing scheduled, the previous (zero) holds
    assert board.current_ma == 0
    board.step()
    frame = _NOW["bl"].receive(board.sensor_frame(0))  # sample 3: the command's period begins
    assert board.current_ma == 1000 and frame.current_ma == 0  # measured over period 2
    assert board.counters["cmd_late"] == 0


def test_board_drops_and_counts_a_late_command_and_holds_the_previous():
    board = session_board()
    board.sensor_frame(0)  # sample 1
    board.on_command(board_command(1, 1000, echo=1, delay=1))
    board.step()
    board.sensor_frame(0)  # sample 2: 1000 mA applied
    assert board.current_ma == 1000
    board.step()
    board.sensor_frame(0)  # sample 3 began; the answer to sample 2 (for period 3) is late
    assert board.current_ma == 1000 and board.counters["cmd_missing"] == 1
    assert not board.on_command(board_command(2, 3000, echo=2, delay=1))
    assert board.counters["cmd_late"] == 1 and board.current_ma == 1000
    # An on-time answer is applied at its period again.
    board.on_command(board_command(3, 2000, echo=3, delay=1))
    board.step()
    board.sensor_frame(0)
    assert board.current_ma == 2000


def test_each_true_apex_counts_the_periods_of_its_hop_without_a_command():
    """Six periods left unanswered in the first hop: its true apex says so, the next one
    starts from zero (the count says which hop a stalled loop disturbed)."""
    board = session_board()
    seq = 1
    for k in range(1, 2000):
        board.sensor_frame(0)
        if not (300 <= k < 306):
            board.on_command(board_command(seq, 0, echo=k, delay=1))
            seq += 1
        board.step()
        if len(board.apexes) == 2:
            break
    per_hop = [a["unanswered_periods"] for a in board.apexes]
    assert per_hop == [6, 0] and board.counters["cmd_missing"] == 6
    assert all(a["unanswered_periods_board_behind"] == 0 for a in board.apexes)


def test_clock_mapping_is_fixed_while_active():
    core = new_core({"link_timeout": 1e9, "watchdog_timeout": 1e9})
    core.receive(sensor(1, stamp_us=1000), PEER, 10.0030)  # learned: 3 ms of delay
    core.receive(sensor(2, stamp_us=2000), PEER, 10.0021)  # less delay: learned again
    core.active = True
    stamps = [
        core.receive(sensor(k, stamp_us=1000 * k), PEER, 10.0 + 0.001 * k + d).stamp
        for k, d in ((3, 0.0004), (4, 0.0002), (5, 0.0009))  # still less delay: kept
    ]
    assert np.diff(stamps) == pytest.approx([0.001, 0.001], abs=1e-12)  # the board's spacing


def test_the_link_status_names_what_rose_and_clears_when_the_link_is_clean():
    from hopper_hardware.bridge_core import RecentFaults

    r = RecentFaults(hold=5.0)
    assert r.update(0.0, frames_dropped=0, watchdog_zeroings=0) == ""
    said = r.update(1.0, frames_dropped=0, watchdog_zeroings=1)
    assert said == "watchdog zeroings +1 in the last 5 s"  # not "0 frames dropped"
    assert r.update(2.0, frames_dropped=3, watchdog_zeroings=1) == (
        "frames dropped +3 in the last 5 s"
    )
    assert r.update(6.9, frames_dropped=3, watchdog_zeroings=1) != ""  # held
    assert r.update(7.1, frames_dropped=3, watchdog_zeroings=1) == ""  # clean again
    first = RecentFaults().update(0.0, frames_dropped=2)  # counted before the first status
    assert first.startswith("frames dropped +2")

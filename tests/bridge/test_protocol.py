"""Frame encoding, data set 1, commands, and a hypothesis fuzz test of the streaming parser."""

import math

import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from jaxwheel.bridge import protocol as P

# pywhill's parser is an independent reference for the data-set-1 byte layout.
whill_packet = pytest.importorskip("whill.whill_packet")

ALL_LENGTHS = {**P.HOST_PAYLOAD_LENGTHS, **P.CHAIR_PAYLOAD_LENGTHS}


def test_stop_frame_matches_reference_bytes():
    assert P.cmd_stop_stream() == bytes.fromhex("af0201ac")


def test_frame_xor_is_zero_and_decodes():
    frame = P.cmd_velocity(-123, 456)
    assert P.checksum(frame) == 0
    assert frame[1] == len(frame) - 2
    cmd = P.decode_command(P.decode_frame(frame))
    assert (cmd.kind, cmd.front, cmd.side, cmd.user_control) == (P.CMD_SET_VELOCITY, -123, 456, 0)


def test_decode_frame_rejects_garbage():
    frame = bytearray(P.cmd_joystick(10, -20))
    frame[-1] ^= 1
    with pytest.raises(P.ProtocolError, match="checksum"):
        P.decode_frame(bytes(frame))
    with pytest.raises(P.ProtocolError, match="LEN"):
        P.decode_frame(P.cmd_joystick(1, 1)[:-1])


def test_out_of_range_commands_rejected():
    with pytest.raises(P.ProtocolError, match="velocity front"):
        P.cmd_velocity(1501, 0)
    with pytest.raises(P.ProtocolError, match="joystick side"):
        P.cmd_joystick(0, -101)
    with pytest.raises(P.ProtocolError, match="interval_ms"):
        P.cmd_start_stream(5)


class _FakeWhill:
    """Just the attributes pywhill's parse_data_set_1 writes to."""

    def __init__(self):
        from whill import whill_data as wd

        self.joy, self.battery = wd.Joy(), wd.Battery()
        self.right_motor, self.left_motor = wd.Motor(), wd.Motor()
        self.timestamp_current = 0
        self.seq_data_set_1 = 0

    def fire_callback(self, event):
        pass


@given(
    st.integers(-100, 100), st.integers(-100, 100), st.integers(0, 100),
    st.floats(-3.14159, 3.14159), st.floats(-3.14159, 3.14159),
    st.floats(-100.0, 100.0), st.floats(-100.0, 100.0), st.integers(0, 200),
)
def test_data_set_1_matches_pywhill_layout(jf, js, batt, ra, la, rs, ls, ts):
    ds = P.DataSet1(joy_front=jf, joy_side=js, battery_level=batt, right_angle=ra, left_angle=la,
                    right_speed_kmh=rs, left_speed_kmh=ls, power_status=1, error_code=7,
                    timestamp_ms=ts)
    frame = P.encode_data_set_1(ds)
    assert frame[1] == 31
    payload = P.decode_frame(frame)
    back = P.decode_data_set_1(payload)
    ref = _FakeWhill()
    assert whill_packet.dispatch_payload(ref, list(payload))
    assert back.right_angle == pytest.approx(ref.right_motor["angle"])
    assert back.left_angle == pytest.approx(ref.left_motor["angle"])
    assert back.right_speed_kmh == pytest.approx(ref.right_motor["speed"])
    assert back.left_speed_kmh == pytest.approx(ref.left_motor["speed"])
    assert (back.joy_front, back.joy_side) == (ref.joy["front"], ref.joy["side"]) == (jf, js)
    assert ref.error_code == 7 and ref.timestamp_current == ts
    assert abs(P.wrap_angle(back.right_angle - ra)) <= 0.0005 + 1e-9
    assert abs(back.left_speed_kmh - ls) <= 0.002 + 1e-9


@given(st.floats(-0.5, 1.5), st.floats(-1.5, 1.5))
def test_velocity_units_round_trip(v, w):
    front, side = P.velocity_units(v, w, 0.496)
    v2, w2 = P.velocity_from_units(front, side, 0.496)
    assert abs(v2 - v) <= 0.5 / 900 + 1e-12
    assert abs(w2 - w) <= 0.5 / (900 * 0.496) + 1e-12
    assert P.velocity_units(math.nan, 0.1, 0.496) == (0, 0)


# ------------------------------------------------------------------ parser fuzzing

payload_st = st.sampled_from(sorted(ALL_LENGTHS)).flatmap(
    lambda cmd: st.binary(min_size=ALL_LENGTHS[cmd] - 1, max_size=ALL_LENGTHS[cmd] - 1).map(
        lambda body, cmd=cmd: bytes([cmd]) + body))


def _chunks(data: bytes, cuts: list[int]) -> list[bytes]:
    cuts = sorted({c % (len(data) + 1) for c in cuts})
    pieces, prev = [], 0
    for c in cuts + [len(data)]:
        pieces.append(data[prev:c])
        prev = c
    return pieces


@given(st.binary(max_size=600), st.lists(st.integers(0, 10_000), max_size=8),
       st.booleans())
def test_random_bytes_never_crash(data, cuts, with_table):
    parser = P.FrameParser(ALL_LENGTHS if with_table else None)
    out = []
    for piece in _chunks(data, cuts):
        out += parser.feed(piece)
    out += parser.flush()
    for payload in out:  # anything accepted is a well-formed frame present in the input
        frame = P.encode_frame(payload)
        assert frame in data
    assert parser.stats.frames_ok == len(out)


@given(st.lists(payload_st, min_size=1, max_size=12), st.lists(st.integers(0, 10_000), max_size=10))
def test_valid_frames_round_trip_in_any_chunking(payloads, cuts):
    stream = b"".join(P.encode_frame(p) for p in payloads)
    parser = P.FrameParser(ALL_LENGTHS)
    out = []
    for piece in _chunks(stream, cuts):
        out += parser.feed(piece)
    assert out == payloads
    assert parser.stats.corrupt_frames == 0 and parser.stats.skipped_bytes == 0


corruption_st = st.sampled_from(["checksum", "truncate", "length", "garbage"])


def _corrupt(frame: bytes, kind: str, k: int) -> bytes:
    if kind == "checksum":
        return frame[:-1] + bytes([frame[-1] ^ (1 + k % 255)])
    if kind == "truncate":
        return frame[: 2 + k % (len(frame) - 2)]  # keeps sync + LEN, drops >= 1 byte
    if kind == "length":
        bad = frame[1] + 1 + k % 250
        return frame[:1] + bytes([bad % 256 if bad % 256 != frame[1] else (bad + 1) % 256]) + frame[2:]
    return bytes((k * 37 + i) % 256 for i in range(1 + k % 9)).replace(b"\xaf", b"\x00")


no_sync_payload_st = payload_st.map(lambda p: p[:1] + p[1:].replace(b"\xaf", b"\x00"))


@given(st.lists(st.tuples(no_sync_payload_st, st.booleans(), corruption_st, st.integers(0, 1000)),
                min_size=1, max_size=10),
       st.lists(st.integers(0, 10_000), max_size=10), st.booleans())
def test_corrupt_frames_are_ignored_counted_and_valid_ones_survive(items, cuts, with_table):
    # Data bytes avoid 0xAF so the only sync bytes are real frame starts (an XOR-8 protocol cannot
    # resynchronise against adversarial data containing the sync byte).
    stream, valid, n_bad = b"", [], 0
    starts = []
    for payload, corrupt, kind, k in items:
        frame = P.encode_frame(payload)
        if corrupt:
            starts.append(len(stream))
            stream += _corrupt(frame, kind, k)
            n_bad += kind != "garbage"
        stream += frame
        valid.append(payload)
    # Exclude the 1/256 coincidences where a corrupted frame plus the bytes after it pass the
    # checksum (and, with a table, the length check): no parser can tell those from real frames.
    for s in starts:
        if stream[s] != P.PROTOCOL_SIGN or len(stream) < s + 2:
            continue
        n = stream[s + 1]
        end = s + n + 2
        if end <= len(stream) and n >= 2 and P.checksum(stream[s:end]) == 0:
            assume(with_table and ALL_LENGTHS.get(stream[s + 2]) != n - 1)
    parser = P.FrameParser(ALL_LENGTHS if with_table else None)
    out = []
    for piece in _chunks(stream, cuts):
        out += parser.feed(piece)
    out += parser.flush()
    assert out == valid
    assert parser.stats.corrupt_frames >= n_bad


def test_stale_partial_frame_counts_as_truncated():
    parser = P.FrameParser(ALL_LENGTHS, stale_after_s=0.05)
    frame = P.cmd_velocity(100, 0)
    assert parser.feed(frame[:4], now=0.0) == []
    # The rest never comes; the next frame arrives much later.
    out = parser.feed(P.cmd_joystick(1, 2), now=1.0)
    assert [P.decode_command(p).kind for p in out] == [P.CMD_SET_JOYSTICK]
    assert parser.stats.truncated == 1

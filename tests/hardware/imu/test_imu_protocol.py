"""The Pico line protocol: golden lines, round trip, and every kind of bad input counted."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from slider_stack.hardware.imu.protocol import (
    DecodeStats,
    ImuSample,
    LineDecoder,
    Reject,
    encode_line,
    encode_lines,
    parse_line,
)

Q = np.array([0.9990, 0.0100, -0.0350, 0.0004])
GYRO = np.array([0.0121, -0.0044, 0.001])
ACC = np.array([0.6871, 0.1964, 9.7868])
GOOD = b"0.999,0.010,-0.035,0.000,0.012,-0.004,0.001,0.687,0.196,9.787\n"


def test_encode_golden_line() -> None:
    assert encode_line(Q, GYRO, ACC) == GOOD
    assert encode_lines(np.stack([Q, Q]), np.stack([GYRO, GYRO]), np.stack([ACC, ACC])) == GOOD * 2
    with pytest.raises(ValueError, match="quat"):
        encode_line(Q[:3], GYRO, ACC)


def test_parse_good_line_normalises_quaternion() -> None:
    s = parse_line(GOOD[:-1])
    assert isinstance(s, ImuSample)
    assert np.linalg.norm(s.quat) == pytest.approx(1.0)
    np.testing.assert_allclose(s.quat, Q, atol=2e-3)
    np.testing.assert_allclose(s.gyro, [0.012, -0.004, 0.001])
    np.testing.assert_allclose(s.acc, [0.687, 0.196, 9.787])
    assert isinstance(parse_line(GOOD[:-1] + b"\r"), ImuSample)  # CRLF tolerated


@pytest.mark.parametrize(
    "line,reason",
    [
        (b"0.999,0.010,-0.035,0.000,0.012,-0.004,0.001,0.687,0.196", Reject.FIELD_COUNT),
        (b"0.999,0.010,-0.035,0.000,0.012,-0.004,0.001,0.687,0.196,9.787,1.0", Reject.FIELD_COUNT),
        (b"", Reject.FIELD_COUNT),
        (b"LSM6DSOX found!", Reject.FIELD_COUNT),
        (b"0.999,0.010,-0.035,0.000,0.012,-0.004,0.001,0.687,0.196,9.7x7", Reject.NOT_NUMBER),
        (b"0.999,0.010,-0.035,0.000,0.012,,0.001,0.687,0.196,9.787", Reject.NOT_NUMBER),
        (b"0.999,0.010,-0.035,0.000,nan,-0.004,0.001,0.687,0.196,9.787", Reject.NON_FINITE),
        (b"0.999,0.010,-0.035,0.000,0.012,-0.004,0.001,inf,0.196,9.787", Reject.NON_FINITE),
        (b"0.500,0.010,-0.035,0.000,0.012,-0.004,0.001,0.687,0.196,9.787", Reject.NOT_UNIT),
        (b"0.000,0.000,0.000,0.000,0.012,-0.004,0.001,0.687,0.196,9.787", Reject.NOT_UNIT),
        (b"0.999,0.010,\xff\x00-0.035,0.000,0.012,-0.004,0.001,0.687,0.196,9.787", Reject.GARBAGE),
        (b"1" * 500, Reject.GARBAGE),
    ],
)
def test_parse_rejects_bad_lines(line: bytes, reason: Reject) -> None:
    assert parse_line(line) is reason


def test_decoder_framing_and_counts() -> None:
    d = LineDecoder()
    # connecting mid-line: the fragment before the first newline is partial, never parsed
    out = d.feed(b"196,9.787\n" + GOOD[:20], stamp=1.0)
    assert out == [] and d.stats.partial == 1
    out = d.feed(GOOD[20:] + GOOD + b"\x13\x88garbage\x00\n" + b"1,2,3\n" + GOOD, stamp=2.0)
    assert len(out) == 3 and all(s.stamp == 2.0 for s in out)
    assert d.stats == DecodeStats(accepted=3, partial=1, garbage=1, field_count=1)
    # a lost newline: the over-long line is garbage once, however many chunks it spans
    d.feed(b"9" * 150)
    d.feed(b"9" * 150)
    d.feed(b"9" * 150 + b"\n" + GOOD)
    assert d.stats.garbage == 2 and d.stats.accepted == 4
    # a disconnect leaves an unterminated tail: partial; the next connection starts unsynced again
    d.feed(GOOD[:30])
    d.reset()
    assert d.stats.partial == 2
    d.feed(GOOD[30:] + GOOD)
    assert d.stats.partial == 3 and d.stats.accepted == 5
    assert d.stats.rejected == 3 + 2 + 1


def test_decoder_synced_accepts_first_line() -> None:
    d = LineDecoder(synced=True)
    assert len(d.feed(GOOD)) == 1


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=400))
def test_decoder_never_raises_and_accounts_for_every_line(data: bytes) -> None:
    d = LineDecoder(synced=True)
    out = d.feed(data)
    s = d.stats
    assert s.accepted == len(out)
    n_lines = data.count(b"\n")
    assert s.accepted + s.rejected <= n_lines + 1
    for sample in out:
        assert np.all(np.isfinite(sample.quat)) and abs(np.linalg.norm(sample.quat) - 1) < 1e-9


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda v: np.linalg.norm(v) > 0.1),
       st.lists(st.floats(-30, 30), min_size=6, max_size=6))
def test_round_trip_within_rounding(qv: list[float], rest: list[float]) -> None:
    q = np.array(qv) / np.linalg.norm(qv)
    s = parse_line(encode_line(q, rest[:3], rest[3:])[:-1])
    assert isinstance(s, ImuSample)
    assert np.max(np.abs(s.gyro - rest[:3])) <= 0.0005 + 1e-9
    assert np.max(np.abs(s.acc - rest[3:])) <= 0.0005 + 1e-9
    assert min(np.linalg.norm(s.quat - q), np.linalg.norm(s.quat + q)) < 2e-3


@settings(max_examples=100, deadline=None)
@given(st.lists(st.sampled_from([GOOD, b"1,2\n", b"\xff\xfe\n", b"nan" + GOOD, GOOD[:17], b"\n", b"7" * 200]),
                max_size=30),
       st.lists(st.integers(1, 80), min_size=1, max_size=40))
def test_decoding_does_not_depend_on_how_bytes_are_chunked(pieces: list[bytes], cuts: list[int]) -> None:
    data = GOOD + b"".join(pieces)
    whole = LineDecoder()
    ref = whole.feed(data)
    chunked = LineDecoder()
    out, pos, k = [], 0, 0
    while pos < len(data):
        step = cuts[k % len(cuts)]
        out += chunked.feed(data[pos:pos + step])
        pos, k = pos + step, k + 1
    assert chunked.stats == whole.stats
    assert len(out) == len(ref)
    for a, b in zip(out, ref):
        np.testing.assert_array_equal(a.acc, b.acc)


# -- the extended line and status lines (firmware/pico_imu) --------------------------------------------------------
EXT = b"0.999,0.010,-0.035,0.000,0.012,-0.004,0.001,0.687,0.196,9.787,41,123456\n"


def test_extended_line_golden_and_parsed() -> None:
    from slider_stack.hardware.imu.protocol import SEQ_MOD, TICK_MOD, encode_extended_line

    assert encode_extended_line(Q, GYRO, ACC, 41, 123456) == EXT
    assert encode_extended_line(Q, GYRO, ACC, SEQ_MOD + 41, TICK_MOD + 123456) == EXT  # wrapped
    s = parse_line(EXT[:-1])
    assert isinstance(s, ImuSample) and (s.seq, s.ticks) == (41, 123456)
    np.testing.assert_allclose(s.acc, [0.687, 0.196, 9.787])
    plain = parse_line(GOOD[:-1])
    assert plain.seq is None and plain.ticks is None  # the report's line still decodes, without them
    # MicroPython's console may end lines with CRLF: every kind of line takes it
    dec = LineDecoder(synced=True)
    assert len(dec.feed(EXT.replace(b"\n", b"\r\n") + b"\r\n#bias gx=0.1\r\n")) == 1
    assert dec.stats.rejected == 0 and dec.stats.blank == 1 and dec.last_status["bias"].values == {"gx": "0.1"}


@pytest.mark.parametrize("tail,reason", [(b",41", Reject.FIELD_COUNT), (b",41,1.5", Reject.NOT_NUMBER),
                                         (b",-1,5", Reject.NOT_NUMBER), (b",41,x", Reject.NOT_NUMBER),
                                         (b",1073741824,5", Reject.NOT_NUMBER), (b",41,5,6", Reject.FIELD_COUNT)])
def test_bad_extended_fields_rejected(tail: bytes, reason: Reject) -> None:
    assert parse_line(GOOD[:-1] + tail) is reason


def test_status_lines_kept_and_restart_the_sequence() -> None:
    line = "0.999,0.010,-0.035,0.000,0.012,-0.004,0.001,0.687,0.196,9.787,{},{}\n"
    seqs = [5, 6, 8, 9]  # one lost (7)
    data = "".join(line.format(s, 100 * s) for s in seqs)
    data += "\n#boot fw=pico_imu version=1.0 rate_hz=208\n" + line.format(1, 3)  # a reboot: no loss across it
    data += line.format(4, 9) + "#sensor state=back after_ms=600\n" + line.format(90, 10)  # 2 lost; then re-init
    data += line.format(80, 11)  # backwards without a boot line: a restart, not 2**30 lost
    dec = LineDecoder(synced=True)
    out = dec.feed(data.encode())
    st = dec.stats
    assert len(out) == 8 and st.lost == 1 + 2 and st.restarts == 3 and st.status == 2 and st.blank == 1
    assert st.rejected == 0 and st.extended == 8
    boot = dec.last_status["boot"]
    assert boot.values == {"fw": "pico_imu", "version": "1.0", "rate_hz": "208"}
    assert dec.last_status["sensor"].values["state"] == "back"
    assert [s.kind for s in dec.status_lines] == ["boot", "sensor"]


def test_bad_status_line_is_rejected_not_kept() -> None:
    dec = LineDecoder(synced=True)
    dec.feed(b"#\n#boot \xff\n")
    assert dec.stats.field_count == 1 and dec.stats.garbage == 1 and not dec.status_lines

"""The MIT codec: golden bytes per model, one-LSB round trips, clamping, reply lengths, special frames."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from slider_stack.hardware.can import models as M
from slider_stack.hardware.can import protocol as P
from slider_stack.hardware.can.errors import FrameError

MODELS = ("AK80-80", "AK10-9", "AK60-6", "AK80-9", "AK70-10", "AK80-64")

# Command p=1.0 v=2.0 kp=50 kd=1 t=3.0, by hand: p = floor((1 + 12.5) / 25 * 65535) = 35388 = 0x8A3C for every
# model (P +-12.5); kp = floor(50 / 500 * 4095) = 409 = 0x199; kd = floor(1 / 5 * 4095) = 819 = 0x333;
# v = floor((2 + V) / 2V * 4095), t = floor((3 + T) / 2T * 4095) per model:
GOLDEN_COMMANDS = {
    "AK80-80": ("8a3cd7519933382a", 3445, 2090),  # V 2.93:  4.93/5.86*4095 = 3445.1;  T 144: 147/288*4095 = 2090.2
    "AK10-9": ("8a3c8af199333871", 2223, 2161),  # V 23.24: 25.24/46.48*4095 = 2223.7; T 54: 57/108*4095 = 2161.2
    "AK60-6": ("8a3c861199333aaa", 2145, 2730),  # V 41.87: 43.87/83.74*4095 = 2145.3; T 9: 12/18*4095 = 2730
    "AK80-9": ("8a3c851199333954", 2129, 2388),  # V 50: 52/100*4095 = 2129.4;          T 18: 21/36*4095 = 2388.75
    "AK70-10": ("8a3c8511993338f5", 2129, 2293),  # V 50;                               T 25: 28/50*4095 = 2293.2
    "AK80-64": ("8a3c9ff19933382a", 2559, 2090),  # V 8: 10/16*4095 = 2559.4;            T 144 as AK80-80
}
# Reply id 7, p=-2.0, v=-1.0, t=-1.5, 35 C, no error: p = floor(10.5/25*65535) = 27524 = 0x6B84.
GOLDEN_REPLIES = {
    "AK80-80": "076b845447ea2300",
    "AK10-9": "076b847a77c62300",
    "AK60-6": "076b847ce6aa2300",
    "AK80-9": "076b847d67542300",
    "AK70-10": "076b847d67842300",
    "AK80-64": "076b846ff7ea2300",
}


def steps(r: M.Ranges) -> tuple[float, float, float, float, float]:
    return (P.lsb(-r.p_max, r.p_max, 16), P.lsb(-r.v_max, r.v_max, 12), P.lsb(0, r.kp_max, 12),
            P.lsb(0, r.kd_max, 12), P.lsb(-r.t_max, r.t_max, 12))


@pytest.mark.parametrize("model", MODELS)
def test_golden_command_bytes(model: str) -> None:
    hexs, v_int, t_int = GOLDEN_COMMANDS[model]
    data = P.encode_command(P.Command(1.0, 2.0, 50.0, 1.0, 3.0), M.ranges(model))
    assert data.hex() == hexs
    assert (data[2] << 4 | data[3] >> 4) == v_int and ((data[6] & 0xF) << 8 | data[7]) == t_int


@pytest.mark.parametrize("model", MODELS)
def test_golden_reply_bytes_both_ways(model: str) -> None:
    r = M.ranges(model)
    rep = P.decode_reply(bytes.fromhex(GOLDEN_REPLIES[model]), r)
    s = steps(r)
    assert rep.motor_id == 7 and rep.temperature == 35.0 and rep.error == 0
    assert abs(rep.position + 2.0) <= s[0] and abs(rep.velocity + 1.0) <= s[1] and abs(rep.torque + 1.5) <= s[4]
    assert P.encode_reply(P.Reply(7, -2.0, -1.0, -1.5, 35.0, 0), r, 8).hex() == GOLDEN_REPLIES[model]


def test_zero_command_is_the_well_known_frame() -> None:
    assert P.encode_command(P.Command(), M.ranges("AK60-6")).hex() == "7fff7ff0000007ff"


def test_slider_models_default_to_the_description(desc) -> None:
    for name, mm in desc.motor_models.items():
        r = M.ranges(name, desc=desc)
        assert r.firmware == M.DESCRIPTION_FIRMWARE
        assert (r.p_max, r.v_max, r.t_max, r.kp_max, r.kd_max) == (mm.p_max, mm.v_max, mm.t_max, mm.kp_max,
                                                                    mm.kd_max)
    assert M.ranges("AK10-9", "v1.1").t_max == 65.0 and M.ranges("AK10-9").t_max == 54.0
    assert set(MODELS) <= set(M.known_models())
    with pytest.raises(ValueError, match="unknown firmware"):
        M.ranges("AK60-6", "v9")
    with pytest.raises(ValueError, match="unknown AK model"):
        M.ranges("AK99-1")


@settings(max_examples=300, deadline=None)
@given(model=st.sampled_from(MODELS), u=st.lists(st.floats(0.0, 1.0), min_size=5, max_size=5))
def test_round_trip_within_one_lsb(model: str, u: list[float]) -> None:
    r = M.ranges(model)
    cmd = P.Command(r.p_max * (2 * u[0] - 1), r.v_max * (2 * u[1] - 1), r.kp_max * u[2], r.kd_max * u[3],
                    r.t_max * (2 * u[4] - 1))
    back = P.decode_command(P.encode_command(cmd, r), r)
    for got, want, step in zip((back.p, back.v, back.kp, back.kd, back.t), (cmd.p, cmd.v, cmd.kp, cmd.kd, cmd.t),
                               steps(r)):
        assert abs(got - want) <= step * (1 + 1e-9)
    rep = P.decode_reply(P.encode_reply(P.Reply(9, cmd.p, cmd.v, cmd.t), r, 6), r)
    s = steps(r)
    assert abs(rep.position - cmd.p) <= s[0] * (1 + 1e-9) and abs(rep.torque - cmd.t) <= s[4] * (1 + 1e-9)


def test_clamping_keeps_fields_apart() -> None:
    r = M.ranges("AK60-6")
    huge = P.encode_command(P.Command(1e6, -1e6, 1e6, -5.0, 1e6), r)
    edge = P.encode_command(P.Command(r.p_max, -r.v_max, r.kp_max, 0.0, r.t_max), r)
    assert huge == edge
    # a too-large velocity must not touch the kp bits sharing byte 3
    a = P.encode_command(P.Command(v=1e9, kp=0.0), r)
    assert a[3] & 0x0F == 0 and a[2] == 0xFF
    back = P.decode_command(huge, r)
    assert back.p == pytest.approx(r.p_max) and back.v == pytest.approx(-r.v_max) and back.kd == 0.0


def test_encoding_never_emits_a_special_frame() -> None:
    r = M.ranges("AK60-6")
    for t in np.linspace(r.t_max * 0.995, r.t_max, 20):
        data = P.encode_command(P.Command(r.p_max, r.v_max, r.kp_max, r.kd_max, float(t)), r)
        assert P.special_kind(data) is None


def test_special_frames() -> None:
    assert P.ENABLE.hex() == "fffffffffffffffc" and P.DISABLE.hex() == "fffffffffffffffd"
    assert P.ZERO.hex() == "fffffffffffffffe"
    assert [P.special_kind(f) for f in (P.ENABLE, P.DISABLE, P.ZERO, bytes(8))] == ["enable", "disable", "zero", None]
    with pytest.raises(FrameError, match="special"):
        P.decode_command(P.ENABLE, M.ranges("AK60-6"))


@pytest.mark.parametrize("length", P.REPLY_LENGTHS)
def test_every_reply_length(length: int) -> None:
    r = M.ranges("AK10-9")
    data = P.encode_reply(P.Reply(2, 0.5, -3.0, 4.0, 41.0, 3), r, length)
    assert len(data) == length
    rep = P.decode_reply(data, r)
    assert rep.motor_id == 2 and abs(rep.position - 0.5) < 1e-3
    assert rep.temperature == (41.0 if length >= 7 else None)
    assert rep.error == (3 if length == 8 else None)


@pytest.mark.parametrize("n", [0, 1, 5, 9])
def test_wrong_reply_lengths_raise_frame_error(n: int) -> None:
    with pytest.raises(FrameError, match="6, 7 or 8"):
        P.decode_reply(bytes(n), M.ranges("AK60-6"))


def test_temperature_offset_of_a_firmware_variant() -> None:
    r = M.Ranges("AK60-6", "test", 12.5, 45.0, 15.0, temperature_offset=40.0)
    assert P.decode_reply(P.encode_reply(P.Reply(1, 0, 0, 0, 25.0), r, 7), r).temperature == 25.0
    assert P.encode_reply(P.Reply(1, 0, 0, 0, 25.0), r, 7)[6] == 65


def test_non_finite_values_are_refused() -> None:
    r = M.ranges("AK60-6")
    with pytest.raises(ValueError, match="finite"):
        P.encode_command(P.Command(p=math.nan), r)
    with pytest.raises(ValueError, match="finite"):
        P.encode_reply(P.Reply(1, math.inf, 0, 0), r)


def test_batch_encoding_matches_scalar_per_motor(desc) -> None:
    rs = [M.motor_ranges(m) for m in desc.motors[:5]]
    p = np.array([0.1, -0.2, 3.0, 0.4, -0.5])
    frames = P.encode_commands(p, 1.0, [300, 50, 3.7, 20, 20], [5, 5, 0.5, 1, 1], -0.5, rs)
    assert frames.shape == (5, 8) and frames.dtype == np.uint8
    for i, r in enumerate(rs):
        kp = [300, 50, 3.7, 20, 20][i]
        kd = [5, 5, 0.5, 1, 1][i]
        assert bytes(frames[i]) == P.encode_command(P.Command(p[i], 1.0, kp, kd, -0.5), r)


def test_one_bus_of_commands_packs_like_the_numpy_batch(desc) -> None:
    # a bus's few motors take a plain-float path (the 100 Hz loop); many rows take numpy: the bytes must agree,
    # out-of-range values, the special-frame guard and NaN refusal included
    rs = [M.motor_ranges(m) for m in desc.motors[:5]]
    rng = np.random.default_rng(7)
    for _ in range(200):
        f = [rng.uniform(-1.3, 1.3, 5) * [r.p_max for r in rs], rng.uniform(-1.3, 1.3, 5) * [r.v_max for r in rs],
             rng.uniform(-0.2, 1.3, 5) * [r.kp_max for r in rs], rng.uniform(-0.2, 1.3, 5) * [r.kd_max for r in rs],
             rng.uniform(-1.3, 1.3, 5) * [r.t_max for r in rs]]
        few = P.encode_commands(*f, rs)
        many = P.encode_commands(*(np.tile(a, 4) for a in f), rs * 4)  # 20 rows: the numpy path
        np.testing.assert_array_equal(few, many[:5])
    edge = [np.array([r.p_max for r in rs]), np.array([r.v_max for r in rs]), np.array([r.kp_max for r in rs]),
            np.array([r.kd_max for r in rs]), np.array([r.t_max for r in rs]) * 0.999]
    few = P.encode_commands(*edge, rs)
    assert all(P.special_kind(bytes(row)) is None for row in few)
    np.testing.assert_array_equal(few, P.encode_commands(*(np.tile(a, 4) for a in edge), rs * 4)[:5])
    np.testing.assert_array_equal(P.encode_commands(0.5, 0.0, 10.0, 1.0, 0.0, rs[0]),
                                  P.encode_commands([0.5] * 20, 0.0, 10.0, 1.0, 0.0, [rs[0]] * 20)[:1])
    with pytest.raises(ValueError, match="finite"):
        P.encode_commands([0.0, math.nan, 0, 0, 0], 0.0, 1.0, 1.0, 0.0, rs)


def test_the_command_packer_equals_the_numpy_codec_on_random_and_edge_values():
    """The loop's per-bus packer (plain floats, one 64-bit word per frame) against the vectorised codec."""
    from slider_stack.hardware.can.models import motor_ranges
    from slider_stack.robot import description as D

    rs = [motor_ranges(m) for m in D.default().motors]
    rng = np.random.default_rng(7)
    packer = P.CommandPacker(rs)
    for k in range(400):
        scale = 2.0 if k % 2 else 0.5  # beyond every range half the time: the clamps
        f = [rng.uniform(-scale, scale, len(rs)) * np.array([getattr(r, a) for r in rs])
             for a in ("p_max", "v_max", "kp_max", "kd_max", "t_max")]
        if k % 7 == 0:  # exact range ends, zeros
            f = [np.where(rng.random(len(rs)) < 0.5, np.sign(a) * np.asarray(m), 0.0) for a, m in
                 zip(f, ([r.p_max for r in rs], [r.v_max for r in rs], [r.kp_max for r in rs],
                         [r.kd_max for r in rs], [r.t_max for r in rs]))]
        many = P.encode_commands(*(np.tile(a, 2) for a in f), rs * 2)[:len(rs)]  # 20 rows: the numpy path
        got = np.frombuffer(b"".join(packer.pack(*(a.tolist() for a in f))), np.uint8).reshape(-1, 8)
        np.testing.assert_array_equal(got, many)
    top = [[r.p_max for r in rs], [r.v_max for r in rs], [r.kp_max for r in rs], [r.kd_max for r in rs],
           [r.t_max * 0.9999 for r in rs]]  # every field at its top code but torque's last: never a special frame
    for frame in packer.pack(*top):
        assert P.special_kind(frame) is None
    with pytest.raises(ValueError, match="finite"):
        packer.pack([math.inf] * len(rs), *top[1:])

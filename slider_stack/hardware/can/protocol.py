"""The MIT mini-cheetah CAN protocol of the CubeMars AK motors: a pure codec, no I/O.

Command (8 bytes, to the motor's id): position 16 bit, velocity 12, kp 12, kd 12, feed-forward torque 12, big
endian, packed p[15:8] p[7:0] v[11:4] v[3:0]|kp[11:8] kp[7:0] kd[11:4] kd[3:0]|t[11:8] t[7:0].
Reply (6, 7 or 8 bytes): motor id, position 16, velocity 12, torque 12, then temperature (byte 6) and an error
code (byte 7) on firmwares that send them. Special frames: FF x7 then FC (enable), FD (disable), FE (set zero).

Every value is clamped to its range before packing: an unclamped value would overflow into the next field.
Quantisation truncates like the motors' reference firmware: a value round-trips within one LSB.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from slider_stack.hardware.can.errors import FrameError
from slider_stack.hardware.can.models import Ranges

Array = npt.NDArray[np.float64]
SpecialKind = Literal["enable", "disable", "zero"]

ENABLE = bytes([0xFF] * 7 + [0xFC])
DISABLE = bytes([0xFF] * 7 + [0xFD])
ZERO = bytes([0xFF] * 7 + [0xFE])
SPECIAL: dict[bytes, SpecialKind] = {ENABLE: "enable", DISABLE: "disable", ZERO: "zero"}
REPLY_LENGTHS = (6, 7, 8)
ERROR_CODES = {
    0: "no fault",
    1: "motor over-temperature",
    2: "over-current",
    3: "over-voltage",
    4: "under-voltage",
    5: "encoder fault",
    6: "MOSFET over-temperature",
    7: "motor stall",
}


@dataclass(frozen=True)
class Command:
    """One MIT command: position (rad), velocity (rad/s), kp (Nm/rad), kd (Nm s/rad), feed-forward torque (Nm)."""

    p: float = 0.0
    v: float = 0.0
    kp: float = 0.0
    kd: float = 0.0
    t: float = 0.0


@dataclass(frozen=True)
class Reply:
    """One decoded reply: motor id, position (rad), velocity (rad/s), torque (Nm); temperature (C), error code."""

    motor_id: int
    position: float
    velocity: float
    torque: float
    temperature: float | None = None
    error: int | None = None


def lsb(lo: float, hi: float, bits: int) -> float:
    """One quantisation step of a ``bits``-wide field spanning [lo, hi]."""
    return (hi - lo) / ((1 << bits) - 1)


def float_to_uint(x: npt.ArrayLike, lo: npt.ArrayLike, hi: npt.ArrayLike, bits: int) -> npt.NDArray[np.int64]:
    """Clamp ``x`` to [lo, hi] and quantise it to an unsigned ``bits``-wide integer (truncating)."""
    x = np.clip(np.asarray(x, dtype=float), lo, hi)
    span = np.asarray(hi, dtype=float) - np.asarray(lo, dtype=float)
    return np.floor((x - lo) * ((1 << bits) - 1) / span).astype(np.int64)


def uint_to_float(u: npt.ArrayLike, lo: npt.ArrayLike, hi: npt.ArrayLike, bits: int) -> Array:
    """The value an unsigned ``bits``-wide integer stands for in [lo, hi]."""
    span = np.asarray(hi, dtype=float) - np.asarray(lo, dtype=float)
    return np.asarray(u, dtype=float) * span / ((1 << bits) - 1) + lo


def _u2f(u: int, lo: float, hi: float, bits: int) -> float:
    # scalar uint_to_float without numpy: the reader thread decodes thousands of replies a second
    return u * (hi - lo) / ((1 << bits) - 1) + lo


def _f2u(x: float, lo: float, hi: float, bits: int) -> int:
    return math.floor((min(max(x, lo), hi) - lo) * ((1 << bits) - 1) / (hi - lo))


def special_kind(data: bytes | bytearray) -> SpecialKind | None:
    """``enable``, ``disable`` or ``zero`` for a special frame, else None."""
    return SPECIAL.get(bytes(data))


def encode_commands(
    p: npt.ArrayLike, v: npt.ArrayLike, kp: npt.ArrayLike, kd: npt.ArrayLike, t: npt.ArrayLike,
    ranges: Sequence[Ranges] | Ranges,
) -> npt.NDArray[np.uint8]:
    """Pack N commands (each argument shape (N,) or scalar) into an (N, 8) uint8 array, one row per motor.

    Values are clamped to each motor's ranges first. A command that would pack to a special frame (every field at
    its maximum) gets its torque field moved to the last code so a motor never mistakes it for enable/disable/zero.
    """
    rs = [ranges] if isinstance(ranges, Ranges) else list(ranges)
    if len(rs) <= _SCALAR_MAX and all(np.ndim(a) <= 1 for a in (p, v, kp, kd, t)):
        return _encode_commands_scalar(p, v, kp, kd, t, rs)
    p_max = np.array([r.p_max for r in rs])
    v_max = np.array([r.v_max for r in rs])
    t_max = np.array([r.t_max for r in rs])
    kp_max = np.array([r.kp_max for r in rs])
    kd_max = np.array([r.kd_max for r in rs])
    fields = [np.asarray(a, dtype=float) for a in (p, v, kp, kd, t)]
    if any(not np.all(np.isfinite(a)) for a in fields):
        raise ValueError("encode_commands: every value must be finite (check the goal for NaN/inf)")
    pi = float_to_uint(fields[0], -p_max, p_max, 16)
    vi = float_to_uint(fields[1], -v_max, v_max, 12)
    kpi = float_to_uint(fields[2], 0.0, kp_max, 12)
    kdi = float_to_uint(fields[3], 0.0, kd_max, 12)
    ti = float_to_uint(fields[4], -t_max, t_max, 12)
    pi, vi, kpi, kdi, ti = np.broadcast_arrays(pi, vi, kpi, kdi, ti)
    out = np.empty(pi.shape + (8,), dtype=np.uint8)
    out[..., 0] = pi >> 8
    out[..., 1] = pi & 0xFF
    out[..., 2] = vi >> 4
    out[..., 3] = ((vi & 0xF) << 4) | (kpi >> 8)
    out[..., 4] = kpi & 0xFF
    out[..., 5] = kdi >> 4
    out[..., 6] = ((kdi & 0xF) << 4) | (ti >> 8)
    out[..., 7] = ti & 0xFF
    collide = np.all(out[..., :7] == 0xFF, axis=-1) & (out[..., 7] >= 0xFC) & (out[..., 7] <= 0xFE)
    out[collide, 7] = 0xFF
    return out.reshape(-1, 8)


_SCALAR_MAX = 16  # up to this many motors (a bus): plain floats, about 3x faster than numpy for five commands


def _encode_commands_scalar(p: npt.ArrayLike, v: npt.ArrayLike, kp: npt.ArrayLike, kd: npt.ArrayLike,
                            t: npt.ArrayLike, rs: list[Ranges]) -> npt.NDArray[np.uint8]:
    """encode_commands for one bus's few motors, field by field in Python floats (the same arithmetic)."""
    cols = [np.asarray(a, dtype=float).ravel().tolist() for a in (p, v, kp, kd, t)]
    n = max(len(rs), *(len(c) for c in cols))
    if len(rs) not in (1, n) or any(len(c) not in (1, n) for c in cols):
        raise ValueError(f"encode_commands: shapes do not broadcast ({len(rs)} ranges, "
                         f"{[len(c) for c in cols]} values)")
    full = [c * n if len(c) == 1 else c for c in cols]
    frames = CommandPacker(rs * n if len(rs) == 1 else rs).pack(*full)
    return np.frombuffer(b"".join(frames), dtype=np.uint8).reshape(n, 8)


_SPECIAL_LO, _SPECIAL_HI, _ALL_ONES = 0xFFFFFFFFFFFFFFFC, 0xFFFFFFFFFFFFFFFE, 0xFFFFFFFFFFFFFFFF


class CommandPacker:
    """``encode_commands`` for a fixed list of motors (one bus), on plain floats with each motor's field ranges
    precomputed: the command's five fields as one 64-bit big-endian word (p 16, v 12, kp 12, kd 12, t 12 bits),
    the same clamping and truncation as ``_f2u``, the same move off a special frame."""

    __slots__ = ("_k", "n")

    def __init__(self, ranges: Sequence[Ranges]) -> None:
        # per motor: (lo, hi, hi - lo) of p, v and t; kp_max, kd_max (their lo is 0)
        self._k = tuple((-r.p_max, r.p_max, r.p_max - -r.p_max, -r.v_max, r.v_max, r.v_max - -r.v_max,
                         r.kp_max, r.kp_max - 0.0, r.kd_max, r.kd_max - 0.0, -r.t_max, r.t_max, r.t_max - -r.t_max)
                        for r in ranges)
        self.n = len(self._k)

    def pack(self, p: Sequence[float], v: Sequence[float], kp: Sequence[float], kd: Sequence[float],
             t: Sequence[float]) -> list[bytes]:
        """One 8-byte frame per motor from five sequences of ``n`` floats; ValueError if one is not finite."""
        out = []
        isfinite, floor = math.isfinite, math.floor
        for pf, vf, kpf, kdf, tf, (plo, phi, psp, vlo, vhi, vsp, kpm, kps, kdm, kds, tlo, thi, tsp) in zip(
                p, v, kp, kd, t, self._k, strict=True):
            if not (isfinite(pf) and isfinite(vf) and isfinite(kpf) and isfinite(kdf) and isfinite(tf)):
                raise ValueError("encode_commands: every value must be finite (check the goal for NaN/inf)")
            word = (floor((min(max(pf, plo), phi) - plo) * 65535 / psp) << 48
                    | floor((min(max(vf, vlo), vhi) - vlo) * 4095 / vsp) << 36
                    | floor((min(max(kpf, 0.0), kpm) - 0.0) * 4095 / kps) << 24
                    | floor((min(max(kdf, 0.0), kdm) - 0.0) * 4095 / kds) << 12
                    | floor((min(max(tf, tlo), thi) - tlo) * 4095 / tsp))
            if _SPECIAL_LO <= word <= _SPECIAL_HI:
                word = _ALL_ONES  # never a special frame
            out.append(word.to_bytes(8, "big"))
        return out


def encode_command(cmd: Command, ranges: Ranges) -> bytes:
    """Pack one command into its 8 data bytes (clamped to ``ranges``); ValueError if a field is not finite."""
    return bytes(encode_commands(cmd.p, cmd.v, cmd.kp, cmd.kd, cmd.t, ranges)[0])


def decode_command(data: bytes | bytearray, ranges: Ranges) -> Command:
    """Unpack an 8-byte command (the motor's side); FrameError for another length or a special frame."""
    if len(data) != 8:
        raise FrameError(f"a command is 8 bytes, got {len(data)}")
    if special_kind(data):
        raise FrameError(f"{bytes(data).hex()} is the special frame {special_kind(data)!r}, not a command")
    b = data
    pi = (b[0] << 8) | b[1]
    vi = (b[2] << 4) | (b[3] >> 4)
    kpi = ((b[3] & 0xF) << 8) | b[4]
    kdi = (b[5] << 4) | (b[6] >> 4)
    ti = ((b[6] & 0xF) << 8) | b[7]
    r = ranges
    return Command(
        _u2f(pi, -r.p_max, r.p_max, 16),
        _u2f(vi, -r.v_max, r.v_max, 12),
        _u2f(kpi, 0.0, r.kp_max, 12),
        _u2f(kdi, 0.0, r.kd_max, 12),
        _u2f(ti, -r.t_max, r.t_max, 12),
    )


def encode_reply(reply: Reply, ranges: Ranges, length: int = 8) -> bytes:
    """Pack a reply into 6, 7 or 8 bytes (the motor's side), clamping each field; temperature saturates 0..255."""
    if length not in REPLY_LENGTHS:
        raise ValueError(f"reply length must be one of {REPLY_LENGTHS}, got {length}")
    if not 0 <= reply.motor_id <= 0xFF:
        raise ValueError(f"reply motor_id must fit one byte (0..255), got {reply.motor_id}")
    vals = (reply.position, reply.velocity, reply.torque)
    if not all(math.isfinite(x) for x in vals):
        raise ValueError(f"reply fields must be finite, got {vals}")
    r = ranges
    pi = _f2u(reply.position, -r.p_max, r.p_max, 16)
    vi = _f2u(reply.velocity, -r.v_max, r.v_max, 12)
    ti = _f2u(reply.torque, -r.t_max, r.t_max, 12)
    out = bytearray([reply.motor_id, pi >> 8, pi & 0xFF, vi >> 4, ((vi & 0xF) << 4) | (ti >> 8), ti & 0xFF])
    if length >= 7:
        temp = 0.0 if reply.temperature is None else reply.temperature
        out.append(int(min(255, max(0, round(temp + r.temperature_offset)))))
    if length == 8:
        out.append(int(reply.error or 0) & 0xFF)
    return bytes(out)


def decode_reply(data: bytes | bytearray, ranges: Ranges) -> Reply:
    """Unpack a 6-, 7- or 8-byte reply; FrameError for any other length."""
    n = len(data)
    if n not in REPLY_LENGTHS:
        raise FrameError(f"a reply is 6, 7 or 8 bytes, got {n}")
    b = data
    pi = (b[1] << 8) | b[2]
    vi = (b[3] << 4) | (b[4] >> 4)
    ti = ((b[4] & 0xF) << 8) | b[5]
    r = ranges
    return Reply(
        motor_id=b[0],
        position=_u2f(pi, -r.p_max, r.p_max, 16),
        velocity=_u2f(vi, -r.v_max, r.v_max, 12),
        torque=_u2f(ti, -r.t_max, r.t_max, 12),
        temperature=float(b[6]) - r.temperature_offset if n >= 7 else None,
        error=int(b[7]) if n == 8 else None,
    )


def reply_id(data: bytes | bytearray) -> int:
    """The motor id a reply comes from (byte 0); FrameError for a frame too short to be a reply."""
    if len(data) not in REPLY_LENGTHS:
        raise FrameError(f"a reply is 6, 7 or 8 bytes, got {len(data)}")
    return data[0]

"""The Pico's IMU line protocol (report section 3.1): a pure encoder and a robust, counting decoder.

One sample per line, ASCII, ten comma-separated numbers rounded to three decimals, ``\\n``-terminated:

    w,x,y,z,gx,gy,gz,ax,ay,az        e.g. ``0.999,0.010,-0.035,0.000,0.012,-0.004,0.001,0.687,0.196,9.787``

quaternion = orientation of the IMU in the world (see filter.py), gyro rad/s, acceleration m/s^2, all in the IMU
frame. (The report's listing ends ``acc.x, acc.y, acc.x``: a typo for ``acc.z``.) The nominal 115200 baud is
that of the Pico's USB virtual serial port, which ignores it: at 208 Hz the lines need about 13 kB/s, more than
a real 115200-baud UART carries (11.5 kB/s), so a hardware UART link would need a higher baud or a lower rate.

The decoder never raises on input: each line is either one ImuSample or one counted rejection (DecodeStats).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from enum import Enum

import numpy as np

FIELD_NAMES = ("w", "x", "y", "z", "gx", "gy", "gz", "ax", "ay", "az")
N_FIELDS = len(FIELD_NAMES)
DECIMALS = 3
PICO_BAUD = 115200
MAX_LINE_BYTES = 160  # a valid line is at most about 10 * 9 + 10 bytes; longer means a lost newline
UNIT_TOLERANCE = 0.02  # |norm(q) - 1| allowed; three-decimal rounding moves the norm by at most about 0.001


@dataclass(frozen=True)
class ImuSample:
    """One decoded line: orientation (4,) [w,x,y,z] unit, gyro (3,) rad/s, acc (3,) m/s^2, host stamp s."""

    quat: np.ndarray
    gyro: np.ndarray
    acc: np.ndarray
    stamp: float = math.nan  # host monotonic clock when the line completed; NaN when not stamped


class Reject(Enum):
    """Why a line was rejected; the value is the DecodeStats field counting it."""

    PARTIAL = "partial"  # cut-off fragment: before the first newline after (re)connecting, or left at a disconnect
    GARBAGE = "garbage"  # bytes outside printable ASCII, or a line too long to be one sample (lost newline)
    FIELD_COUNT = "field_count"  # not exactly ten comma-separated fields (also: empty lines, boot messages)
    NOT_NUMBER = "not_number"  # a field that does not parse as a decimal number
    NON_FINITE = "non_finite"  # NaN or inf in any field
    NOT_UNIT = "not_unit"  # quaternion norm further than UNIT_TOLERANCE from 1


@dataclass(frozen=True)
class DecodeStats:
    """Counts of accepted samples and of rejected lines, by reason."""

    accepted: int = 0
    partial: int = 0
    garbage: int = 0
    field_count: int = 0
    not_number: int = 0
    non_finite: int = 0
    not_unit: int = 0

    @property
    def rejected(self) -> int:
        """All rejected lines together."""
        return sum(getattr(self, f.name) for f in fields(self) if f.name != "accepted")


def encode_line(quat: np.ndarray, gyro: np.ndarray, acc: np.ndarray) -> bytes:
    """The line the Pico prints for one sample: (4,), (3,), (3,) -> b'w,x,y,z,gx,gy,gz,ax,ay,az\\n'."""
    values = np.concatenate((np.ravel(quat), np.ravel(gyro), np.ravel(acc)))
    if values.shape != (N_FIELDS,):
        raise ValueError(f"encode_line needs quat (4,), gyro (3,), acc (3,); got {values.shape[0]} values")
    return (",".join(f"{v:.{DECIMALS}f}" for v in values) + "\n").encode("ascii")


def encode_lines(quat: np.ndarray, gyro: np.ndarray, acc: np.ndarray) -> bytes:
    """Many samples at once: (T, 4), (T, 3), (T, 3) -> T lines."""
    return b"".join(encode_line(q, g, a) for q, g, a in zip(quat, gyro, acc))


_PRINTABLE = bytes(range(0x20, 0x7F))


def parse_line(line: bytes) -> ImuSample | Reject:
    """One line without its newline (a trailing ``\\r`` is allowed) -> ImuSample or the Reject reason."""
    if line.endswith(b"\r"):
        line = line[:-1]
    if len(line) > MAX_LINE_BYTES or line.translate(None, _PRINTABLE):
        return Reject.GARBAGE
    parts = line.split(b",")
    if len(parts) != N_FIELDS:
        return Reject.FIELD_COUNT
    try:
        values = [float(p) for p in parts]
    except ValueError:
        return Reject.NOT_NUMBER
    if not all(math.isfinite(v) for v in values):
        return Reject.NON_FINITE
    quat = np.array(values[:4])
    norm = math.sqrt(float(quat @ quat))
    if abs(norm - 1.0) > UNIT_TOLERANCE:
        return Reject.NOT_UNIT
    return ImuSample(quat=quat / norm, gyro=np.array(values[4:7]), acc=np.array(values[7:10]))


class LineDecoder:
    """Splits a byte stream into lines and parses them; counts every rejection (not thread-safe: one per reader).

    The first fragment after construction or reset() is treated as partial unless ``synced=True`` (the stream is
    known to start at a line boundary); bytes left unterminated at reset() are counted as partial.
    """

    def __init__(self, synced: bool = False) -> None:
        self._buf = bytearray()
        self._synced = synced
        self._overflow = False  # inside an over-long line: drop until its newline
        self._counts = {f.name: 0 for f in fields(DecodeStats)}

    @property
    def stats(self) -> DecodeStats:
        """Snapshot of the counters."""
        return DecodeStats(**self._counts)

    @property
    def buffered(self) -> int:
        """Bytes of an unterminated line held, waiting for its newline."""
        return len(self._buf)

    def feed(self, data: bytes, stamp: float = math.nan) -> list[ImuSample]:
        """Bytes in, the samples of every line they complete out (in order), each stamped with ``stamp``."""
        out: list[ImuSample] = []
        start = 0
        while True:
            nl = data.find(b"\n", start)
            if nl < 0:
                break
            self._line(bytes(self._buf) + data[start:nl], stamp, out)
            self._buf.clear()
            start = nl + 1
        rest = data[start:]
        if len(self._buf) + len(rest) > MAX_LINE_BYTES:
            if not self._overflow:
                self._overflow = True
                self._counts["garbage" if self._synced else "partial"] += 1
            self._buf.clear()
        else:
            self._buf += rest
        return out

    def reset(self) -> None:
        """The stream broke (disconnect): drop and count the unterminated tail; resync on the next newline."""
        if self._buf and not self._overflow:
            self._counts["partial"] += 1
        self._buf.clear()
        self._overflow = False
        self._synced = False

    def _line(self, line: bytes, stamp: float, out: list[ImuSample]) -> None:
        if self._overflow:  # the end of an over-long line, already counted
            self._overflow = False
            self._synced = True
            return
        if not self._synced:
            self._synced = True
            if line:  # a fragment of a line whose start we missed
                self._counts["partial"] += 1
                return
            return  # the stream started exactly at a line boundary
        result = parse_line(line)
        if isinstance(result, Reject):
            self._counts[result.value] += 1
            return
        self._counts["accepted"] += 1
        out.append(ImuSample(result.quat, result.gyro, result.acc, stamp))

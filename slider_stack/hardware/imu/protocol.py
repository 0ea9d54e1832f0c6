"""The Pico's IMU line protocol (report section 3.1): a pure encoder and a robust, counting decoder.

One sample per line, ASCII, ten comma-separated numbers rounded to three decimals, ``\\n``-terminated:

    w,x,y,z,gx,gy,gz,ax,ay,az        e.g. ``0.999,0.010,-0.035,0.000,0.012,-0.004,0.001,0.687,0.196,9.787``

quaternion = orientation of the IMU in the world (see filter.py), gyro rad/s, acceleration m/s^2, all in the IMU
frame. (The report's listing ends ``acc.x, acc.y, acc.x``: a typo for ``acc.z``.) The nominal 115200 baud is
that of the Pico's USB virtual serial port, which ignores it: at 208 Hz the lines need about 13 kB/s, more than
a real 115200-baud UART carries (11.5 kB/s), so a hardware UART link would need a higher baud or a lower rate.

Extended form (firmware/pico_imu; the decoder takes both, line by line): the same ten fields, then the sequence
number and the sensor's timestamp, both decimal integers:

    w,x,y,z,gx,gy,gz,ax,ay,az,seq,ticks

``seq`` counts the sensor's data-ready events (not lines written), modulo SEQ_MOD, so a gap is samples lost on the
way; ``ticks`` is the LSM6DSOX timestamp counter (TICK_S per tick, modulo TICK_MOD). A line starting with ``#`` is
a status line, ``#KIND key=value ...`` (``#boot``, ``#bias``, ``#sensor``, ``#perf``): counted and kept, not
rejected. ``#boot`` (the firmware started) and ``#sensor state=back`` (the sensor was re-initialised) restart the
sequence, so the gap across them is not counted as loss.

The decoder never raises on input: each line is one ImuSample, one StatusLine, or one counted rejection
(DecodeStats).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, fields
from enum import Enum

import numpy as np

FIELD_NAMES = ("w", "x", "y", "z", "gx", "gy", "gz", "ax", "ay", "az")
N_FIELDS = len(FIELD_NAMES)
N_FIELDS_EXTENDED = N_FIELDS + 2  # + seq, ticks
SEQ_MOD = 1 << 30  # the firmware's sequence wraps here (a MicroPython small int on the RP2040)
TICK_MOD = 1 << 32  # the LSM6DSOX timestamp counter is 32 bits
TICK_S = 25e-6  # one timestamp tick (LSM6DSOX typical)
STATUS_PREFIX = b"#"
RESTART_KINDS = ("boot",)  # status kinds after which the sequence starts over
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
    seq: int | None = None  # extended line: data-ready event count (mod SEQ_MOD); None for the report's line
    ticks: int | None = None  # extended line: sensor timestamp, TICK_S each (mod TICK_MOD)


@dataclass(frozen=True)
class StatusLine:
    """A ``#KIND key=value ...`` line from the firmware: its kind, its fields (strings), the raw text."""

    kind: str
    values: dict[str, str] = field(default_factory=dict)
    text: str = ""
    stamp: float = math.nan

    @property
    def restarts_sequence(self) -> bool:
        """True when the firmware's sequence starts over after this line (boot, or the sensor re-initialised)."""
        return self.kind in RESTART_KINDS or (self.kind == "sensor" and self.values.get("state") == "back")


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
    """Counts of accepted samples, of rejected lines by reason, of status lines, and of samples lost by sequence."""

    accepted: int = 0
    partial: int = 0
    garbage: int = 0
    field_count: int = 0
    not_number: int = 0
    non_finite: int = 0
    not_unit: int = 0
    status: int = 0  # '#' lines (not rejections)
    blank: int = 0  # empty lines (not rejections: the firmware starts with one to end a line cut by a reset)
    lost: int = 0  # extended lines only: samples missing between consecutive sequence numbers
    restarts: int = 0  # sequence starts over: after #boot / #sensor state=back, or a sequence that went backwards
    extended: int = 0  # accepted samples that carried seq and ticks

    @property
    def rejected(self) -> int:
        """All rejected lines together."""
        return sum(getattr(self, r.value) for r in Reject)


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


def encode_extended_line(quat: np.ndarray, gyro: np.ndarray, acc: np.ndarray, seq: int, ticks: int) -> bytes:
    """The extended line: the report's ten fields, then seq and ticks (wrapped to SEQ_MOD and TICK_MOD)."""
    return encode_line(quat, gyro, acc)[:-1] + b",%d,%d\n" % (int(seq) % SEQ_MOD, int(ticks) % TICK_MOD)


def parse_status(line: bytes) -> StatusLine | Reject:
    """A ``#KIND key=value ...`` line (printable ASCII) -> StatusLine; words without ``=`` are kept under ``_``."""
    if line.endswith(b"\r"):
        line = line[:-1]
    if len(line) > MAX_LINE_BYTES or line.translate(None, _PRINTABLE):
        return Reject.GARBAGE
    words = line[1:].decode("ascii").split()
    if not words:
        return Reject.FIELD_COUNT
    values: dict[str, str] = {}
    for w in words[1:]:
        k, eq, v = w.partition("=")
        if eq:
            values[k] = v
        else:
            values["_"] = (values["_"] + " " + w) if "_" in values else w
    return StatusLine(kind=words[0], values=values, text=line.decode("ascii"))


def parse_line(line: bytes) -> ImuSample | Reject:
    """One line without its newline (a trailing ``\\r`` is allowed) -> ImuSample or the Reject reason."""
    if line.endswith(b"\r"):
        line = line[:-1]
    if len(line) > MAX_LINE_BYTES or line.translate(None, _PRINTABLE):
        return Reject.GARBAGE
    parts = line.split(b",")
    seq = ticks = None
    if len(parts) == N_FIELDS_EXTENDED:
        try:
            seq, ticks = int(parts[10]), int(parts[11])
        except ValueError:
            return Reject.NOT_NUMBER
        if not (0 <= seq < SEQ_MOD and 0 <= ticks < TICK_MOD):
            return Reject.NOT_NUMBER
        parts = parts[:N_FIELDS]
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
    return ImuSample(quat=quat / norm, gyro=np.array(values[4:7]), acc=np.array(values[7:10]), seq=seq, ticks=ticks)


class LineDecoder:
    """Splits a byte stream into lines and parses them; counts every rejection (not thread-safe: one per reader).

    The first fragment after construction or reset() is treated as partial unless ``synced=True`` (the stream is
    known to start at a line boundary); bytes left unterminated at reset() are counted as partial. Status lines
    are kept (the last one of each kind, and the last ``keep_status`` in order); extended lines' sequence gaps are
    counted as lost samples.
    """

    def __init__(self, synced: bool = False, keep_status: int = 32) -> None:
        self._buf = bytearray()
        self._synced = synced
        self._overflow = False  # inside an over-long line: drop until its newline
        self._counts = {f.name: 0 for f in fields(DecodeStats)}
        self._last_seq: int | None = None
        self.status_lines: deque[StatusLine] = deque(maxlen=keep_status)
        self.last_status: dict[str, StatusLine] = {}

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
        if line in (b"", b"\r"):
            self._counts["blank"] += 1
            return
        if line.startswith(STATUS_PREFIX):
            status = parse_status(line)
            if isinstance(status, Reject):
                self._counts[status.value] += 1
                return
            status = StatusLine(status.kind, status.values, status.text, stamp)
            self._counts["status"] += 1
            self.status_lines.append(status)
            self.last_status[status.kind] = status
            if status.restarts_sequence:
                self._restart()
            return
        result = parse_line(line)
        if isinstance(result, Reject):
            self._counts[result.value] += 1
            return
        self._counts["accepted"] += 1
        if result.seq is not None:
            self._counts["extended"] += 1
            self._sequence(result.seq)
        out.append(ImuSample(result.quat, result.gyro, result.acc, stamp, result.seq, result.ticks))

    def _restart(self) -> None:
        if self._last_seq is not None:
            self._counts["restarts"] += 1
        self._last_seq = None

    def _sequence(self, seq: int) -> None:
        if self._last_seq is not None:
            gap = (seq - self._last_seq - 1) % SEQ_MOD
            if gap >= SEQ_MOD // 2:  # went backwards (a reboot whose #boot line was lost, a repeat): start over
                self._counts["restarts"] += 1
                gap = 0
            self._counts["lost"] += gap
        self._last_seq = seq

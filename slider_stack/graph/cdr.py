"""Fixed-layout CDR codec for the hot-path messages: a Header, a name list, then numeric sequences.

JointState, JointCommand, MotorCommand and MotorState all have that shape. Their name list and frame id do not
change from one message to the next, so the encoder caches those bytes and only packs the stamp and the arrays
(numpy), and the decoder recognises a repeated name block with one byte comparison. The bytes are plain
little-endian XCDR1 (what ROS 2 Humble's rmw_cyclonedds writes): tests compare them with `rosbags` and with the
generic Cyclone serializer. Measured about 10x faster than the generic IdlStruct path (`slider bench graph`).
"""

from __future__ import annotations

import struct
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from slider_stack.graph import messages as M
from slider_stack.graph.rosidl import fields as ros_fields

ENCAPSULATION_CDR_LE = b"\x00\x01\x00\x00"
_PRIMITIVE_DTYPE = {"float64": "<f8", "float32": "<f4", "int32": "<i4", "uint32": "<u4", "uint8": "u1",
                    "int8": "i1", "int16": "<i2", "uint16": "<u2", "int64": "<i8", "uint64": "<u8"}


@dataclass(frozen=True)
class ArrayMessage:
    """A decoded hot-path message: stamp (ns), frame id, names and one numpy array per numeric field."""

    stamp_ns: int
    frame_id: str
    names: tuple[str, ...]
    fields: Mapping[str, np.ndarray]

    def __getitem__(self, key: str) -> np.ndarray:
        return self.fields[key]


def _pad(offset: int, align: int) -> int:
    return (-offset) % align


def _strings(values: Sequence[str], offset: int) -> bytes:
    """CDR for a sequence<string> starting at payload offset `offset` (a multiple of 4)."""
    out = [struct.pack("<I", len(values))]
    pos = offset + 4
    for s in values:
        raw = s.encode("utf-8") + b"\x00"
        pad = _pad(pos, 4)
        out.append(b"\x00" * pad + struct.pack("<I", len(raw)) + raw)
        pos += pad + 4 + len(raw)
    return b"".join(out)


def _numeric_fields(cls: type) -> tuple[tuple[str, str], ...]:
    hints = typing.get_type_hints(cls, include_extras=True)
    names = list(hints)
    if names[:2] != ["header", "name"]:
        raise TypeError(f"{cls.__name__} is not a header + name + arrays message; use the generic serializer")
    out = []
    for fname in names[2:]:
        args = typing.get_args(hints[fname])
        holder = args[1] if len(args) > 1 else None
        sub = getattr(holder, "subtype", None)
        prim = typing.get_args(sub)[1] if sub is not None and typing.get_args(sub) else None
        if getattr(holder, "max_length", 0) is not None or prim not in _PRIMITIVE_DTYPE:
            raise TypeError(f"{cls.__name__}.{fname} is not an unbounded numeric sequence")
        out.append((fname, _PRIMITIVE_DTYPE[prim]))
    return tuple(out)


class ArrayCodec:
    """Encode/decode one header + name + numeric-sequences message type to/from CDR bytes."""

    def __init__(self, msg_type: type) -> None:
        self.msg_type = msg_type
        self.field_dtypes = _numeric_fields(msg_type)
        self.field_names = tuple(f for f, _ in self.field_dtypes)
        self._enc_key: Any = None
        self._enc_block = b""
        self._dec_block = b""
        self._dec_value: tuple[str, tuple[str, ...], int] = ("", (), 0)

    # payload offsets below count from the end of the 4-byte encapsulation header (CDR alignment origin)
    def _block(self, frame_id: str, names: tuple[str, ...]) -> bytes:
        raw = frame_id.encode("utf-8") + b"\x00"
        head = struct.pack("<I", len(raw)) + raw
        pos = 8 + len(head)
        head += b"\x00" * _pad(pos, 4)
        return head + _strings(names, 8 + len(head))

    def encode(self, stamp_ns: int, names: Sequence[str], frame_id: str = "", **arrays: Any) -> bytes:
        """CDR bytes (with the encapsulation header) of one message; missing fields are empty sequences."""
        key = (frame_id, tuple(names))
        if key != self._enc_key:
            self._enc_block = self._block(frame_id, key[1])
            self._enc_key = key
        unknown = set(arrays) - set(self.field_names)
        if unknown:
            raise ValueError(f"{self.msg_type.__name__} has no field(s) {sorted(unknown)}; "
                             f"fields: {self.field_names}")
        if not -(2**31) * 1_000_000_000 <= stamp_ns < 2**31 * 1_000_000_000:
            raise ValueError(f"stamp {stamp_ns} ns does not fit builtin_interfaces/Time (int32 seconds)")
        parts = [ENCAPSULATION_CDR_LE, struct.pack("<iI", stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000),
                 self._enc_block]
        pos = 8 + len(self._enc_block)
        for fname, dtype in self.field_dtypes:
            value = arrays.get(fname)
            arr = np.ascontiguousarray(value if value is not None else (), dtype=dtype)
            if arr.ndim != 1:
                raise ValueError(f"{fname} must be 1-D, got shape {arr.shape}")
            pad = _pad(pos, 4)
            pos += pad + 4
            pad2 = _pad(pos, arr.itemsize) if len(arr) else 0
            parts.append(b"\x00" * pad + struct.pack("<I", len(arr)) + b"\x00" * pad2)
            pos += pad2 + arr.nbytes
            parts.append(arr.tobytes())
        return b"".join(parts)

    def _names(self, data: bytes) -> tuple[str, tuple[str, ...], int]:
        """frame id, names and the payload offset after them (cached when the block repeats)."""
        blk = self._dec_block
        if blk and data.startswith(blk, 12):
            return self._dec_value
        pos = 12  # encapsulation (4) + stamp (8)
        (n,) = struct.unpack_from("<I", data, pos)
        frame_id = data[pos + 4:pos + 4 + n - 1].decode("utf-8")
        pos += 4 + n
        pos += _pad(pos - 4, 4)
        (count,) = struct.unpack_from("<I", data, pos)
        pos += 4
        names = []
        for _ in range(count):
            pos += _pad(pos - 4, 4)
            (n,) = struct.unpack_from("<I", data, pos)
            if n == 0 or pos + 4 + n > len(data):
                raise ValueError("malformed CDR: bad string length in the name list")
            names.append(data[pos + 4:pos + 4 + n - 1].decode("utf-8"))
            pos += 4 + n
        self._dec_block = bytes(data[12:pos])
        self._dec_value = (frame_id, tuple(names), pos - 4)
        return self._dec_value

    def decode(self, data: bytes) -> ArrayMessage:
        """An ArrayMessage from CDR bytes (with the encapsulation header); ValueError on malformed input."""
        data = bytes(data)
        if len(data) < 20 or data[:2] != ENCAPSULATION_CDR_LE[:2]:
            raise ValueError("not little-endian plain CDR (expected encapsulation 00 01)")
        try:
            sec, nsec = struct.unpack_from("<iI", data, 4)
            frame_id, names, pos = self._names(data)
            body = memoryview(data)[4:]
            fields = {}
            for fname, dtype in self.field_dtypes:
                pos += _pad(pos, 4)
                (count,) = struct.unpack_from("<I", body, pos)
                pos += 4
                itemsize = np.dtype(dtype).itemsize
                if count:
                    pos += _pad(pos, itemsize)
                end = pos + count * itemsize
                if end > len(body):
                    raise ValueError(f"malformed CDR: {fname} runs past the end of the message")
                fields[fname] = np.frombuffer(body, dtype=dtype, count=count, offset=pos)
                pos = end
        except struct.error as e:
            raise ValueError(f"malformed CDR: truncated message ({e})") from None
        return ArrayMessage(sec * 1_000_000_000 + nsec, frame_id, names, fields)

    def to_message(self, msg: ArrayMessage) -> Any:
        """The equivalent IdlStruct instance (for tools and tests)."""
        stamp = M.Time.from_ns(msg.stamp_ns)
        return self.msg_type(header=M.Header(stamp, msg.frame_id), name=list(msg.names),
                             **{f: msg.fields[f].tolist() for f in self.field_names})


ARRAY_TYPES = (M.JointState, M.JointCommand, M.MotorCommand, M.MotorState)


@dataclass(frozen=True)
class FlatMessage:
    """A decoded flat message: stamp (ns), its strings (header.frame_id first) and every float64 as one array."""

    stamp_ns: int
    strings: tuple[str, ...]
    values: np.ndarray
    slices: Mapping[str, slice]

    def __getitem__(self, path: str) -> np.ndarray:
        return self.values[self.slices[path]]


def _flatten(cls: type, prefix: str = "") -> list[tuple[str, str, int]]:
    """(dotted path, kind, count) of every leaf field of `cls`, in CDR order."""

    out: list[tuple[str, str, int]] = []
    for spelled, name, nested in ros_fields(cls):
        path = f"{prefix}{name}"
        if nested is not None and "[" not in spelled:
            out += _flatten(nested, path + ".")
        elif spelled.startswith("float64[") and spelled != "float64[]":
            out.append((path, "float64", int(spelled[8:-1])))
        else:
            out.append((path, spelled, 1))
    return out


class FlatCodec:
    """Header, then strings, then only float64 scalars and fixed arrays (Imu, Odometry, PoseStamped, TwistStamped).

    Values travel as one float64 array in CDR order; `slices` names each leaf ("pose.pose.position.x" is one
    value; "pose.covariance" 36). Byte-identical to the generic serializer (tests compare with rosbags).
    """

    def __init__(self, msg_type: type) -> None:
        leaves = _flatten(msg_type)
        if [k for _, k, _ in leaves[:3]] != ["int32", "uint32", "string"]:
            raise TypeError(f"{msg_type.__name__} does not start with a std_msgs/Header")
        rest = leaves[3:]
        n_str = 0
        while n_str < len(rest) and rest[n_str][1] == "string":
            n_str += 1
        if any(k != "float64" for _, k, _ in rest[n_str:]):
            raise TypeError(f"{msg_type.__name__}: after its strings, only float64 fields have a flat codec")
        self.msg_type = msg_type
        self.n_strings = 1 + n_str
        self.slices: dict[str, slice] = {}
        i = 0
        for path, _, count in rest[n_str:]:
            self.slices[path] = slice(i, i + count)
            i += count
        for path in list(self.slices):  # parents too: "pose.pose.position" -> its x, y, z
            parts = path.split(".")
            for k in range(1, len(parts)):
                parent = ".".join(parts[:k])
                sl = self.slices[path]
                old = self.slices.get(parent)
                self.slices[parent] = slice(min(old.start, sl.start) if old else sl.start,
                                            max(old.stop, sl.stop) if old else sl.stop)
        self.size = i
        self._fmt = struct.Struct(f"<{i}d")
        self._key: Any = None
        self._block = b""
        self._pad = 0

    def encode(self, stamp_ns: int, strings: Sequence[str], values: Any) -> bytes:
        """CDR bytes of one message from its strings (frame_id first) and its float64 values (size,)."""
        if len(strings) != self.n_strings:
            raise ValueError(f"{self.msg_type.__name__} has {self.n_strings} strings, got {len(strings)}")
        v = np.asarray(values, dtype="<f8")
        if v.shape != (self.size,):
            raise ValueError(f"{self.msg_type.__name__} needs {self.size} float64 values, got shape {v.shape}")
        if not -(2**31) * 1_000_000_000 <= stamp_ns < 2**31 * 1_000_000_000:
            raise ValueError(f"stamp {stamp_ns} ns does not fit builtin_interfaces/Time (int32 seconds)")
        key = tuple(strings)
        if key != self._key:
            parts, pos = [], 8
            for text in key:
                raw = text.encode("utf-8") + b"\x00"
                pad = _pad(pos, 4)
                parts.append(b"\x00" * pad + struct.pack("<I", len(raw)) + raw)
                pos += pad + 4 + len(raw)
            self._pad = _pad(pos, 8)
            self._block = b"".join(parts) + b"\x00" * self._pad
            self._key = key
        return b"".join((ENCAPSULATION_CDR_LE, struct.pack("<iI", stamp_ns // 1_000_000_000,
                                                            stamp_ns % 1_000_000_000), self._block, v.tobytes()))

    def decode(self, data: bytes) -> FlatMessage:
        """A FlatMessage from CDR bytes; ValueError on malformed input."""
        data = bytes(data)
        if len(data) < 16 or data[:2] != ENCAPSULATION_CDR_LE[:2]:
            raise ValueError("not little-endian plain CDR (expected encapsulation 00 01)")
        try:
            sec, nsec = struct.unpack_from("<iI", data, 4)
            pos, strings = 12, []
            for _ in range(self.n_strings):
                pos += _pad(pos - 4, 4)
                (n,) = struct.unpack_from("<I", data, pos)
                if n == 0 or pos + 4 + n > len(data):
                    raise ValueError("malformed CDR: bad string length")
                strings.append(data[pos + 4:pos + 3 + n].decode("utf-8"))
                pos += 4 + n
            pos += _pad(pos - 4, 8)
            if pos + self._fmt.size > len(data):
                raise ValueError(f"malformed CDR: {self.msg_type.__name__} is cut short")
        except struct.error as e:
            raise ValueError(f"malformed CDR: truncated message ({e})") from None
        values = np.frombuffer(data, dtype="<f8", count=self.size, offset=pos)
        return FlatMessage(sec * 1_000_000_000 + nsec, tuple(strings), values, self.slices)


FLAT_TYPES = (M.Imu, M.Odometry, M.PoseStamped, M.TwistStamped)


def codec(msg_type: type) -> ArrayCodec:
    """A fresh codec for one of the hot-path types (each publisher/subscription keeps its own cache)."""
    if msg_type not in ARRAY_TYPES:
        raise TypeError(f"no fixed-layout codec for {msg_type.__name__}; hot-path types: "
                        f"{[t.__name__ for t in ARRAY_TYPES]}")
    return ArrayCodec(msg_type)

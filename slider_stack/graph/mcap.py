"""Reading an MCAP recording of the graph's topics (as the recorder node writes them), also a file cut short;
writing one (the recorder node's writer, also for tools that log what they computed).

It lives with the transport, not with the recorder node: offline tools (sysid, the twin's walk report) read
recordings without importing a node.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.records import Channel, Chunk, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from slider_stack.graph.rosidl import ros_type, schema_text

COMPRESSIONS = ("zstd", "lz4", "none")


@dataclass(frozen=True)
class RecordedMessage:
    """One message read back: topic, ROS type, schema text, log time (ns), CDR bytes."""

    topic: str
    ros_type: str
    schema: str
    log_time_ns: int
    data: bytes


def read_recording(path: str | Path) -> Iterator[RecordedMessage]:
    """Every message of an MCAP file in file order, also from a file cut short (a killed recorder)."""
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}

    def emit(rec: Any) -> Iterator[RecordedMessage]:
        if isinstance(rec, Schema):
            schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            channels[rec.id] = rec
        elif isinstance(rec, Message) and rec.channel_id in channels:
            ch = channels[rec.channel_id]
            sc = schemas.get(ch.schema_id)
            yield RecordedMessage(ch.topic, sc.name if sc else "", sc.data.decode() if sc else "", rec.log_time,
                                  bytes(rec.data))

    with open(path, "rb") as f:
        reader = StreamReader(f, skip_magic=False, emit_chunks=True)
        try:
            for rec in reader.records:
                if isinstance(rec, Chunk):
                    for inner in breakup_chunk(rec):
                        yield from emit(inner)
                else:
                    yield from emit(rec)
        except (McapError, EOFError, ValueError, struct.error):
            return  # the tail of a file cut short: everything complete before it has been read


class RecordingWriter:
    """An MCAP file of graph topics as the recorder node writes it (ROS 2 profile, ros2msg schemas, CDR
    messages, each channel's offered QoS), for the recorder and for tools that log what they computed."""

    def __init__(self, path: str | Path, compression: str = "zstd", chunk_size: int = 4 * 1024 * 1024) -> None:
        from slider_stack.graph.rosgraph import ros_distro

        kinds = dict(zip(COMPRESSIONS, (CompressionType.ZSTD, CompressionType.LZ4, CompressionType.NONE)))
        if compression not in kinds:
            raise ValueError(f"compression must be one of {list(COMPRESSIONS)}, got {compression!r}")
        self.path = Path(path)
        self._file = open(self.path, "wb")
        self._writer = Writer(self._file, compression=kinds[compression], chunk_size=chunk_size)
        self._writer.start(profile="ros2", library="slider-stack")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._seq: dict[int, int] = {}
        self._distro = ros_distro()
        self.messages = 0

    def channel(self, topic: str, msg_type: type) -> int:
        """Register ``topic`` (its ROS name gets the leading /) with its message type; the channel's id."""
        from slider_stack.graph.topics import WRITER_QOS
        from slider_stack.graph.transport import rosbag2_qos

        name = topic.strip("/")
        if name in self._channels:
            return self._channels[name]
        typ = ros_type(msg_type)
        if typ not in self._schemas:
            self._schemas[typ] = self._writer.register_schema(typ, "ros2msg", schema_text(msg_type).encode())
        qos = rosbag2_qos(WRITER_QOS.get(name, "default"), self._distro)
        cid = self._writer.register_channel("/" + name, "cdr", self._schemas[typ],
                                            metadata={"offered_qos_profiles": qos})
        self._channels[name], self._seq[cid] = cid, 0
        return cid

    def write(self, channel_id: int, data: bytes, log_time_ns: int) -> None:
        """One message's CDR bytes on a registered channel, in file order."""
        self._writer.add_message(channel_id, log_time=log_time_ns, data=data, publish_time=log_time_ns,
                                 sequence=self._seq[channel_id])
        self._seq[channel_id] += 1
        self.messages += 1

    def flush(self) -> None:
        """Close the chunk in progress and push it to the file."""
        self._writer.flush()

    def fileno(self) -> int:
        return self._file.fileno()

    def close(self) -> None:
        """Write the summary and close the file."""
        self._writer.finish()
        self._file.close()

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

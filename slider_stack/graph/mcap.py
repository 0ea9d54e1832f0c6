"""Reading an MCAP recording of the graph's topics (as the recorder node writes them), also a file cut short.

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

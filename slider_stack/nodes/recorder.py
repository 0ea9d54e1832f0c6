"""Recorder node: every listed topic into an MCAP file with ROS 2 schemas (Foxglove, `ros2 bag`, `mcap` read it).

The CDR bytes from DDS are stored as they are (message encoding "cdr", schema encoding "ros2msg"), as rosbag2's
MCAP storage writes them: one schema per type, each channel's `offered_qos_profiles` metadata (the writers' QoS,
`topics.WRITER_QOS`, in the layout of SLIDER_ROS_DISTRO: jazzy by default), so `ros2 bag` and `rosbags` read
the file with its QoS. The chunk
in progress is closed and flushed every `flush_s` (default 0.5 s), so a recorder killed with SIGKILL loses at
most that much; `read_recording` reads such a truncated file (no summary) up to its last complete chunk.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.writer import CompressionType, Writer

from slider_stack.graph import topics as TOP
from slider_stack.graph.node import Node, Port
from slider_stack.graph.rosgraph import ros_distro
from slider_stack.graph.rosidl import ros_type, schema_text
from slider_stack.graph.transport import rosbag2_qos

_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}


def _default_topics() -> dict[str, str]:
    return {name: ros_type(cls) for name, cls in TOP.TYPES.items()}


@dataclass(frozen=True)
class RecorderParams:
    """Recorder: output file ('' = runs/record/<time>.mcap), topics {name: ROS type}, flush period s, compression."""

    path: str = ""
    topics: dict = field(default_factory=_default_topics)
    flush_s: float = 0.5
    compression: str = "zstd"
    fsync: bool = False  # also survive power loss (costs a disk sync per flush)

    def __post_init__(self) -> None:
        if self.compression not in _COMPRESSION:
            raise ValueError(f"compression must be one of {sorted(_COMPRESSION)}, got {self.compression!r}")
        if not 0.01 <= self.flush_s <= 1.0:
            raise ValueError(f"flush_s must be within 0.01..1 s (a killed recorder loses that much), got {self.flush_s}")
        for typ in self.topics.values():
            TOP.message_type(typ)


class RecorderNode(Node):
    """Writes what it hears to MCAP; chunked and flushed every `flush_s`."""

    Params = RecorderParams
    kind = "recorder"

    @classmethod
    def inputs(cls, p: RecorderParams) -> dict[str, Port]:
        # best effort with a deep queue: matches reliable and best-effort writers alike
        return {name: Port(name, TOP.message_type(typ), "sensor_data", mode="raw") for name, typ in p.topics.items()}

    def on_configure(self) -> None:
        p = self.params
        path = Path(p.path) if p.path else Path("runs") / "record" / f"{time.strftime('%Y%m%d-%H%M%S')}.mcap"
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._file = open(path, "wb")
        self._writer = Writer(self._file, compression=_COMPRESSION[p.compression], chunk_size=4 * 1024 * 1024)
        self._writer.start(profile="ros2", library="slider-stack")
        self.messages = 0
        schemas: dict[str, int] = {}
        distro = ros_distro()
        for name, typ in p.topics.items():
            cls = TOP.message_type(typ)
            if ros_type(cls) not in schemas:
                schemas[ros_type(cls)] = self._writer.register_schema(ros_type(cls), "ros2msg",
                                                                      schema_text(cls).encode())
            qos = rosbag2_qos(TOP.WRITER_QOS.get(name.strip("/"), "default"), distro)
            channel_id = self._writer.register_channel("/" + name.strip("/"), "cdr", schemas[ros_type(cls)],
                                                       metadata={"offered_qos_profiles": qos})
            self.inp[name].callback = self._make_writer(channel_id)
        self.create_timer(p.flush_s, self.flush, name="flush")

    def _make_writer(self, channel_id: int) -> Any:
        seq = [0]

        def write(data: bytes) -> None:
            now = time.time_ns()
            self._writer.add_message(channel_id, log_time=now, data=data, publish_time=now, sequence=seq[0])
            seq[0] += 1
            self.messages += 1

        return write

    def flush(self) -> None:
        """Close the chunk in progress and push it to the file."""
        self._writer.flush()
        if self.params.fsync:
            os.fsync(self._file.fileno())

    def on_shutdown(self) -> None:
        self._writer.finish()
        self._file.close()

    def extra_stats(self) -> dict[str, Any]:
        return {"path": str(getattr(self, "path", "")), "messages": getattr(self, "messages", 0)}

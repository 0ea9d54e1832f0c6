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

from slider_stack.graph import topics as TOP
from slider_stack.graph.mcap import COMPRESSIONS, RecordingWriter
from slider_stack.graph.node import Node, Port
from slider_stack.graph.rosidl import ros_type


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
        if self.compression not in COMPRESSIONS:
            raise ValueError(f"compression must be one of {list(COMPRESSIONS)}, got {self.compression!r}")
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
        self._writer = RecordingWriter(path, p.compression)
        for name, typ in p.topics.items():
            self.inp[name].callback = self._make_writer(self._writer.channel(name, TOP.message_type(typ)))
        self.create_timer(p.flush_s, self.flush, name="flush")

    def _make_writer(self, channel_id: int) -> Any:
        def write(data: bytes) -> None:
            self._writer.write(channel_id, data, time.time_ns())

        return write

    def flush(self) -> None:
        """Close the chunk in progress and push it to the file."""
        self._writer.flush()
        if self.params.fsync:
            os.fsync(self._writer.fileno())

    def on_shutdown(self) -> None:
        self._writer.close()

    def extra_stats(self) -> dict[str, Any]:
        return {"path": str(getattr(self, "path", "")), "messages": self._writer.messages if hasattr(self, "_writer") else 0}

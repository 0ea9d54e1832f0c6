"""Bring-up's record: every tick and event into an MCAP file (JSON messages), and the result as a JSON report."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

TICKS_TOPIC = "/bringup/ticks"
EVENTS_TOPIC = "/bringup/events"


def _clean(x: Any) -> Any:
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if hasattr(x, "item"):
        return _clean(x.item())
    return x


class BringupLog:
    """Ticks and events, written to ``path`` (MCAP) as they come; ``events`` kept in memory for the report."""

    def __init__(self, path: str | Path | None = None) -> None:
        self.path = Path(path) if path else None
        self.events: list[dict[str, Any]] = []
        self.ticks = 0
        self._writer = None
        if self.path is not None:
            from mcap.writer import Writer

            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = self.path.open("wb")
            self._writer = Writer(self._file)
            self._writer.start(profile="", library="slider-stack bringup")
            schema = self._writer.register_schema(name="bringup", encoding="jsonschema",
                                                  data=json.dumps({"type": "object"}).encode())
            self._ticks = self._writer.register_channel(TICKS_TOPIC, "json", schema)
            self._events = self._writer.register_channel(EVENTS_TOPIC, "json", schema)

    def _write(self, channel: int, t: float, payload: dict[str, Any]) -> None:
        if self._writer is None:
            return
        ns = int(max(t, 0.0) * 1e9)
        self._writer.add_message(channel, log_time=ns, data=json.dumps(_clean(payload)).encode(), publish_time=ns)

    def tick(self, t: float, payload: dict[str, Any]) -> None:
        """One command/reply cycle."""
        self.ticks += 1
        self._write(getattr(self, "_ticks", 0), t, {"t": t, **payload})

    def event(self, t: float, kind: str, message: str, **extra: Any) -> None:
        """Something worth reading later (a phase, a finding, a question, an abort)."""
        e = {"t": round(t, 4), "kind": kind, "message": message, **extra}
        self.events.append(_clean(e))
        self._write(getattr(self, "_events", 0), t, e)

    def close(self) -> None:
        """Finish the MCAP file (idempotent)."""
        if self._writer is not None:
            self._writer.finish()
            self._file.close()
            self._writer = None


def write_report(path: str | Path, report: dict[str, Any]) -> Path:
    """The result as JSON (non-finite numbers as null)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(_clean(report), indent=1) + "\n")
    return p


def read_log(path: str | Path) -> list[tuple[str, dict[str, Any]]]:
    """(topic, message) of every message in a bring-up MCAP file, in order."""
    from mcap.reader import make_reader

    with Path(path).open("rb") as f:
        return [(ch.topic, json.loads(msg.data)) for _, ch, msg in make_reader(f).iter_messages()]

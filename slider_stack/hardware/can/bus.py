"""The bus wrapper: one frozen config per bus, opened through python-can (socketcan, slcan, virtual, ...)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import can

from slider_stack import config as C
from slider_stack.hardware.can.errors import BusError


@dataclass(frozen=True)
class BusConfig:
    """How to open one bus: python-can interface and channel, bitrate (bit/s), extra interface options.

    ``socketcan`` on the robot, ``slcan`` for a serial adapter (or the twin's pty), ``virtual`` in tests,
    ``ak_emulator`` for emulated motors in-process; any python-can interface works.
    """

    interface: str = "socketcan"
    channel: str = "can0"
    bitrate: int | None = 1_000_000
    options: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.interface, str) or not self.interface:
            raise ValueError(f"BusConfig.interface: a python-can interface name, got {self.interface!r}")
        if self.bitrate is not None and (not isinstance(self.bitrate, int) or self.bitrate <= 0):
            raise ValueError(f"BusConfig.bitrate: a positive int (bit/s) or None, got {self.bitrate!r}")

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any], source: str = "BusConfig", key: str = "") -> BusConfig:
        """Build from a dict (e.g. YAML) by the config loader (unknown keys, types refused, naming the key);
        ``options`` may be a dict."""
        d = dict(raw) if isinstance(raw, Mapping) else raw
        if isinstance(d, dict) and isinstance(d.get("options"), Mapping):
            d["options"] = [list(kv) for kv in sorted(d["options"].items())]
        return C.parse(cls, d, source, key)

    def kwargs(self) -> dict[str, Any]:
        """Keyword arguments for ``can.Bus``."""
        kw: dict[str, Any] = {"interface": self.interface, "channel": self.channel, **dict(self.options)}
        if self.bitrate is not None and self.interface != "virtual":
            kw["bitrate"] = self.bitrate
        return kw


def open_bus(config: BusConfig) -> can.BusABC:
    """Open the bus ``config`` describes; raises BusError (with the interface's reason) if it cannot."""
    try:
        return can.Bus(**config.kwargs())
    except (can.CanError, OSError, ValueError, ImportError, TypeError) as e:
        raise BusError(f"cannot open {config.interface} bus {config.channel!r}: {e}") from e


def shutdown_buses(buses: Mapping[str, can.BusABC]) -> None:
    """Shut every bus down; one that already failed must not keep the others open."""
    for bus in buses.values():
        try:
            bus.shutdown()
        except Exception:  # noqa: BLE001  # closing a bus that already failed must not hide the shutdown
            pass


def emulated_motors_enabled(buses: Mapping[str, can.BusABC]) -> dict[str, list[bool] | None]:
    """Per bus, which of an emulated bus's motors are enabled (None for a real bus): for a node's stats."""
    return {name: [m.enabled for m in bus.bank.motors.values()] if hasattr(bus, "bank") else None
            for name, bus in buses.items()}

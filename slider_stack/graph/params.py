"""Node parameters: a frozen dataclass per node, filled from the graph file by the one config loader."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

from slider_stack import config as C

P = TypeVar("P")


def parse(cls: type[P], raw: Mapping[str, Any] | None, where: str = "params") -> P:
    """An instance of the frozen dataclass `cls` from a mapping; unknown keys, wrong types and ranges raise."""
    return C.parse(cls, raw, where)


def load_file(path: str | Path) -> dict[str, Any]:
    """A parameter mapping from a YAML file (its `extends` resolved)."""
    return C.read(path)

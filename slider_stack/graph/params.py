"""Node parameters: a frozen dataclass per node, filled from the graph file (unknown keys are errors)."""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml

P = TypeVar("P")


def _coerce(name: str, hint: Any, value: Any, where: str) -> Any:
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin is typing.Union or (origin is not None and str(origin) == "<class 'types.UnionType'>"):
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return _coerce(name, inner[0], value, where)
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise TypeError(f"{where}.{name} must be a number, got {value!r}")
        if math.isnan(value):
            raise ValueError(f"{where}.{name} is NaN")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise TypeError(f"{where}.{name} must be an integer, got {value!r}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise TypeError(f"{where}.{name} must be true or false, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise TypeError(f"{where}.{name} must be a string, got {value!r}")
        return value
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise TypeError(f"{where}.{name} must be a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(f"{name}[{i}]", args[0], v, where) for i, v in enumerate(value))
        if len(args) != len(value):
            raise ValueError(f"{where}.{name} must have {len(args)} items, got {len(value)}")
        return tuple(_coerce(f"{name}[{i}]", a, v, where) for i, (a, v) in enumerate(zip(args, value)))
    if origin is dict or hint is dict:
        if not isinstance(value, Mapping):
            raise TypeError(f"{where}.{name} must be a mapping, got {value!r}")
        return dict(value)
    return value


def parse(cls: type[P], raw: Mapping[str, Any] | None, where: str = "params") -> P:
    """An instance of the frozen dataclass `cls` from a mapping; unknown keys and wrong types raise."""
    raw = dict(raw or {})
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    hints = typing.get_type_hints(cls)
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(raw) - known)
    if unknown:
        raise ValueError(f"{where}: unknown parameter(s) {unknown}; known: {sorted(known)}")
    values = {k: _coerce(k, hints[k], v, where) for k, v in raw.items()}
    return cls(**values)


def load_file(path: str | Path) -> dict[str, Any]:
    """A parameter mapping from a YAML file (top level must be a mapping)."""
    p = Path(path)
    try:
        data = yaml.safe_load(p.read_text())
    except yaml.YAMLError as e:
        raise ValueError(f"{p}: not valid YAML ({e})") from None
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise ValueError(f"{p}: parameters must be a mapping at the top level")
    return dict(data)

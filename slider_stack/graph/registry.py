"""Node kinds: a graph file's ``kind:`` -> "package.module:Class", and the order kinds stop in.

``graph/`` imports no node: a node package registers its kinds here when it is imported, and the launcher and
the node runner import the packages named in ``PLUGINS`` by name (as a graph file may name any importable
"package.module:Class"), so the dependency runs from the nodes to the graph only.
"""

from __future__ import annotations

import importlib

from slider_stack.config import did_you_mean

PLUGINS: list[str] = ["slider_stack.nodes"]
DEFAULT_STOP_ORDER = 50

_KINDS: dict[str, str] = {}
_STOP: dict[str, int] = {}


def register(kind: str, target: str, stop_order: int | None = None) -> None:
    """Make ``kind`` name ``target`` ("package.module:Class"); ``stop_order``: lower stops first (default 50)."""
    if ":" not in target:
        raise ValueError(f"node kind {kind!r}: target must be 'package.module:Class', got {target!r}")
    _KINDS[kind] = target
    if stop_order is not None:
        _STOP[kind] = stop_order


def _load() -> None:
    for name in PLUGINS:
        importlib.import_module(name)


def kinds() -> dict[str, str]:
    """Every registered kind and its target."""
    _load()
    return dict(_KINDS)


def target(kind: str) -> str:
    """The "package.module:Class" of a registered kind, or ``kind`` itself when it is such a path."""
    _load()
    t = _KINDS.get(kind, kind)
    if ":" not in t:
        raise ValueError(f"unknown node kind {kind!r}{did_you_mean(kind, _KINDS)}; known: {sorted(_KINDS)} "
                         f"(or give package.module:Class)")
    return t


def stop_order(kind: str) -> int:
    """The stop order of a kind (lower first; DEFAULT_STOP_ORDER when its package sets none)."""
    _load()
    return _STOP.get(kind, DEFAULT_STOP_ORDER)

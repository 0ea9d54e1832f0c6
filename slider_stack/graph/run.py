"""One node process: `python -m slider_stack.graph.run KIND --name NAME --params JSON` (the launcher's child)."""

from __future__ import annotations

import argparse
import importlib
import json
import os
import sys
from typing import Sequence

from slider_stack.graph.node import EXIT_BAD_PARAMS, Node
from slider_stack.nodes import NODES


def node_class(kind: str) -> type[Node]:
    """The Node subclass for a registered kind or a "module:Class" path."""
    target = NODES.get(kind, kind)
    if ":" not in target:
        raise ValueError(f"unknown node kind {kind!r}; known: {sorted(NODES)} (or give package.module:Class)")
    mod_name, cls_name = target.split(":", 1)
    cls = getattr(importlib.import_module(mod_name), cls_name, None)
    if not (isinstance(cls, type) and issubclass(cls, Node)):
        raise TypeError(f"{target} is not a slider_stack.graph.node.Node subclass")
    return cls


def main(argv: Sequence[str] | None = None) -> int:
    """Parse the arguments, build the node, run its lifecycle; the node's exit code."""
    ap = argparse.ArgumentParser(prog="python -m slider_stack.graph.run", description=__doc__)
    ap.add_argument("kind", help="node kind (see slider_stack.nodes.NODES) or package.module:Class")
    ap.add_argument("--name", help="node name (default: the kind)")
    ap.add_argument("--params", default="{}", help="parameters as a JSON object")
    ap.add_argument("--robot", help="robot description TOML (default: the shipped SLIDER)")
    ap.add_argument("--duration", type=float, help="stop after this many seconds")
    ap.add_argument("--realtime-priority", type=int, help="SCHED_FIFO priority 1..99 for this process (before DDS "
                    "starts, so its receive threads inherit it); refused without privilege: a warning, not an error")
    args = ap.parse_args(argv)
    if args.realtime_priority is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.realtime_priority))
        except (OSError, AttributeError, ValueError) as e:
            print(f"{args.name or args.kind}: no real-time priority ({e}); running at normal priority",
                  file=sys.stderr)
    try:
        cls = node_class(args.kind)
        node = cls(args.name or args.kind, json.loads(args.params), robot=args.robot)
    except (ValueError, TypeError, json.JSONDecodeError, ModuleNotFoundError) as e:
        print(f"{args.name or args.kind}: cannot start: {e}", file=sys.stderr)
        return EXIT_BAD_PARAMS
    return node.run(args.duration)


if __name__ == "__main__":
    sys.exit(main())

"""One node process: `python -m slider_stack.graph.run KIND --name NAME --params JSON` (the launcher's child).

SIGINT/SIGTERM are caught from the first line: a stop that arrives while the node is still importing or
configuring ends it cleanly (exit 0, nothing enabled), never with a half-started traceback.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import signal
import sys
from collections.abc import Sequence
from typing import Any

from slider_stack.graph import registry

_early_stop: list[str] = []

# What the launcher runs (`python -c BOOTSTRAP KIND ...`): the stop handlers go in before anything is imported
# (importing slider_stack alone takes a second), then this module's main() runs with the same stop list.
BOOTSTRAP = (
    "import signal, sys\n"
    "stop = []\n"
    "for s in (signal.SIGINT, signal.SIGTERM):\n"
    "    signal.signal(s, lambda n, f: stop.append(signal.Signals(n).name))\n"
    "import slider_stack.graph.run as run\n"
    "run._early_stop = stop\n"
    "sys.exit(run.main(sys.argv[1:]))\n"
)


def command(kind: str, *args: str) -> list[str]:
    """The argv that starts one node process (`-X slider_node=KIND` first, so `ps` shows which node it is)."""
    return [sys.executable, "-X", f"slider_node={kind}", "-c", BOOTSTRAP, kind, *args]


def _early(signum: int, frame: Any) -> None:
    _early_stop.append(signal.Signals(signum).name)


def node_class(kind: str) -> Any:
    """The Node subclass for a registered kind or a "module:Class" path."""
    from slider_stack.graph.node import Node

    target = registry.target(kind)
    mod_name, cls_name = target.split(":", 1)
    cls = getattr(importlib.import_module(mod_name), cls_name, None)
    if not (isinstance(cls, type) and issubclass(cls, Node)):
        raise TypeError(f"{target} is not a slider_stack.graph.node.Node subclass")
    return cls


def main(argv: Sequence[str] | None = None) -> int:
    """Parse the arguments, build the node, run its lifecycle; the node's exit code."""
    ap = argparse.ArgumentParser(prog="python -m slider_stack.graph.run", description=__doc__)
    ap.add_argument("kind", help="node kind (see slider_stack.graph.registry) or package.module:Class")
    ap.add_argument("--name", help="node name (default: the kind)")
    ap.add_argument("--params", default="{}", help="parameters as a JSON object")
    ap.add_argument("--robot", help="robot description TOML (default: the shipped SLIDER)")
    ap.add_argument("--duration", type=float, help="stop after this many seconds")
    ap.add_argument("--realtime-priority", type=int, help="SCHED_FIFO priority 1..99 for this process (before DDS "
                    "starts, so its receive threads inherit it); refused without privilege: a warning, not an error")
    ap.add_argument("--cpus", help="CPU affinity of this process, e.g. 1 or 0,2 (before any thread starts, so every "
                    "thread keeps it); CPUs this machine lacks: a warning, not an error")
    args = ap.parse_args(argv)
    name = args.name or args.kind
    if args.cpus:
        try:
            os.sched_setaffinity(0, {int(c) for c in args.cpus.split(",")})
        except (OSError, ValueError, AttributeError) as e:
            print(f"{name}: CPU affinity {args.cpus} not set ({e}); running on any CPU", file=sys.stderr)
    if args.realtime_priority is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.realtime_priority))
        except (OSError, AttributeError, ValueError) as e:
            print(f"{name}: no real-time priority ({e}); running at normal priority", file=sys.stderr)
    from slider_stack.graph.node import EXIT_BAD_PARAMS, EXIT_OK

    try:
        cls = node_class(args.kind)
        node = cls(name, json.loads(args.params), robot=args.robot)
    except (ValueError, TypeError, json.JSONDecodeError, ModuleNotFoundError) as e:
        print(f"{name}: cannot start: {e}", file=sys.stderr)
        return EXIT_BAD_PARAMS
    if _early_stop:
        print(f"{name}: {_early_stop[0]} before start; not starting", file=sys.stderr)
        if node._owns_ctx:
            node.ctx.close()  # left open, the DDS participant holds the interpreter's exit for seconds
        return EXIT_OK
    return node.run(args.duration)


if __name__ == "__main__":
    for _sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(_sig, _early)
    sys.exit(main())

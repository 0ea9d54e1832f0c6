"""`slider bench NAME [--json]`: run a benchmark; one JSON object is the last line of stdout."""

from __future__ import annotations

import argparse
import ast
import importlib
import json
import os
import pkgutil
import platform
from pathlib import Path
from typing import Any

import slider_stack.bench as bench_pkg
from slider_stack.progress import add_quiet_argument


def machine_info() -> dict[str, Any]:
    """Cores and CPU model of this machine, for every benchmark's JSON."""
    cpu = platform.processor() or "unknown"
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {"cores": os.cpu_count(), "cpu": cpu, "python": platform.python_version()}


def available() -> list[str]:
    """Names of the benchmark modules present."""
    return sorted(m.name for m in pkgutil.iter_modules(bench_pkg.__path__) if not m.name.startswith("_")
                  and m.name != "commands")


class _BenchParser(argparse.ArgumentParser):
    """A benchmark's parser that imports its module (and adds its arguments) only when that benchmark is parsed:
    `slider --help` and `slider bench --help` import no benchmark and none of their heavy dependencies."""

    bench: str | None = None

    def parse_known_args(self, args: Any = None, namespace: Any = None) -> Any:  # noqa: D102
        if self.bench is not None:
            name, self.bench = self.bench, None
            mod = importlib.import_module(f"slider_stack.bench.{name}")
            if hasattr(mod, "add_arguments"):
                mod.add_arguments(self)
            self.set_defaults(func=_runner(mod, name))
        return super().parse_known_args(args, namespace)


def _summary(name: str) -> str | None:
    """A benchmark module's docstring, read without importing it."""
    path = Path(bench_pkg.__path__[0]) / f"{name}.py"
    return ast.get_docstring(ast.parse(path.read_text()))


def register(sub: argparse._SubParsersAction) -> None:
    """Add `slider bench`."""
    p = sub.add_parser("bench", help="run a benchmark (JSON on the last line with --json)",
                       description="Measure one part of the stack (speed, latency or accuracy) and print the "
                       "numbers with this machine's CPU and core count; `slider bench NAME --json` prints them as "
                       "one JSON object on the last line of stdout. Timings depend on the machine's load.")
    bsub = p.add_subparsers(dest="bench_name", metavar="NAME", parser_class=_BenchParser)
    for name in available():
        doc = (_summary(name) or name).replace("``", "`")
        bp = bsub.add_parser(name, help=doc.strip().splitlines()[0], description=doc)
        bp.add_argument("--json", action="store_true", help="print the result as one JSON object, last line")
        add_quiet_argument(bp)
        bp.bench = name


def _runner(mod: Any, name: str) -> Any:
    def run(args: argparse.Namespace) -> int:
        result = dict(mod.run(args))
        result = {"bench": name, **result, "machine": machine_info()}
        if args.json:
            print(json.dumps(result))
        else:
            for k, v in result.items():
                print(f"{k:>28}: {v}")
        return 0

    return run

"""`slider`: the command line of slider-stack.

Each part of the stack contributes its own subcommands: a module listed in COMMAND_MODULES defines
``register(subparsers)`` and sets ``func`` on its parsers. Missing optional parts are skipped, so the CLI works
while the stack grows.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import Sequence

from slider_stack import __version__, progress
from slider_stack.extras import MissingExtra, extra_of

COMMAND_MODULES = (
    "slider_stack.robot.commands",  # model, view
    "slider_stack.kinematics.commands",  # ankle
    "slider_stack.hardware.can.commands",  # can, motors
    "slider_stack.hardware.imu.commands",  # imu
    "slider_stack.learn.commands",  # train, play
    "slider_stack.eval.commands",  # eval
    "slider_stack.sysid.commands",  # sysid
    "slider_stack.graph.commands",  # launch, graph
    "slider_stack.twin.commands",  # walk, twin
    "slider_stack.bench.commands",  # bench
    "slider_stack.policy.commands",  # policy
    "slider_stack.bringup.commands",  # bringup, doctor
)


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser with every available subcommand."""
    parser = argparse.ArgumentParser(
        prog="slider",
        description=(
            "slider-stack: motor packets to a trained policy walking SLIDER. "
            "Start with `slider walk` (the deployed stack on the digital twin); every subcommand has --help."
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--robot", metavar="FILE", help="robot description TOML (default: the shipped SLIDER)")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    # a dest no subcommand's option can shadow (`slider can decode --command` has a `command` dest of its own)
    sub = parser.add_subparsers(dest="slider_command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as e:
            if e.name and (name == e.name or name.startswith(e.name + ".")):
                continue  # that part of the stack is not installed/written yet
            raise
        mod.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `slider` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    progress.set_quiet(getattr(args, "quiet", False))
    if not getattr(args, "func", None):
        parser.print_help()
        return 0 if args.slider_command is None else 2
    try:
        rc = args.func(args)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except ModuleNotFoundError as e:  # a pip extra's module: name the extra to install
        extra = extra_of(e.name)
        if extra is None:
            raise
        msg = str(e) if isinstance(e, MissingExtra) else str(MissingExtra(extra, str(e.name)))
        print(f"slider {args.slider_command}: error: {msg}", file=sys.stderr)
        return 2
    except (ValueError, OSError) as e:  # OSError: a missing file, a directory given for a file, ...
        print(f"slider {args.slider_command}: error: {e}", file=sys.stderr)
        return 2
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())

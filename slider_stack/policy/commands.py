"""`slider policy`: the policy contract of an ONNX file (show it, upgrade an older file to it)."""

from __future__ import annotations

import argparse
import json

from slider_stack.learn.runtime import OnnxPolicy
from slider_stack.policy.upgrade import upgrade_file
from slider_stack.robot import description as D


def register(sub: argparse._SubParsersAction) -> None:
    """Add `slider policy`."""
    p = sub.add_parser("policy", help="a policy file's spec: show, upgrade")
    psub = p.add_subparsers(dest="policy_command", metavar="ACTION")
    up = psub.add_parser("upgrade", help="write the policy spec into an older file's metadata (weights untouched)")
    up.add_argument("file", help="the .onnx policy")
    up.add_argument("--out", help="write here instead of over FILE")
    up.set_defaults(func=_upgrade)
    show = psub.add_parser("show", help="print a policy file's spec as JSON")
    show.add_argument("file", help="the .onnx policy")
    show.set_defaults(func=_show)
    p.set_defaults(func=lambda a: (p.print_help(), 0)[1])


def _upgrade(args: argparse.Namespace) -> int:
    desc = D.load(args.robot) if getattr(args, "robot", None) else None
    spec, changed = upgrade_file(args.file, args.out, desc)
    where = args.out or args.file
    print(f"{where}: policy spec version {spec.version} " + ("written" if changed else "already present"))
    return 0


def _show(args: argparse.Namespace) -> int:
    print(json.dumps(OnnxPolicy(args.file).spec.to_dict(), indent=1))
    return 0

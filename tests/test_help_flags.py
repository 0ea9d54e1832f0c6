"""Every `--flag` a help text mentions is a real flag, and `slider --version` prints the package's version.

A help text's flag belongs to the parser that shows it, or to one of its subcommands (a group's description may
name its tests' common flags), or is one of `slider`'s own (--robot), unless it is written after a command
(`slider imu listen --port`): then it must be a flag of that command.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import re

import pytest

import slider_stack
from slider_stack.cli import build_parser, main

FLAG = re.compile(r"(?<![\w-])--[a-z][a-z0-9]*(?:-[a-z0-9]+)*")
COMMAND = re.compile(r"slider((?:\s+[a-z][a-z_-]*)+)(?:\s+[^\s`;]+)*\s*$")  # `slider a b --x 1 --y`


def _children(p: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    out: dict[str, argparse.ArgumentParser] = {}
    for a in p._actions:
        if isinstance(a, argparse._SubParsersAction):
            out.update(a.choices)
    return out


def _texts(p: argparse.ArgumentParser) -> list[tuple[str, argparse.ArgumentParser]]:
    """(help string, parser it describes) for the parser's own description, epilog and arguments, and each
    subcommand's one-line help (that describes the subcommand)."""
    out = [(t, p) for t in (p.description, p.epilog) if t]
    for a in p._actions:
        if isinstance(a, argparse._SubParsersAction):
            for choice in a._choices_actions:
                if choice.help:
                    out.append((choice.help, a.choices[choice.dest]))
        elif a.help and a.help != argparse.SUPPRESS:
            out.append((a.help, p))
    return out


def _options(p: argparse.ArgumentParser) -> set[str]:
    """The flags of ``p`` and of every subcommand below it."""
    opts = {o for a in p._actions for o in a.option_strings}
    for c in _children(p).values():
        opts |= _options(c)
    return opts


def _load(p: argparse.ArgumentParser) -> None:
    """Give a lazily built parser (a benchmark's adds its flags when parsed) all of its flags."""
    if getattr(p, "bench", None):
        with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):
            p.parse_known_args(["--help"])


def _walk(p: argparse.ArgumentParser, path: tuple[str, ...] = ()):  # type: ignore[no-untyped-def]
    _load(p)
    yield path, p
    for name, c in _children(p).items():
        yield from _walk(c, path + (name,))


ROOT = build_parser()
PARSERS = list(_walk(ROOT))
GLOBAL = {o for a in ROOT._actions for o in a.option_strings}  # `slider --robot FILE walk`: valid in any help


def _resolve(words: list[str]) -> argparse.ArgumentParser | None:
    p = ROOT
    for w in words:
        kids = _children(p)
        if w not in kids:
            break
        p = kids[w]
    return p if p is not ROOT or not words else None


def test_every_subcommand_is_walked() -> None:
    names = {" ".join(path) for path, _ in PARSERS}
    assert {"can encode", "eval track", "eval all", "sysid fit", "bench env", "walk", "play"} <= names


@pytest.mark.parametrize("path,parser", PARSERS, ids=[" ".join(p) or "slider" for p, _ in PARSERS])
def test_help_mentions_only_real_flags(path: tuple[str, ...], parser: argparse.ArgumentParser) -> None:
    bad = []
    for text, owner in _texts(parser):
        text = " ".join(text.split())  # argparse's wrapping must not split a flag
        for m in FLAG.finditer(text):
            before = COMMAND.search(text[max(0, m.start() - 120): m.start()])
            target = _resolve(before.group(1).split()) if before else None
            where = target or owner
            if m.group(0) not in _options(where) | GLOBAL:
                bad.append(f"{m.group(0)} (in {text[max(0, m.start() - 50):m.end() + 10]!r})")
    assert not bad, f"`slider {' '.join(path)} --help` mentions flags that do not exist: {bad}"
    parser.format_help()  # and the help renders


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out.strip() == f"slider {slider_stack.__version__}"

"""`slider --help` and every subcommand's --help explain themselves."""

import argparse
import subprocess
import sys

import pytest

from slider_stack.cli import build_parser


def _subcommands(parser: argparse.ArgumentParser, prefix: tuple[str, ...] = ()) -> list[tuple[str, ...]]:
    out = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                out.append(prefix + (name,))
                out.extend(_subcommands(sub, prefix + (name,)))
    return out


COMMANDS = _subcommands(build_parser())


def test_top_help() -> None:
    r = subprocess.run([sys.executable, "-m", "slider_stack.cli", "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "slider walk" in r.stdout


@pytest.mark.parametrize("cmd", COMMANDS, ids=[" ".join(c) for c in COMMANDS])
def test_sub_help(cmd: tuple[str, ...], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        build_parser().parse_args([*cmd, "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert "usage:" in out and len(out.splitlines()) >= 3


def test_model_export(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from slider_stack.cli import main

    f = tmp_path / "m.xml"
    assert main(["model", "--export", str(f), "--terrain", "stairs", "--mass-set", "cad"]) == 0
    import mujoco

    m = mujoco.MjModel.from_xml_path(str(f))
    assert m.nu == 10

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


def test_can_decode_as_command_names_the_command(capsys: pytest.CaptureFixture[str]) -> None:
    # `--command` once overwrote the top-level `command` dest: "slider False: error: ..."
    from slider_stack.cli import main

    assert main(["can", "decode", "0180"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("slider can: error:"), err
    assert main(["can", "decode", "--command", "7fff7ff000000000"]) == 0


@pytest.mark.parametrize("argv", [["model", "--export", "{d}"], ["--robot", "{d}", "model"]])
def test_a_directory_for_a_file_is_a_clear_error(tmp_path, argv, capsys: pytest.CaptureFixture[str]) -> None:  # type: ignore[no-untyped-def]
    from slider_stack.cli import main

    assert main([a.format(d=tmp_path) for a in argv]) == 2
    err = capsys.readouterr().err
    assert "error:" in err and "directory" in err and "Traceback" not in err

"""Long commands show progress on stderr, never on stdout: with --json stdout is exactly one JSON line; --quiet
silences the progress."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from PIL import Image

from slider_stack import progress
from slider_stack.cli import main

POLICY = str(Path(__file__).resolve().parents[2] / "policies" / "walk.onnx")


@pytest.fixture(autouse=True)
def _loud() -> None:
    progress.set_quiet(False)
    yield
    progress.set_quiet(False)  # main() sets it per command: leave the next test as it found it


def _one_json_line(out: str) -> dict:
    lines = out.splitlines()
    assert len(lines) == 1, f"stdout is not one JSON line: {out[:500]!r}"
    return json.loads(lines[0])


def test_bar_writes_to_stderr_only(capsys: pytest.CaptureFixture[str]) -> None:
    with progress.bar(5, "demo", unit="step") as b:
        for _ in range(5):
            b.update()
    progress.note("a note")
    out, err = capsys.readouterr()
    assert out == "" and "demo" in err and "5/5" in err and "a note" in err
    progress.set_quiet(True)
    with progress.bar(5, "demo") as b:
        b.update(5)
    progress.note("hidden")
    assert list(progress.track([1, 2], "items")) == [1, 2]
    assert capsys.readouterr() == ("", "")


@pytest.mark.parametrize("cmd,bar", [
    (["eval", "track", "--episodes", "2", "--seconds", "1", "--window", "0.5"], "track vx +0.50"),
    pytest.param(["eval", "impulse", "--points", "3", "--trials", "1", "--max-force", "40"], "impulse: 9 robots",
                 marks=pytest.mark.slow),  # the costliest; the same bar helper as the others
    (["eval", "slope", "--angles", "5", "--trials", "1"], "slope: 1 robots"),
    (["eval", "stairs", "--heights", "0.02", "--trials", "1"], "stairs: 1 robots"),
], ids=["track", "impulse", "slope", "stairs"])
def test_eval_progress_on_stderr_json_on_stdout(cmd: list[str], bar: str, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    out_dir = [] if cmd[1] == "track" else ["--out", str(tmp_path)]
    assert main([*cmd, "--policy", POLICY, *out_dir, "--json"]) == 0
    out, err = capsys.readouterr()
    result = _one_json_line(out)
    assert bar in err and "step" in err
    assert result  # a real result, e.g. success rates
    for fig in result.get("figures", []):  # written beside the JSON (checked in full in test_figures.py)
        assert Path(fig).parent == tmp_path and (tmp_path / f"{cmd[1]}.json").is_file()
        assert Image.open(fig).text["Description"]
    assert cmd[1] == "track" or len(result["figures"]) >= 1
    if cmd[1] == "track":  # one command is enough for --quiet: the flag is read in one place (cli.main)
        assert main([*cmd, "--policy", POLICY, *out_dir, "--json", "--quiet"]) == 0
        out, err = capsys.readouterr()
        assert err == "" and _one_json_line(out)["fall_rate"] == result["fall_rate"]


def test_child_progress_passed_on_and_quiet_inherited(capfd: pytest.CaptureFixture[str]) -> None:
    import sys

    code = ("import sys; from slider_stack import progress; b = progress.bar(3, 'child'); b.update(3); b.close(); "
            "sys.exit(3 if progress.quiet() else 0)")
    rc, last = progress.run_child([sys.executable, "-c", code])
    assert rc == 0 and "child" in last and "3/3" in capfd.readouterr().err
    progress.set_quiet(True)
    rc, last = progress.run_child([sys.executable, "-c", code])
    assert rc == 3 and last == "" and capfd.readouterr().err == ""  # the child was quiet too

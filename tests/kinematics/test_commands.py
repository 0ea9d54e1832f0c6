"""`slider ankle ik|fk` and `slider bench ankle`: JSON outputs, round trips, refusals."""

import argparse
import json
import math
import subprocess
import sys

import pytest

from slider_stack.bench import ankle as bench_ankle
from slider_stack.cli import main


def _json(capsys: pytest.CaptureFixture[str], argv: list[str]) -> dict:
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_ik_neutral_json(capsys: pytest.CaptureFixture[str]) -> None:
    out = _json(capsys, ["ankle", "ik", "--roll", "0", "--pitch", "0", "--json"])
    assert out["motors"] == ["right_foot_inner", "right_foot_outer"]
    assert out["motors_rad"] == pytest.approx([0.1808, 0.1808], abs=5e-5)


@pytest.mark.parametrize("side", ["right", "left"])
def test_ik_then_fk_round_trip(capsys: pytest.CaptureFixture[str], side: str) -> None:
    ik = _json(capsys, ["ankle", "ik", "--roll", "0.12", "--pitch", "-0.07", "--side", side, "--json"])
    m1, m2 = ik["motors_rad"]
    assert m1 != pytest.approx(m2)
    fk = _json(capsys, ["ankle", "fk", "--m1", repr(m1), "--m2", repr(m2), "--side", side, "--json"])
    assert fk["roll_rad"] == pytest.approx(0.12, abs=1e-9) and fk["pitch_rad"] == pytest.approx(-0.07, abs=1e-9)


def test_degrees(capsys: pytest.CaptureFixture[str]) -> None:
    deg = _json(capsys, ["ankle", "ik", "--roll", "5", "--pitch", "-3", "--deg", "--json"])
    rad = _json(capsys, ["ankle", "ik", "--roll", repr(math.radians(5)), "--pitch", repr(math.radians(-3)), "--json"])
    assert deg["motors_rad"] == pytest.approx(rad["motors_rad"], abs=1e-15)
    m1, m2 = (repr(math.degrees(m)) for m in deg["motors_rad"])
    fk = _json(capsys, ["ankle", "fk", "--m1", m1, "--m2", m2, "--deg", "--json"])
    assert fk["roll_rad"] == pytest.approx(math.radians(5), abs=1e-9)


def test_human_output(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["ankle", "ik", "--roll", "0.1", "--pitch", "0"]) == 0
    assert "right_foot_inner" in capsys.readouterr().out
    assert main(["ankle", "fk", "--m1", "0.2", "--m2", "0.2"]) == 0
    assert "foot_pitch" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv,msg",
    [
        (["ankle", "ik", "--roll", "0.5", "--pitch", "0.3"], "reach"),
        (["ankle", "ik", "--roll", "0.48", "--pitch", "0"], "motor_limits"),
        (["ankle", "ik", "--roll", "nan", "--pitch", "0"], "NaN"),
        (["ankle", "fk", "--m1", "3", "--m2", "-2"], "ankle FK"),
        (["ankle", "fk", "--m1", "inf", "--m2", "0.2"], "NaN"),
    ],
)
def test_refusals_exit_2_with_a_message(capsys: pytest.CaptureFixture[str], argv: list[str], msg: str) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert msg in err and "error" in err


def test_ignore_motor_limits(capsys: pytest.CaptureFixture[str]) -> None:
    out = _json(capsys, ["ankle", "ik", "--roll", "0.48", "--pitch", "0", "--ignore-motor-limits", "--json"])
    assert min(out["motors_rad"]) < -0.45


def test_console_script() -> None:
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "slider_stack.cli",
            "ankle",
            "fk",
            "--m1",
            "0.18078242551690976",
            "--m2",
            "0.18078242551690976",
            "--json",
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert abs(out["roll_rad"]) < 1e-12 and abs(out["pitch_rad"]) < 1e-12


def test_bench_reports_accuracy_and_speed_fields() -> None:
    res = bench_ankle.run(argparse.Namespace(robot=None, grid=61, batch=4000, repeats=1))
    for key in ("ik_us", "fk_us", "fk_cold_us", "batch_solves_per_s", "baseline_fk_max_err_rad"):
        assert res[key] > 0, key
    assert res["fk_max_err_rad"] <= 1e-9
    assert res["baseline_fk_max_err_rad"] > 1e3 * res["fk_max_err_rad"]
    assert res["motor_to_joint_batch_max_err"] <= 1e-9

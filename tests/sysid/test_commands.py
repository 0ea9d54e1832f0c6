"""`slider sysid record` and `slider sysid fit` end to end on a short synthetic recording."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from slider_stack.cli import main
from slider_stack.robot import description as D


def test_record_then_fit(tmp_path: Path, plant_overlay: Path, capsys: pytest.CaptureFixture[str],
                         hidden: dict[str, float]) -> None:
    rec = tmp_path / "rec.parquet"
    assert main(["sysid", "record", "--joints", "right_hip_pitch", "--out", str(rec), "--plant-overlay",
                 str(plant_overlay), "--chirp-s", "2.5", "--n-steps", "2"]) == 0
    assert "right_hip_pitch" in capsys.readouterr().out
    out = tmp_path / "fit.toml"
    assert main(["sysid", "fit", str(rec), "--params", "right_hip_pitch.kp,right_hip_pitch.kd", "--out", str(out),
                 "--plot", str(tmp_path / "plots"), "--json"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    kp = result["params"][0]["fitted"]
    assert abs(kp / hidden["kp"] - 1) < 0.05
    fitted = D.load(overlay=out)
    assert fitted.joint("right_hip_pitch").fitted.kp == pytest.approx(kp)
    assert (tmp_path / "plots" / "trajectories.png").stat().st_size > 10_000
    assert (tmp_path / "plots" / "cost.png").stat().st_size > 5_000


def test_clear_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sysid", "record", "--joints", "right_knee", "--out", str(tmp_path / "r.parquet")]) == 2
    assert "unknown joint 'right_knee'" in capsys.readouterr().err
    assert main(["sysid", "fit", str(tmp_path / "none.parquet"), "--params", "hip_pitch.kp"]) == 2
    assert "does not exist" in capsys.readouterr().err

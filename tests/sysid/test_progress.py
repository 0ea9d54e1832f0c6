"""`slider sysid fit` shows its rollouts on stderr; with --json stdout is exactly one JSON line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from slider_stack import progress
from slider_stack.cli import main
from slider_stack.sysid.recording import Recording, save_parquet


def test_fit_progress_on_stderr(tmp_path: Path, hip_recording: Recording,
                                capsys: pytest.CaptureFixture[str]) -> None:
    rec = tmp_path / "rec.parquet"
    save_parquet(hip_recording, rec)
    try:
        assert main(["sysid", "fit", str(rec), "--params", "right_hip_pitch.kp", "--max-rollouts", "40",
                     "--json"]) == 0
        out, err = capsys.readouterr()
        assert len(out.splitlines()) == 1 and json.loads(out)["params"][0]["name"] == "right_hip_pitch.kp"
        assert "sysid fit (mujoco)" in err and "rollout" in err and "best mse" in err
        assert main(["sysid", "fit", str(rec), "--params", "right_hip_pitch.kp", "--max-rollouts", "40",
                     "--json", "--quiet"]) == 0
        assert capsys.readouterr().err == ""
    finally:
        progress.set_quiet(False)

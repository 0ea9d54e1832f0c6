"""`slider walk --runs N --json`: a bar of walks and the per-run lines on stderr, one JSON line on stdout."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_walk_runs_json_stdout_progress_stderr(tmp_path: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    r = subprocess.run([sys.executable, "-m", "slider_stack.cli", "walk", "--policy", str(ROOT / "policies/walk.onnx"),
                        "--runs", "2", "--seconds", "2", "--run-dir", str(tmp_path), "--json"],
                       capture_output=True, text=True, env=env, timeout=240, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    lines = r.stdout.splitlines()
    assert len(lines) == 1 and json.loads(lines[0])["episodes"] == 2
    assert "walk --runs 2" in r.stderr and "2/2" in r.stderr and "run  2/2 seed 1" in r.stderr

"""`slider eval track --via twin --video`: the simulator's walk and a twin walk rendered side by side."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from slider_stack.cli import main
from slider_stack.robot import description as D
from slider_stack.robot.model import build_model
from slider_stack.twin.evaluate import FPS, sim_trajectory

ROOT = Path(__file__).resolve().parents[2]


def test_sim_trajectory_walks_at_the_video_rate() -> None:
    q = sim_trajectory(str(ROOT / "policies/walk.onnx"), 0.5, 0.0, 1.0, 10_000, True)
    assert q.shape == (FPS, build_model(D.default()).nq)
    assert 0.2 < q[-1, 0] - q[0, 0] < 1.0  # walked forward at about 0.5 m/s


@pytest.mark.slow  # a GL render in a fresh process; tests/robot/test_render.py renders one by default
def test_pair_renders_two_panels(tmp_path: Path) -> None:
    sim = sim_trajectory(str(ROOT / "policies/walk.onnx"), 0.5, 0.0, 0.2, 10_000, True)
    twin = sim[:3] + np.array([0.0, 0.3] + [0.0] * (sim.shape[1] - 2))  # shorter and beside: holds its last pose
    np.savez(tmp_path / "pair.npz", sim=sim, twin=twin)
    out = tmp_path / "pair.mp4"
    code = "import sys; from slider_stack.twin.evaluate import render_pair; render_pair(*sys.argv[1:])"
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "PYTHONPATH": str(ROOT)}
    r = subprocess.run([sys.executable, "-c", code, str(tmp_path / "pair.npz"), str(out), "", "track:320x180:0.5"],
                       env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    import imageio.v2 as imageio

    frames = [f for f in imageio.get_reader(out)]
    assert len(frames) == len(sim) and frames[0].shape == (180, 320, 3)
    left, right = frames[-1][:, :160].astype(float), frames[-1][:, 160:].astype(float)
    assert left.std() > 10 and right.std() > 10 and np.abs(left - right).mean() > 1  # two different pictures
    assert frames[0][-5:].mean() < 40  # the captions' black band along the bottom


def test_video_needs_the_twin(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["eval", "track", "--policy", str(ROOT / "policies/walk.onnx"), "--video", "x.mp4"]) == 2
    assert "--via twin" in capsys.readouterr().err

"""The shipped walking policy: metadata complete, loads without torch, and (slow) meets the walking criterion."""

import json
from pathlib import Path

import numpy as np
import pytest

from slider_stack.learn.runtime import OnnxPolicy
from slider_stack.sim.observation import observation_size

POLICIES = Path(__file__).resolve().parents[2] / "policies"


def test_metadata_names_command_config_seed_steps_wallclock_metrics_commit():
    meta = json.loads((POLICIES / "walk.json").read_text())
    for key in ("command", "config", "seed", "steps", "train_wall_s", "final_metrics", "git_commit",
                "time_to_walk_s"):
        assert key in meta, key
    assert meta["command"].startswith("slider train")
    assert meta["final_metrics"]["track_0.5"]["walking"] is True
    assert meta["time_to_walk_s"] > 0


def test_policy_runs_on_onnxruntime_with_the_env_observation():
    pol = OnnxPolicy(POLICIES / "walk.onnx")
    assert pol.obs_size == observation_size(pol.metadata["history"])
    a = pol(np.zeros((3, pol.obs_size), np.float32))
    assert a.shape == (3, 10) and np.all(np.abs(a) <= 1.0)


@pytest.mark.slow
def test_shipped_policy_meets_the_walking_criterion():
    from slider_stack.sim.track import track, walking

    m = track(OnnxPolicy(POLICIES / "walk.onnx"), 0.5, 0.0, episodes=100)
    assert walking(m), m
    assert m["fall_rate"] <= 0.05 and m["mean_vx_err_mps"] <= 0.1

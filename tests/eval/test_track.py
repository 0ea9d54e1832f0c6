"""Tracking evaluation: metrics on known cases, and `slider eval track --json` end to end."""

import json
from dataclasses import replace

import numpy as np
import pytest

from slider_stack.sim.track import track, walking
from slider_stack.sim.config import task_preset


def zero(obs):
    return np.zeros((len(obs), 10))


def test_standing_policy_does_not_walk():
    m = track(zero, 0.5, 0.0, episodes=3, episode_s=1.0, window_s=0.5, randomise=False)
    assert m["fall_rate"] == 0.0
    assert m["mean_vx_err_mps"] == pytest.approx(0.5, abs=0.05)  # it stands: error = the reference
    assert m["success_rate"] == 0.0 and not walking(m)
    assert m["step_frequency_hz"] == pytest.approx(1.25) and m["kp_factor"]["hip_roll"] == 1.0  # the report's
    zero_ref = track(zero, 0.0, 0.0, episodes=2, episode_s=1.0, window_s=0.5, randomise=False)
    assert zero_ref["success_rate"] == 1.0  # standing tracks v_ref = 0


def test_falls_are_counted():
    cfg = task_preset("walk")
    cfg = replace(cfg, reward=replace(cfg.reward, fall_height=0.9))  # every robot starts "fallen"
    m = track(zero, 0.5, 0.0, episodes=2, episode_s=1.0, window_s=0.5, cfg=cfg)
    assert m["fall_rate"] == 1.0 and m["success_rate"] == 0.0


def test_bad_arguments():
    with pytest.raises(ValueError, match="episodes"):
        track(zero, episodes=0)
    with pytest.raises(ValueError, match="window_s"):
        track(zero, episodes=1, episode_s=1.0, window_s=2.0)


def test_cli_eval_track_json(tmp_path, capsys):
    from slider_stack.cli import main
    from slider_stack.learn.export import PolicyWeights, to_onnx

    d = 97
    w = PolicyWeights(np.zeros(d, np.float32), np.ones(d, np.float32), 10.0, 1e-8,
                      ((np.zeros((10, d), np.float32), np.zeros(10, np.float32)),), "tanh")
    path = to_onnx(w, tmp_path / "zero.onnx")
    assert main(["eval", "track", "--policy", str(path), "--episodes", "2", "--seconds", "1", "--window",
                 "0.5", "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in ("fall_rate", "mean_vx_err_mps", "success_rate"):
        assert key in out
    assert out["walking"] is False


def test_cli_play_prints_distance_and_falls(tmp_path, capsys):
    from slider_stack.cli import main
    from slider_stack.learn.export import PolicyWeights, to_onnx

    d = 97
    w = PolicyWeights(np.zeros(d, np.float32), np.ones(d, np.float32), 10.0, 1e-8,
                      ((np.zeros((10, d), np.float32), np.zeros(10, np.float32)),), "tanh")
    path = to_onnx(w, tmp_path / "zero.onnx")
    assert main(["play", "--policy", str(path), "--seconds", "0.5", "--no-randomise"]) == 0
    out = capsys.readouterr().out
    assert "distance" in out and "falls 0" in out


def test_gait_measures_of_an_adaptive_policy_and_the_speed_sweep(tmp_path, capsys):
    """A constant-action policy of the adaptive task: the chosen frequency and stiffness come back per speed;
    standing still on the nominal pose makes no touchdown, so no cycle has one."""
    from slider_stack.cli import main
    from slider_stack.learn.export import PolicyWeights, to_onnx
    from slider_stack.policy.spec import spec_from_env
    from slider_stack.robot.description import default

    spec = spec_from_env(task_preset("adaptive"), default())
    d, a = spec.obs_size, spec.action_size
    bias = np.zeros(a, np.float32)
    bias[10] = 1.0  # 2.0 Hz
    bias[11:] = -1.0  # every kp factor 0.5
    w = PolicyWeights(np.zeros(d, np.float32), np.ones(d, np.float32), 10.0, 1e-8,
                      ((np.zeros((a, d), np.float32), bias),), "tanh")
    path = to_onnx(w, tmp_path / "const.onnx", spec.to_metadata())
    assert main(["eval", "track", "--policy", str(path), "--episodes", "2", "--seconds", "1.2", "--window",
                 "1.0", "--no-randomise", "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["step_frequency_hz"] == pytest.approx(2.0)
    from slider_stack.eval.common import policy_env_config

    narrow = replace(spec, extra_outputs=tuple(replace(e, lower=1.0, upper=1.5, offset=1.25, scale=0.25)
                                               if e.name == "step_frequency" else e for e in spec.extra_outputs))
    assert policy_env_config(None, narrow.to_metadata()).action.frequency_hz == (1.0, 1.5)  # from the spec
    assert all(v == pytest.approx(0.5) for v in out["kp_factor"].values())
    assert out["touchdowns_per_cycle_per_foot"] == 0.0 and out["one_touchdown_cycle_frac"] == 0.0
    assert np.isnan(out["cost_of_transport"]) and out["speed_bias"] == pytest.approx(-1.0, abs=0.1)

    from slider_stack.sim.track import speed_sweep
    from slider_stack.learn.runtime import OnnxPolicy

    r = speed_sweep(OnnxPolicy(path), (0.0, 0.5), episodes=1, episode_s=1.0, window_s=0.8, randomise=False,
                    cfg=task_preset("adaptive"))
    assert [p["vx_ref"] for p in r["points"]] == [0.0, 0.5] and r["worst_abs_speed_bias"] > 0.8

"""CI-sized learning test: PPO on the jump task raises the mean return clearly within a couple of minutes."""

import json
from dataclasses import replace

import pytest

import numpy as np

from slider_stack.learn import config as C
from slider_stack.learn.runner import make_env, make_ppo, mean_return, train
from slider_stack.learn.export import weights_from_sb3
from slider_stack.learn.runtime import NumpyPolicy, OnnxPolicy

MARGIN = 15.0  # return units (torso z^2 summed over a 2 s episode; standing scores about 48)


def test_jump_return_rises_and_the_run_resumes(tmp_path):
    cfg = C.load(None, "jump")
    venv = make_env(cfg)
    untrained = mean_return(NumpyPolicy(weights_from_sb3(make_ppo(cfg, venv, None), venv)), cfg, 8, 500)
    meta = train(cfg, tmp_path / "run", command="test")
    assert meta["steps"] >= cfg.train.steps
    trained = mean_return(OnnxPolicy(tmp_path / "run" / "policy.onnx"), cfg, 8, 500)
    assert trained > untrained + MARGIN, (untrained, trained)
    assert (tmp_path / "run" / "checkpoints" / "latest.zip").is_file()
    more = replace(cfg, train=replace(cfg.train, steps=meta["steps"] + 512))
    meta2 = train(more, tmp_path / "run", command="resume", resume=True)
    assert meta2["steps"] == meta["steps"] + 512
    state = json.loads((tmp_path / "run" / "state.json").read_text())
    assert state["commands"] == ["test", "resume"]
    saves = state["checkpoints"]  # every save's steps and wall-clock (what ship records for a checkpoint)
    assert saves[-1]["steps"] == meta2["steps"] and saves[-1]["train_wall_s"] == pytest.approx(meta2["train_wall_s"])
    assert [c["steps"] for c in saves] == sorted(c["steps"] for c in saves)
    assert meta2["train_wall_s"] > meta["train_wall_s"]
    assert np.isfinite(trained)


def test_init_starts_a_new_run_from_another_runs_weights(tmp_path):
    from stable_baselines3 import PPO

    cfg = C.load(None, "jump")
    small = replace(cfg, train=replace(cfg.train, steps=1024))
    train(small, tmp_path / "a", command="a")
    frozen = replace(small, ppo=replace(small.ppo, learning_rate=0.0))  # no update: the weights must carry over
    meta = train(frozen, tmp_path / "b", command="b", init=tmp_path / "a")
    assert meta["init"].endswith("latest.zip")
    assert 1024 <= meta["steps"] < 2048  # the new run counts its own steps from zero
    a = PPO.load(str(tmp_path / "a" / "checkpoints" / "latest.zip"), device="cpu").policy.state_dict()
    b = PPO.load(str(tmp_path / "b" / "checkpoints" / "latest.zip"), device="cpu").policy.state_dict()
    assert all(np.array_equal(a[k].numpy(), b[k].numpy()) for k in a)
    with pytest.raises(FileExistsError, match="already has a checkpoint"):
        train(frozen, tmp_path / "b", init=tmp_path / "a")
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        train(frozen, tmp_path / "c", init=tmp_path / "nothing")
    # reset_log_std: the same weights, the action noise set afresh
    noisy = replace(frozen, ppo=replace(frozen.ppo, reset_log_std=-0.3))
    train(noisy, tmp_path / "d", command="d", init=tmp_path / "a")
    d = PPO.load(str(tmp_path / "d" / "checkpoints" / "latest.zip"), device="cpu").policy.state_dict()
    assert np.allclose(d["log_std"].numpy(), -0.3) and not np.allclose(a["log_std"].numpy(), -0.3)
    assert all(np.array_equal(a[k].numpy(), d[k].numpy()) for k in a if k != "log_std")

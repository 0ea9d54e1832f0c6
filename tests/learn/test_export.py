"""ONNX export: the exported policy (with its normalisation) gives the torch policy's actions; bad files fail."""

from pathlib import Path

import numpy as np
import pytest
import torch

from slider_stack.learn import config as C
from slider_stack.learn.export import to_onnx, weights_from_sb3
from slider_stack.learn.runner import make_env, make_ppo, policy_metadata
from slider_stack.learn.runtime import NumpyPolicy, OnnxPolicy
from slider_stack.robot.description import default


@pytest.fixture(scope="module")
def trained_bits(tmp_path_factory):
    torch.set_num_threads(1)
    cfg = C.load(None, "jump")
    cfg = C.from_dict({"train": {"task": "jump", "num_envs": 4}, "ppo": {"n_steps": 16, "batch_size": 64,
                                                                          "net_arch": [32, 32]}})
    venv = make_env(cfg)
    model = make_ppo(cfg, venv, None)
    model.learn(64)  # one update: normalisation statistics and weights away from their init
    path = to_onnx(weights_from_sb3(model, venv), tmp_path_factory.mktemp("p") / "p.onnx",
                   policy_metadata(cfg, default()))
    return cfg, venv, model, path


def test_onnx_and_numpy_match_the_torch_policy(trained_bits):
    cfg, venv, model, path = trained_bits
    obs = venv.get_original_obs() if hasattr(venv, "get_original_obs") else None
    rng = np.random.default_rng(0)
    raw = rng.normal(0, 1, (64, venv.observation_space.shape[0])).astype(np.float32) * 0.3 + venv.obs_rms.mean
    with torch.no_grad():
        expected, _ = model.predict(venv.normalize_obs(raw), deterministic=True)
    expected = np.clip(expected, -1, 1)
    onnx_pol = OnnxPolicy(path)
    assert np.allclose(onnx_pol(raw), expected, atol=1e-5)
    assert np.allclose(NumpyPolicy(weights_from_sb3(model, venv))(raw), expected, atol=1e-5)
    assert onnx_pol(raw[0]).shape == (10,)
    assert onnx_pol.metadata["joint_names"][0] == "right_hip_roll"
    assert onnx_pol.metadata["history"] == 3
    del obs


def test_broken_or_missing_policy_files_are_reported(tmp_path, trained_bits):
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not an onnx file")
    with pytest.raises(ValueError, match="not a valid ONNX"):
        OnnxPolicy(bad)
    with pytest.raises(FileNotFoundError):
        OnnxPolicy(tmp_path / "missing.onnx")
    pol = OnnxPolicy(trained_bits[3])
    with pytest.raises(ValueError, match="observation must have"):
        pol(np.zeros(5, np.float32))


def test_config_files_reject_unknown_keys(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text('[train]\ntask = "walk"\nnum_envz = 3\n')
    with pytest.raises(ValueError, match="num_envz"):
        C.load(p)
    p.write_text('[ppo]\nn_steps = 8\n[env]\nreward = { slipp = 1.0 }\n')
    with pytest.raises(ValueError, match="slipp"):
        C.load(p)
    p.write_text("not toml [")
    with pytest.raises(ValueError, match="TOML"):
        C.load(p)
    for task in ("walk", "jump", "climb"):
        assert C.load(None, task).train.task == task


@pytest.mark.parametrize("path", sorted((Path(C.__file__).parent / "configs").rglob("*.toml")), ids=lambda p: p.stem)
def test_every_shipped_config_loads_and_builds_its_env(path):
    from slider_stack.sim.core import BatchedEnv

    cfg = C.load(path)
    assert cfg.train.task in ("walk", "jump", "climb", "adaptive") and cfg.train.steps > 0
    env = BatchedEnv(cfg.env, [0, 1])  # every stage's terrain and the randomisation build
    env.reset()
    for stage in range(len(cfg.env.stages)):
        env.set_stage(stage)
    env.reset()  # a stage with new terrain rebuilds the batch
    assert np.all(np.isfinite(env.step(np.zeros((2, env.action_size))).obs))

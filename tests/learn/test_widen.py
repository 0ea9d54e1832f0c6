"""learn.widen: an adaptive policy started from the shipped walking one acts as it did at first."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from slider_stack.learn import config as C
from slider_stack.learn.export import weights_from_sb3
from slider_stack.learn.runner import make_env, make_ppo
from slider_stack.learn.runtime import NumpyPolicy, OnnxPolicy
from slider_stack.learn.widen import load_into, onnx_weights, widen
from slider_stack.policy.core import PolicyCore
from slider_stack.policy.spec import spec_from_env
from slider_stack.robot.description import default
from slider_stack.sim.config import task_preset

ROOT = Path(__file__).resolve().parents[2]
WALK = str(ROOT / "policies/walk.onnx")


def test_widened_walk_policy_acts_as_the_walk_policy():
    cfg = C.load(ROOT / "slider_stack/learn/configs/adaptive_from_walk.toml")
    cfg = cfg.__class__(cfg.train.__class__(**{**cfg.train.__dict__, "num_envs": 2}), cfg.ppo, cfg.env)
    venv = make_env(cfg)
    model = make_ppo(cfg, venv, None)
    old, old_spec = onnx_weights(WALK)
    new_spec = spec_from_env(cfg.env, default())
    load_into(model, venv, widen(old, old_spec, new_spec))
    new = NumpyPolicy(weights_from_sb3(model, venv))
    walk = OnnxPolicy(WALK)
    rng = np.random.default_rng(1)
    hist = rng.normal(0, 0.3, (8, new_spec.history, 31))
    v_ref, t = rng.uniform(-0.5, 1.0, (8, 2)), rng.uniform(0, 5, 8)
    core_old, core_new = PolicyCore(old_spec), PolicyCore(new_spec)
    a_old = walk(core_old.observe(hist[:, :old_spec.history], v_ref, t))
    a_new = new(core_new.observe(hist, v_ref, t, phase=2 * np.pi * t / old_spec.clock_period_s))
    np.testing.assert_allclose(a_new[:, :10], a_old, atol=2e-4)
    np.testing.assert_allclose(core_new.frequency(a_new), 1.25, atol=1e-6)
    np.testing.assert_allclose(core_new.kp_factors(a_new), 1.0, atol=1e-6)


def test_widen_refuses_a_policy_of_other_gains_or_scales():
    old, old_spec = onnx_weights(WALK)
    cfg = task_preset("adaptive")
    spec = spec_from_env(cfg.__class__(**{**cfg.__dict__, "action": cfg.action.__class__(kp_scale=2.0,
                                                                                          stiffness=(0.5, 1.5))}),
                         default())
    with pytest.raises(ValueError, match="nominal gains"):
        widen(old, old_spec, spec)


def test_clean_stepping_config_explores_the_new_outputs_and_pays_for_off_clock_contact():
    """adaptive_clean.toml: more action noise on frequency and stiffness only; the env hands its clock phase
    to the reward, so a foot down in its swing window costs."""
    from dataclasses import replace

    from slider_stack.learn.runner import set_extra_log_std
    from slider_stack.sim.core import BatchedEnv
    from slider_stack.sim.config import with_randomisation

    cfg = C.load(ROOT / "slider_stack/learn/configs/adaptive_clean.toml")
    assert cfg.ppo.extra_log_std == -1.0 and cfg.env.reward.swing_contact > 0 and cfg.env.reward.stance_air > 0
    cfg = replace(cfg, train=replace(cfg.train, num_envs=2))
    model = make_ppo(cfg, make_env(cfg), None)
    set_extra_log_std(model, 10, cfg.ppo.extra_log_std)
    log_std = model.policy.log_std.detach().numpy()
    assert log_std.shape == (19,)
    np.testing.assert_allclose(log_std[:10], cfg.ppo.log_std_init)
    np.testing.assert_allclose(log_std[10:], -1.0)
    env = BatchedEnv(with_randomisation(cfg.env, False), [0])
    env.reset()
    costs = []
    for _ in range(10):  # standing on both feet through the right foot's swing window (phase share 0-0.4)
        costs.append(env.step(np.zeros((1, 19))).info["reward/swing_contact"][0])
    assert costs == [cfg.env.reward.swing_contact] * 10

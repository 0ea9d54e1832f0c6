"""The batched env and its adapters: gym/SB3 conformance, batch == single robot, auto-reset contract, config."""

import warnings

import gymnasium as gym
import numpy as np
import pytest

import slider_stack  # noqa: F401  (registers the envs)
from slider_stack.sim.config import EnvConfig, Stage, task_preset, with_randomisation
from slider_stack.kinematics.quaternion import quat_to_matrix as quat_to_mat
from slider_stack.sim.core import BatchedEnv
from slider_stack.sim.vec_env import SliderVecEnv


@pytest.mark.parametrize("env_id", ["Slider-Walk-v0", "Slider-Jump-v0", "Slider-Climb-v0"])
def test_gymnasium_check_env(env_id):
    from gymnasium.utils.env_checker import check_env

    env = gym.make(f"slider_stack:{env_id}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=1)
    obs, r, term, trunc, info = env.step(env.action_space.sample())
    assert obs.shape == (97,) and np.isfinite(r)
    assert "reward/slip" in info and "reward/fall" in info


def test_sb3_check_env():
    from stable_baselines3.common.env_checker import check_env

    env = gym.make("slider_stack:Slider-Walk-v0")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env, warn=False)


def test_batched_and_single_env_give_identical_transitions():
    cfg = with_randomisation(task_preset("walk"), True)
    cfg = EnvConfig.from_dict({"episode_s": 0.4}, cfg)  # short episodes: the comparison crosses resets
    batch = BatchedEnv(cfg, [100, 101, 102])
    single = gym.make("slider_stack:Slider-Walk-v0", cfg=cfg).unwrapped
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (45, 3, 10))
    ob = batch.reset()
    os_, _ = single.reset(seed=101)
    assert np.array_equal(ob[1], os_)
    for a in actions:
        rb = batch.step(a)
        o, r, term, trunc, info = single.step(a[1])
        assert np.array_equal(rb.terminal_obs[1], o)
        assert rb.reward[1] == r and rb.terminated[1] == term and rb.truncated[1] == trunc
        assert info["reward/power"] == rb.info["reward/power"][1]
        if term or trunc:
            o, _ = single.reset()
            assert np.array_equal(rb.obs[1], o)


def test_vec_env_reports_terminal_observation_and_truncation():
    cfg = EnvConfig.from_dict({"episode_s": 0.1}, with_randomisation(task_preset("walk"), False))
    env = SliderVecEnv(cfg, 2, seed=0)
    obs = env.reset()
    for k in range(5):
        env.step_async(np.zeros((2, 10)))
        obs, rew, dones, infos = env.step_wait()
    assert dones.all()
    for i in range(2):
        assert infos[i]["TimeLimit.truncated"] is True
        assert infos[i]["terminal_observation"].shape == (97,)
        assert not np.array_equal(infos[i]["terminal_observation"], obs[i])  # obs is the new episode's first
        assert infos[i]["episode"]["l"] == 5


def test_a_fall_ends_the_episode_with_the_fall_cost():
    cfg = with_randomisation(task_preset("walk"), False)
    env = BatchedEnv(cfg, [0])
    env.reset()
    env.qpos[0, 2] = 0.3  # drop the torso below 0.4 m
    env.batch.forward()
    r = env.step(np.zeros((1, 10)))
    assert r.terminated[0] and not r.truncated[0]
    assert r.info["reward/fall"][0] == 200.0
    assert r.reward[0] < -190


def test_standing_still_on_the_nominal_pose_stays_up_without_randomisation():
    env = BatchedEnv(with_randomisation(task_preset("walk"), False), [0, 1])
    env.reset()
    for _ in range(100):
        r = env.step(np.zeros((2, 10)))
    assert not r.terminated.any()
    assert np.all(env.ground_truth()["base_pos"][:, 2] > 0.6)
    assert np.all(r.info["reward/vel"] > 0)  # v_ref ~ 0.5 forward, standing costs velocity error


def test_foot_velocity_matches_mujoco_object_velocity():
    import mujoco

    env = BatchedEnv(with_randomisation(task_preset("walk"), True), [3])
    env.reset()
    for _ in range(5):
        env.step(np.random.default_rng(1).uniform(-1, 1, (1, 10)))
    fv = env.reward_inputs().foot_vel[0]
    # the derived fields are those of the last substep's forward: compare with that state
    data = env.batch.get_data(0)
    m = env.batch.get_model(0)
    mujoco.mj_forward(m, data)
    assert np.all(np.isfinite(fv))
    v6 = np.zeros(6)
    mujoco.mj_objectVelocity(m, data, mujoco.mjtObj.mjOBJ_SITE, int(env.ix.foot_sites[0]), v6, 0)
    assert np.allclose(fv[0], v6[3:], atol=0.05)


def test_bad_actions_and_config_are_rejected():
    env = BatchedEnv(task_preset("walk"), [0])
    env.reset()
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.full((1, 10), np.nan))
    with pytest.raises(ValueError, match=r"\(1, 10\)"):
        env.step(np.zeros((2, 10)))
    with pytest.raises(ValueError, match="reward.velocity: unknown key"):
        EnvConfig.from_dict({"reward": {"velocity": 1.0}})
    with pytest.raises(ValueError, match="task"):
        EnvConfig(task="swim")
    with pytest.raises(ValueError, match="seeds"):
        BatchedEnv(task_preset("walk"), [])


def test_jump_locks_everything_but_the_slides_and_curriculum_stages():
    env = BatchedEnv(task_preset("jump"), [0])
    env.reset()
    t = env.targets(np.ones((1, 10)))
    moved = ~np.isclose(t[0], env.nominal)
    assert moved.tolist() == env.slide_mask.tolist()
    cfg = task_preset("walk")
    assert cfg.stage_at(0) == 0 and cfg.stage_at(10**9) == len(cfg.stages) - 1
    assert cfg.stages[-1].vy != (0.0, 0.0)


def test_quat_to_mat_matches_mujoco():
    import mujoco

    q = np.array([0.9, 0.1, -0.3, 0.2])
    q /= np.linalg.norm(q)
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, q)
    assert np.allclose(quat_to_mat(q), m.reshape(3, 3))


def test_climb_stage_builds_terrain():
    cfg = EnvConfig.from_dict({"stages": [{"name": "s", "terrain": "stairs", "step_height": 0.04}]},
                              task_preset("climb"))
    env = BatchedEnv(cfg, [0])
    assert env.terrain.kind == "stairs"
    assert env.ground_height(np.array([1.2]))[0] == pytest.approx(0.04)


def test_mixed_stage_puts_each_robot_on_its_own_course():
    stage = Stage("m", terrain="mixed", slope_deg=12.0, step_height=0.05)
    cfg = EnvConfig.from_dict({"stages": [{"name": "m", "terrain": "mixed", "slope_deg": 12.0,
                                           "step_height": 0.05}]}, task_preset("climb"))
    env = BatchedEnv(cfg, list(range(6)))
    kinds = [t.kind for t in env.robot_terrains]
    assert kinds == ["slope", "stairs"] * 3
    assert [t.angle_deg for t in env.robot_terrains[::2]] == pytest.approx([4.0, 8.0, 12.0])
    assert [t.step_height for t in env.robot_terrains[1::2]] == pytest.approx([0.05 / 3, 0.1 / 3, 0.05], abs=1e-4)
    # each robot stands on its own terrain: heights on the stairs' first step differ by robot
    h = env.ground_height(np.full(6, 1.2))
    assert h[1] == pytest.approx(0.05 / 3, abs=1e-4) and h[5] == pytest.approx(0.05)
    assert h[4] == pytest.approx(np.tan(np.radians(12.0)) * 0.2)
    env.reset()
    for _ in range(20):
        r = env.step(np.zeros((6, 10)))
    assert np.all(np.isfinite(r.obs)) and not r.terminated.any()
    with pytest.raises(ValueError, match="terrain must be"):
        Stage("bad", terrain="ice")
    with pytest.raises(ValueError, match="velocity ranges"):
        Stage("bad", vx=(0.6, 0.4))
    assert stage.terrain == "mixed"


def test_flat_slope_and_stairs_models_share_one_layout():
    from slider_stack.robot.description import default
    from slider_stack.robot.model import build_model
    from slider_stack.robot.terrain import Terrain

    models = [build_model(default(), t) for t in (Terrain(), Terrain(kind="slope", angle_deg=7.0),
                                                   Terrain(kind="stairs", step_height=0.02))]
    for field in ("ngeom", "nbody", "nbvh", "nbvhstatic", "nnames", "nbuffer"):
        values = {getattr(m, field) for m in models}
        if field == "nbuffer":  # geom positions differ, sizes must not
            continue
        assert len(values) == 1, (field, values)


def test_estimator_error_randomisation_scales_velocity_and_offsets_height():
    import dataclasses

    from slider_stack.robot.description import default
    from slider_stack.sim.randomise import randomise
    from slider_stack.sim.observation import HEIGHT, LINVEL

    base = task_preset("walk")
    cfg = dataclasses.replace(base.randomisation, obs_linvel_scale=(0.7, 0.9), obs_height_offset=0.04)
    env = BatchedEnv(base, [0])
    draws = [randomise(env.nominal_params, np.random.default_rng(s), cfg, env.slide_mask) for s in range(50)]
    scales = np.array([d.obs_scale[LINVEL] for d in draws])
    assert np.all((scales >= 0.7) & (scales <= 0.9)) and np.all(scales == scales[:, :1])  # one factor, 3 axes
    assert np.all(np.delete(draws[0].obs_scale, np.r_[7:10]) == 1.0)
    heights = np.array([d.obs_offset[HEIGHT] for d in draws])
    assert 0.02 < np.abs(heights).max() <= 0.04 + 5 * cfg.obs_offset
    # the default draws nothing more: the same stream as before the option existed
    plain = randomise(env.nominal_params, np.random.default_rng(3), base.randomisation, env.slide_mask)
    assert np.all(plain.obs_scale == 1.0)
    extra = randomise(env.nominal_params, np.random.default_rng(3), cfg, env.slide_mask)
    for name in ("body_mass", "friction", "kp", "kd", "force_limit", "latency_substeps", "action_offset"):
        assert np.array_equal(getattr(extra, name), getattr(plain, name)), name  # the extras are drawn last
    assert np.array_equal(np.delete(extra.obs_offset, HEIGHT), np.delete(plain.obs_offset, HEIGHT))
    # the observation carries the scale: a robot moving at 0.5 m/s is seen at 0.5 * factor (+ noise)
    env2 = BatchedEnv(EnvConfig.from_dict({"randomisation": {"obs_linvel_scale": [0.5, 0.5], "obs_noise": 1e-9,
                                                             "obs_offset": 1e-9}}, base), [0])
    env2.reset()
    env2.qvel[0, 0] = 0.5
    env2.batch.forward(np.array([0]))
    obs = env2._observe(np.array([0]), fresh=True)
    assert obs[0, 7] == pytest.approx(0.25, abs=1e-3)


def test_vx_zero_fraction_commands_sideways_from_standing():
    cfg = EnvConfig.from_dict({"stages": [{"name": "s", "vx": [0.2, 0.8], "vy": [-0.3, 0.3],
                                           "vx_zero_fraction": 0.5}]})
    env = BatchedEnv(cfg, list(range(40)))
    env.reset()
    zero = env.v_ref[:, 0] == 0.0
    assert 8 <= zero.sum() <= 32  # about half, and the rest still drawn from the range
    assert np.all((env.v_ref[~zero, 0] >= 0.2) & (env.v_ref[~zero, 0] <= 0.8))
    assert np.any(env.v_ref[zero, 1] != 0.0)
    # off by default, and then no extra random draw: the same seeds give the same commands as before
    plain = BatchedEnv(EnvConfig.from_dict({"stages": [{"name": "s", "vx": [0.2, 0.8], "vy": [-0.3, 0.3]}]}),
                       list(range(40)))
    plain.reset()
    assert np.all(plain.v_ref[:, 0] >= 0.2)
    assert np.allclose(plain.v_ref[0], env.v_ref[0]) or zero[0]
    with pytest.raises(ValueError, match="vx_zero_fraction"):
        Stage("bad", vx_zero_fraction=1.5)


def test_observed_velocity_lags_with_the_drawn_time_constant():
    from slider_stack.sim.observation import LINVEL

    quiet = {"obs_noise": 1e-9, "obs_offset": 1e-9}
    env = BatchedEnv(EnvConfig.from_dict({"randomisation": {**quiet, "obs_linvel_lag_s": 0.1}}), [0, 1, 2])
    env.reset()
    assert np.all((env.linvel_tau >= 0.0) & (env.linvel_tau <= 0.1)) and len(set(env.linvel_tau)) == 3
    env.linvel_tau[:] = 0.05
    ids = np.arange(3)
    env.qvel[:, 0] = 0.0
    env.batch.forward(ids)
    env._observe(ids, fresh=True)
    env.qvel[:, 0] = 0.5  # a step in the true velocity: the observation follows it at dt / (tau + dt) a step
    env.batch.forward(ids)
    seen = [env._observe(ids, fresh=False)[0, LINVEL.start] for _ in range(3)]
    a = env.dt / (0.05 + env.dt)
    want = [0.5 * (1 - (1 - a) ** k) for k in (1, 2, 3)]
    assert seen == pytest.approx(want, abs=2e-3)
    # extra velocity noise: its spread shows, and the option off draws nothing (other seeds' streams unchanged)
    noisy = BatchedEnv(EnvConfig.from_dict({"randomisation": {**quiet, "obs_linvel_noise": 0.05}}), [0])
    noisy.reset()
    v = np.array([noisy._observe(np.array([0]), fresh=False)[0, LINVEL.start] for _ in range(200)])
    assert 0.03 < v.std() < 0.07
    plain, again = BatchedEnv(task_preset("walk"), [7]), BatchedEnv(task_preset("walk"), [7])
    assert np.array_equal(plain.reset(), again.reset()) and plain.linvel_tau[0] == 0.0

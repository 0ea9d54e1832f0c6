"""Slope and stairs sweeps: per-robot terrains in one batch, the success rule, determinism, bad input, CLI."""

import json

import numpy as np
import pytest

from slider_stack.cli import main
from slider_stack.eval.common import full_success, policy_env_config, trial_config
from slider_stack.eval.course import CourseLog, CourseProtocol, course_success
from slider_stack.eval.slope import slope_sweep
from slider_stack.eval.stairs import stairs_sweep
from slider_stack.robot.terrain import Terrain
from slider_stack.sim.config import task_preset
from slider_stack.sim.core import BatchedEnv

QUICK = CourseProtocol(time_factor=1.0)


def standing(obs: np.ndarray) -> np.ndarray:
    """Zero actions: the nominal pose."""
    return np.zeros((len(obs), 10))


def test_each_robot_on_its_own_terrain_matches_a_one_robot_env():
    cfg = trial_config(task_preset("walk"), 0.5, 2.0, randomise=True)
    terrains = [Terrain(kind="slope", angle_deg=a) for a in (5.0, 15.0)]
    batch = BatchedEnv(cfg, [3, 4], terrains=terrains)
    one = BatchedEnv(cfg, [4], terrains=terrains[1:])
    rng = np.random.default_rng(1)
    acts = rng.uniform(-0.5, 0.5, (40, 2, 10))
    batch.reset(), one.reset()
    for a in acts:
        rb, r1 = batch.step(a), one.step(a[1:])
    assert np.array_equal(rb.obs[1], r1.obs[0])
    assert batch.sim_models[0].geom_quat.tolist() != batch.sim_models[1].geom_quat.tolist()
    h = batch.ground_height(np.array([2.0, 2.0]))  # 1 m up each ramp
    assert h == pytest.approx([np.tan(np.radians(5.0)), np.tan(np.radians(15.0))])


def test_terrains_of_one_batch_need_one_geom_count_and_one_per_robot():
    cfg = trial_config(task_preset("walk"), 0.5, 1.0, randomise=False)
    mixed = BatchedEnv(cfg, [0, 1], terrains=[Terrain(kind="slope"), Terrain(kind="stairs")])  # one layout
    assert [t.kind for t in mixed.robot_terrains] == ["slope", "stairs"]
    with pytest.raises(ValueError, match="same number of geoms"):
        BatchedEnv(cfg, [0, 1], terrains=[Terrain(kind="stairs", n_steps=3), Terrain(kind="stairs", n_steps=4)])
    with pytest.raises(ValueError, match="one per robot"):
        BatchedEnv(cfg, [0, 1], terrains=[Terrain(kind="slope")])


def test_success_rule_arithmetic():
    pr = CourseProtocol(vx=0.5, after_m=1.0, speed_tol=0.25)
    nan = np.nan
    fell = np.array([False, False, True, False, False, False])
    off = np.array([False, False, False, True, False, False])
    t_end = np.array([10.0, 10.0, 10.0, 10.0, nan, 10.0])
    t_goal = np.array([12.0, 11.0, 12.0, 12.0, nan, 14.5])  # speeds 0.5, 1.0, -, -, -, 0.22
    assert course_success(fell, off, t_end, t_goal, pr).tolist() == [True, False, False, False, False, False]


def test_course_log_follows_synthetic_walks_to_the_verdict():
    pr = CourseProtocol(vx=0.5, after_m=1.0, speed_tol=0.25, lane_m=1.5)
    terrains = [Terrain(kind="slope", angle_deg=10.0, ramp_length=2.0, start_x=1.0)] * 4  # ends at x = 5
    log = CourseLog(np.zeros(4), terrains, pr)
    dt = 0.02
    for k in range(1, 801):
        t = k * dt
        x = np.array([0.5 * t, 0.5 * t if t <= 10 else 5 + 0.2 * (t - 10), 0.5 * t if t < 3 else 0.0, 0.5 * t])
        y = np.array([0.0, 0.0, 0.0, 0.0 if t < 4 else 2.0])
        if not log.update(t, x, y, np.array([False, False, abs(t - 3) < dt / 2, False])):
            break
    assert log.fell.tolist() == [False, False, True, False] and log.off.tolist() == [False, False, False, True]
    assert log.t_end[0] == pytest.approx(10.0) and log.t_goal[0] == pytest.approx(12.0)
    assert log.t_goal[1] == pytest.approx(15.0) and np.isnan(log.t_end[2:]).all()
    assert log.max_x[2] == pytest.approx(1.49) and k == 750  # stops once every robot is judged
    assert course_success(log.fell, log.off, log.t_end, log.t_goal, pr).tolist() == [True, False, False, False]


def test_full_success_is_the_last_value_of_the_unbroken_run_from_the_bottom():
    assert full_success([5.0, 10.0, 12.5, 15.0], [1.0, 1.0, 1.0, 0.5]) == 12.5
    assert full_success([15.0, 5.0, 10.0], [1.0, 1.0, 0.9]) == 5.0
    assert full_success([5.0, 10.0], [0.0, 1.0]) == 0.0


def test_standing_robot_never_crosses_and_the_sweep_repeats_for_a_seed():
    a = slope_sweep(standing, (5.0, 10.0), trials=1, seed=3, protocol=QUICK)
    b = slope_sweep(standing, (5.0, 10.0), trials=1, seed=3, protocol=QUICK)
    a.pop("wall_s"), b.pop("wall_s")
    assert a == b
    assert a["full_success_deg"] == 0.0 and a["success_rate"] == [0.0, 0.0]
    assert a["fall_rate"] == [0.0, 0.0] and a["crossed_rate"] == [0.0, 0.0]
    assert max(a["mean_max_progress_m"]) < 0.3


def test_sweeps_reject_bad_values():
    with pytest.raises(ValueError, match="angles_deg"):
        slope_sweep(standing, (0.0, 5.0))
    with pytest.raises(ValueError, match="heights_m"):
        stairs_sweep(standing, (0.02, float("nan")))
    with pytest.raises(ValueError, match="repeat"):
        stairs_sweep(standing, (0.02, 0.02))
    with pytest.raises(ValueError, match="time_factor"):
        CourseProtocol(time_factor=0.5)


def test_policy_config_comes_from_the_sidecar_then_the_metadata(tmp_path):
    cfg = task_preset("walk")
    side = tmp_path / "p.onnx"
    raw = json.loads(json.dumps({"config": {"env": {"task": "walk", "action": {"hip_pitch_kp_scale": 4.0}}}}))
    (tmp_path / "p.json").write_text(json.dumps(raw))
    assert policy_env_config(side).action.hip_pitch_kp_scale == 4.0
    (tmp_path / "p.json").write_text("not json")
    meta = {"action_scale": [0.2, 0.5, 0.1, 0.3, 0.3] * 2, "history": 2, "kp_scale": 0.75, "task": "walk"}
    got = policy_env_config(side, meta)
    assert (got.action.hip_roll, got.action.hip_pitch, got.action.kp_scale, got.history) == (0.2, 0.5, 0.75, 2)
    assert policy_env_config(None).action == cfg.action


def test_stairs_cli_writes_figure_and_json(standing_onnx, tmp_path, capsys):
    rc = main(["eval", "stairs", "--policy", str(standing_onnx), "--out", str(tmp_path), "--heights", "0.02",
               "0.05", "--trials", "1", "--json"])
    assert rc == 0
    last = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert last["full_success_m"] == 0.0 and last["heights_m"] == [0.02, 0.05] and last["robots"] == 2
    assert (tmp_path / "stairs.png").stat().st_size > 500
    assert json.loads((tmp_path / "stairs.json").read_text())["success_rate"] == [0.0, 0.0]

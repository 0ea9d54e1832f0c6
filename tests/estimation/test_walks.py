"""The walk library: a short real policy walk, its inputs as the estimator reads them, the cache, the metrics."""

import dataclasses
import math

import numpy as np
import pytest

from slider_stack.estimation import walks as W
from slider_stack.estimation.estimator import KalmanEstimator, ReportEstimator
from slider_stack.robot.terrain import Terrain

CFG = W.WalkConfig(duration_s=1.5, stand_s=0.5)


@pytest.fixture(scope="module")
def walk() -> W.Walk:
    return W.generate(W.scenario("flat_0.5"), 7, CFG)


def test_the_policy_walks_and_the_inputs_are_the_robots(walk: W.Walk) -> None:
    assert not walk.fell and walk.start == 50  # 0.5 s standing at the 100 Hz motor rate
    assert walk.pos[-1, 0] - walk.pos[walk.start, 0] > 0.3  # it walked forwards
    assert len(walk.t) == 200 and np.allclose(np.diff(walk.t), 0.01)
    age = walk.imu_age[np.isfinite(walk.imu_age)]
    # the line reaches the estimator imu_lag_s after it was sampled, and waits up to a Pico period at a tick
    assert age.min() >= CFG.imu_lag_s - 1e-9 and age.max() <= CFG.imu_lag_s + 1 / CFG.imu_rate_hz + 0.002
    inputs = walk.inputs()
    assert inputs[0][2] is None  # no line has arrived at t = 0
    imu = inputs[-1][2]
    assert imu.t <= walk.t[-1] and np.round(imu.gyro, 3) == pytest.approx(imu.gyro)  # three decimals, as the Pico
    touchdowns = np.diff((walk.foot_force[walk.start:] > 1.0).astype(int), axis=0) == 1
    assert touchdowns.sum() >= 3  # it steps


def test_the_cache_returns_the_same_walk(tmp_path, walk: W.Walk) -> None:
    a = W.load_or_generate(W.scenario("flat_0.5"), 7, CFG, cache_dir=tmp_path)
    assert len(list(tmp_path.iterdir())) == 1
    b = W.load_or_generate(W.scenario("flat_0.5"), 7, CFG, cache_dir=tmp_path)
    for f in dataclasses.fields(W.Walk):
        va, vb, vw = getattr(a, f.name), getattr(b, f.name), getattr(walk, f.name)
        if isinstance(va, np.ndarray):
            np.testing.assert_array_equal(va, vb)
            np.testing.assert_array_equal(va, vw)  # generation is reproducible from the seed
        elif not (isinstance(va, float) and math.isnan(va)):
            assert va == vb == vw


def test_metrics_and_evaluate_count_both_estimators(walk: W.Walk) -> None:
    kf = W.metrics(walk, W.replay(walk, KalmanEstimator()))
    assert kf["valid_fraction"] > 0.6 and kf["drift_pct"] < 50 and kf["vel_rmse_mps"] < 0.5
    res = W.evaluate([walk])
    assert res["walks"] == 1 and res["falls"] == 0
    for kind in ("kf", "report"):
        assert set(res[kind]["scenarios"]) == {"flat_0.5"}
        assert math.isfinite(res[kind]["drift_pct"])
    assert W.metrics(walk, W.replay(walk, ReportEstimator()))["distance_m"] == pytest.approx(kf["distance_m"])


def test_unknown_scenarios_and_bad_configs_are_refused() -> None:
    with pytest.raises(ValueError, match="unknown scenario"):
        W.scenario("moonwalk")
    with pytest.raises(ValueError, match="policy"):
        W.Scenario("x", policy="run")
    with pytest.raises(ValueError, match="imu_lag_s"):
        W.WalkConfig(imu_lag_s=-1.0)


@pytest.fixture(scope="module")
def stairs() -> W.Walk:
    sc = W.Scenario("steps", policy="climb", terrain=Terrain(kind="stairs", step_height=0.04, start_x=0.2))
    return W.generate(sc, 3, W.WalkConfig(duration_s=2.5, stand_s=0.3))


def test_height_above_feet_follows_the_stance_foot_up_a_step(stairs: W.Walk) -> None:
    h = W.height_above_feet(stairs)
    up = stairs.ground_feet.min(1) > 0.03  # both feet on the first step
    assert up.any()
    # world z rose by the step; above the loaded feet, the base is about as high as above the ground under it
    # (the policy's observation) and as high as it walked on the flat
    flat = slice(stairs.start, stairs.start + 20)
    assert stairs.pos[up, 2].mean() - stairs.pos[flat, 2].mean() > 0.03
    assert abs(h[up].mean() - stairs.height[up].mean()) < 0.02
    assert abs(h[up].mean() - h[flat].mean()) < 0.05


def test_the_estimate_reports_the_height_above_the_feet_on_stairs(stairs: W.Walk) -> None:
    """The height contract: z is the base's height above the ground under the stance feet, not world z."""
    track = W.replay(stairs, KalmanEstimator())
    ok = np.isfinite(track.position).all(1)
    ok[:stairs.start] = False
    up = ok & (stairs.ground_feet.min(1) > 0.03)
    err_feet = track.position[up, 2] - W.height_above_feet(stairs)[up]
    err_world = track.position[up, 2] - stairs.pos[up, 2]
    assert abs(err_feet.mean()) < 0.01 < abs(err_world.mean())  # off world z by the step, on the contract

"""The lockstep check: twin plant + deployed pipeline in one process (no wall clock)."""

import math
from pathlib import Path

import pytest

from slider_stack.estimation.estimator import EstimatorConfig
from slider_stack.nodes.estimator import estimator_config
from slider_stack.twin.lockstep import LockstepConfig, run, twin_policy_params

POLICY = str(Path(__file__).resolve().parents[2] / "policies" / "walk.onnx")


def test_shipped_policy_walks_on_the_true_state_and_the_estimate_is_measured() -> None:
    r = run(POLICY, LockstepConfig(seconds=2.0, state="truth"))
    assert r["falls"] == 0 and r["distance_m"] > 0.5  # 0.5 m/s for 2 s, from standing
    assert math.isfinite(r["estimate_vx_rmse_mps"]) and r["estimate_vx_rmse_mps"] < 0.3
    assert abs(r["estimate_height_bias_m"]) < 0.1


def test_lockstep_on_the_deployed_chain_reads_the_pico_lines_and_the_motor_replies() -> None:
    # the Pico's noisy three-decimal lines and the MIT replies' quantisation: the same walk, a different estimate
    ideal = run(POLICY, LockstepConfig(seconds=2.0, state="estimate"))
    deployed = run(POLICY, LockstepConfig(seconds=2.0, state="estimate", imu="pico", replies="codec", seed=3))
    assert deployed["falls"] == 0 and deployed["distance_m"] > 0.5
    assert abs(deployed["estimate_height_bias_m"]) < 0.1 and deployed["estimate_vx_rmse_mps"] < 0.3
    assert deployed["estimate_vx_rmse_mps"] != ideal["estimate_vx_rmse_mps"]


def test_lockstep_config_refuses_bad_values() -> None:
    with pytest.raises(ValueError, match="state"):
        LockstepConfig(state="oracle")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="delay_ms"):
        LockstepConfig(delay_ms=25.0)
    with pytest.raises(ValueError, match="imu"):
        LockstepConfig(imu="perfect")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="replies"):
        LockstepConfig(replies="exact")  # type: ignore[arg-type]


def test_a_late_imu_and_the_estimator_settings_change_the_estimate() -> None:
    base = dict(seconds=2.0, state="estimate", imu="pico", replies="codec", seed=3, act_before_estimate=False)
    on_time = run(POLICY, LockstepConfig(**base))
    late = run(POLICY, LockstepConfig(**base, imu_lag_lines=2))
    stale = run(POLICY, LockstepConfig(**{**base, "act_before_estimate": True}))
    as_twin = run(POLICY, LockstepConfig(**{**base, "act_before_estimate": None}))
    assert as_twin["estimate_vx_rmse_mps"] == stale["estimate_vx_rmse_mps"]  # the twin graph's policy acts first
    assert stale["falls"] == 0 and stale["estimate_vx_rmse_mps"] != on_time["estimate_vx_rmse_mps"]
    defaults = run(POLICY, LockstepConfig(**base, estimator_config={}))
    assert late["estimate_vx_rmse_mps"] != on_time["estimate_vx_rmse_mps"]
    assert defaults["estimate_vx_rmse_mps"] != on_time["estimate_vx_rmse_mps"]  # the twin graph's are not these
    assert twin_policy_params()["estimator_config"]["kalman"]["accel_noise"] != EstimatorConfig().kalman.accel_noise


def test_estimator_settings_from_a_mapping_refuse_unknown_keys_and_wrong_types() -> None:
    cfg = estimator_config({"contact_height_band": [0.01, 0.03], "kalman": {"accel_noise": 0.2}})
    assert cfg.contact_height_band == (0.01, 0.03) and cfg.kalman.accel_noise == 0.2
    assert estimator_config({}) == EstimatorConfig()
    with pytest.raises(ValueError, match="acel_noise: unknown key"):
        estimator_config({"acel_noise": 0.2})
    with pytest.raises(ValueError, match="kalman.acel_noise: unknown key"):
        estimator_config({"kalman": {"acel_noise": 0.2}})
    with pytest.raises(ValueError, match="must be a number"):
        estimator_config({"kalman": {"accel_noise": "high"}})
    with pytest.raises(ValueError, match="imu_lag_lines"):
        LockstepConfig(imu="pico", imu_lag_lines=-1)
    with pytest.raises(ValueError, match="needs imu='pico'"):
        LockstepConfig(imu_lag_lines=1)  # the ideal IMU has no lines to delay: refused, not ignored

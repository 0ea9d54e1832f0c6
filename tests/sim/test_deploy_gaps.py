"""What the deployed stack adds to the simulator: saturated encoder speeds and loop latency beyond one step."""

import dataclasses

import numpy as np
import pytest

from slider_stack.kinematics.transmission import encoder_velocity_limits
from slider_stack.robot.description import default
from slider_stack.sim.config import task_preset, with_randomisation
from slider_stack.sim.core import BatchedEnv


def test_encoder_velocity_limits_follow_the_motor_ranges() -> None:
    d = default()
    lim = encoder_velocity_limits(d)
    names = d.joint_names
    assert lim[names.index("right_slide")] == pytest.approx(d.motor("right_slide").model.v_max * d.slide_ratio)
    assert lim[names.index("left_hip_roll")] == d.motor("left_roll").model.v_max
    assert np.isinf(lim[names.index("right_foot_pitch")])


def test_observed_joint_speed_saturates_like_the_replies() -> None:
    env = BatchedEnv(task_preset("walk"), seeds=range(2), nthread=1)
    env.reset()
    env.qvel[:, env.ix.dof] = 50.0  # faster than any AK reply can report
    seen = env.robot_state()["joint_vel"]
    lim = encoder_velocity_limits(default())
    np.testing.assert_allclose(seen, np.minimum(50.0, lim)[None, :].repeat(2, 0))


def _with_latency(n: int):  # type: ignore[no-untyped-def]
    cfg = with_randomisation(task_preset("walk"), True)
    return dataclasses.replace(cfg, randomisation=dataclasses.replace(cfg.randomisation, latency_substeps=n))


def test_latency_longer_than_a_policy_step_acts_on_older_targets() -> None:
    env = BatchedEnv(_with_latency(15), seeds=range(3), nthread=1)
    env.reset()
    env.latency[:] = [0, 12, 15]
    first = env.step(np.zeros((3, 10)))
    assert np.all(np.isfinite(first.obs))
    # a step later, the robot with 15 substeps of latency still has not seen the latest targets at substep 0..4
    env.step(np.ones((3, 10)))
    assert np.allclose(env.prev2_target, env.targets(np.zeros((3, 10))), atol=0.1)


def test_latency_of_two_steps_is_refused() -> None:
    with pytest.raises(ValueError, match="latency_substeps"):
        BatchedEnv(_with_latency(20), seeds=range(1), nthread=1)

"""Excitation: inside the limits less the margin, under the speed limit, velocity targets are the derivative."""

from __future__ import annotations

import numpy as np
import pytest

from slider_stack.robot import description as D
from slider_stack.sysid.excitation import ExcitationConfig, band, generate, joint_speed_limits


@pytest.mark.parametrize("joint", ["right_hip_roll", "left_hip_roll", "right_hip_pitch", "left_slide",
                                   "right_foot_pitch"])
def test_within_limits_and_speed(desc: D.RobotDescription, joint: str) -> None:
    cfg = ExcitationConfig(joints=(joint,), chirp_s=3.0, f1_hz=20.0)  # f1 far too fast: must be capped
    t, q, qd = generate(desc, cfg)
    c = desc.joint_names.index(joint)
    lo, hi = desc.joint(joint).limits
    m = cfg.margin * (hi - lo)
    assert q[:, c].min() >= lo + m - 1e-12 and q[:, c].max() <= hi - m + 1e-12
    assert np.abs(qd[:, c]).max() <= cfg.speed_fraction * joint_speed_limits(desc)[joint] * 1.05
    others = [k for k in range(10) if k != c]
    np.testing.assert_array_equal(q[:, others], np.tile(np.array(desc.nominal_pose)[others], (t.size, 1)))
    assert np.ptp(q[:, c]) > 0.5 * band(desc, joint, cfg)[1]  # it really moves


def test_velocity_target_is_derivative_of_smooth_part(desc: D.RobotDescription) -> None:
    cfg = ExcitationConfig(joints=("right_hip_pitch",), n_steps=0, chirp_s=3.0)
    t, q, qd = generate(desc, cfg)
    c = 1
    smooth = qd[:, c] != 0
    num = np.gradient(q[:, c], t)
    assert np.abs(num - qd[:, c])[smooth].max() < 0.05 * np.abs(qd[:, c]).max()


def test_joints_in_turn_and_uniform_ticks(desc: D.RobotDescription) -> None:
    t, q, _ = generate(desc, ExcitationConfig(joints=("right_hip_roll", "right_hip_pitch"), chirp_s=2.0))
    np.testing.assert_allclose(np.diff(t), 0.01)
    moving = np.abs(q - np.array(desc.nominal_pose)) > 1e-9
    first_roll, first_pitch = np.argmax(moving[:, 0]), np.argmax(moving[:, 1])
    assert first_pitch > first_roll and not (moving[:, 0] & moving[:, 1]).any()


def test_speed_limits_follow_transmission(desc: D.RobotDescription) -> None:
    v = joint_speed_limits(desc)
    assert v["right_hip_roll"] == pytest.approx(2.93)
    assert v["left_slide"] == pytest.approx(41.87 * 0.0085)
    assert 0 < v["right_foot_pitch"] < 41.87  # the linkage gears the motor down


@pytest.mark.parametrize("kw,msg", [({"joints": ()}, "at least one joint"), ({"f0_hz": 3.0}, "f0_hz < f1_hz"),
                                    ({"amplitude": 1.5}, "amplitude"), ({"n_steps": -1}, "n_steps")])
def test_bad_config(kw: dict, msg: str) -> None:
    with pytest.raises(ValueError, match=msg):
        ExcitationConfig(**{"joints": ("right_hip_pitch",), **kw})


def test_unknown_joint(desc: D.RobotDescription) -> None:
    with pytest.raises(KeyError, match="no joint 'right_knee'"):
        generate(desc, ExcitationConfig(joints=("right_knee",)))

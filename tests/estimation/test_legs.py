"""Leg kinematics from the robot description: positions against the simulated robot, J qdot, foot forces."""

import mujoco
import numpy as np
import pytest

from slider_stack.estimation.gait import ScriptedGait
from slider_stack.estimation.legs import LegKinematics
from slider_stack.robot.description import default
from slider_stack.robot.model import build_model, index

DESC = default()
LEGS = LegKinematics(DESC)


def _quat_mat(q: np.ndarray) -> np.ndarray:
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, q)
    return m.reshape(3, 3)


def test_feet_match_the_walking_simulation() -> None:
    model = build_model(DESC)
    data = mujoco.MjData(model)
    ix = index(model, DESC)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    gait = ScriptedGait(ix, DESC)
    gait.reset(model, data, np.random.default_rng(0))
    sole = np.array([0.0, 0.0, -DESC.foot.sole_below_ankle])
    worst = 0.0
    for step in range(600):
        gait.apply(model, data)
        mujoco.mj_step(model, data)
        mujoco.mj_kinematics(model, data)  # positions of the state after the step
        rot = _quat_mat(data.qpos[3:7])
        legs = LEGS.feet(data.qpos[ix.qpos])
        for leg, body in enumerate(ix.foot_bodies):
            truth = data.xpos[body] + data.xmat[body].reshape(3, 3) @ sole
            worst = max(worst, float(np.abs(data.qpos[:3] + rot @ legs.pos[leg] - truth).max()))
    assert worst < 1e-9


def test_foot_velocity_is_the_jacobian_times_qdot() -> None:
    rng = np.random.default_rng(1)
    q = np.array(DESC.nominal_pose) + rng.uniform(-0.1, 0.1, 10) * np.array([1, 1, 0.5, 1, 1] * 2)
    qd = rng.normal(0, 1, 10)
    h = 1e-6
    fd = (LEGS.feet(q + h * qd).pos - LEGS.feet(q - h * qd).pos) / (2 * h)
    np.testing.assert_allclose(LEGS.feet(q, qd).vel, fd, atol=1e-6)


def test_foot_forces_invert_the_holding_torques() -> None:
    q = np.array(DESC.nominal_pose)
    legs = LEGS.feet(q)
    force = np.array([[5.0, -3.0, 70.0], [-2.0, 4.0, 85.0]])
    tau = np.concatenate([-(legs.jac[i].T @ force[i]) for i in range(2)])
    np.testing.assert_allclose(LEGS.foot_forces(legs, tau), force, atol=1e-9)


def test_standing_robot_forces_carry_the_weight_above_the_slides() -> None:
    model = build_model(DESC)
    data = mujoco.MjData(model)
    ix = index(model, DESC)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    for _ in range(1000):
        data.ctrl[ix.actuator] = DESC.nominal_pose
        mujoco.mj_step(model, data)
    legs = LEGS.feet(data.qpos[ix.qpos])
    fz = (_quat_mat(data.qpos[3:7]) @ LEGS.foot_forces(legs, data.actuator_force[ix.actuator]).T)[2]
    m = DESC.inertials()
    above = DESC.total_mass() - 2 * (m["leg_rod"].mass + m["foot_pitch_link"].mass + m["foot"].mass)
    assert fz.sum() == pytest.approx(above * 9.81, rel=0.05)
    assert fz[0] == pytest.approx(fz[1], rel=0.1)


@pytest.mark.parametrize("q, qd", [(np.zeros(9), None), (np.zeros(10), np.zeros(11))])
def test_wrong_shapes_raise(q: np.ndarray, qd: np.ndarray | None) -> None:
    with pytest.raises(ValueError, match="shape"):
        LEGS.feet(q, qd)
    with pytest.raises(ValueError, match="tau"):
        LEGS.foot_forces(LEGS.feet(np.zeros(10)), np.zeros(3))

"""Batched replay: per-simulation parameters equal a model compiled with them; parameter names are checked."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from slider_stack.robot import description as D
from slider_stack.sysid.excitation import ExcitationConfig, generate
from slider_stack.sysid.overlay import write_overlay
from slider_stack.sysid.rollout import Replay, hung_model, nominal_values, parse_params

PARAMS = ["right_hip_pitch.kp", "right_hip_pitch.kd", "right_hip_pitch.damping", "hip_roll.armature",
          "right_hip_pitch.frictionloss", "leg_rod.mass"]


def test_batch_parameters_equal_compiled_overlay_model(desc: D.RobotDescription, tmp_path: Path) -> None:
    _, cq, cqd = generate(desc, ExcitationConfig(joints=("right_hip_pitch",), chirp_s=1.5, n_steps=1))
    ps = parse_params(PARAMS, desc)
    values = nominal_values(ps) * np.array([1.3, 0.7, 1.5, 1.4, 2.0, 1.25])
    q0 = np.array(desc.nominal_pose)
    batch = Replay(desc, ps, 0.01, cq, cqd, q0, np.zeros(10), nsim=3, nthread=1)
    q = batch.simulate(np.vstack([nominal_values(ps), values, nominal_values(ps)]))
    np.testing.assert_array_equal(q[0], q[2])  # a simulation's values do not leak into another's
    fitted = D.load(overlay=write_overlay(tmp_path / "o.toml", desc, ps, values))
    ref = Replay(fitted, (), 0.01, cq, cqd, q0, np.zeros(10), nsim=1).simulate(np.zeros((1, 0)))[0]
    assert np.abs(q[1] - ref).max() < 1e-6  # only float rounding of the written inertia differs
    assert np.abs(q[1] - q[0]).max() > 1e-2  # and the parameters matter


def test_hung_model_is_fixed_and_unclamped(desc: D.RobotDescription) -> None:
    m = hung_model(desc)
    assert m.nq == 10 and m.nv == 10 and not m.actuator_ctrllimited.any() and m.nkey == 0


def test_velocity_target_acts_as_mit_kd(desc: D.RobotDescription) -> None:
    n = 60
    cq = np.tile(np.array(desc.nominal_pose), (n, 1))
    cqd = np.zeros((n, 10))
    cqd[:, 1] = 1.0  # a velocity target alone pushes the joint along: kd (v_des - v)
    ps = parse_params("right_hip_pitch.kd", desc)
    r = Replay(desc, ps, 0.01, cq, cqd, cq[0], np.zeros(10), nsim=2, nthread=1)
    q = r.simulate(np.array([[5.0], [0.5]]))
    assert q[0, -1, 1] - q[0, 0, 1] > 0.05 and q[0, -1, 1] > q[1, -1, 1]


def test_group_ties_both_sides(desc: D.RobotDescription) -> None:
    (p,) = parse_params("hip_pitch.kp", desc)
    assert p.joints == ("right_hip_pitch", "left_hip_pitch") and p.nominal == pytest.approx(50.0)


@pytest.mark.parametrize("spec,msg", [
    ("right_hip_pich.kp", "unknown joint 'right_hip_pich'"),
    ("right_hip_pitch.stiffness", "unknown field 'stiffness'"),
    ("torso.mass", "base is fixed"),
    ("thigh.mass", "unknown body 'thigh'"),
    ("hip_pitch.kp,right_hip_pitch.kp", "set the same joint"),
    ("leg_rod.mass,leg_rod.mass", "named twice"),
    ("", "at least one parameter"),
])
def test_bad_parameter_names(desc: D.RobotDescription, spec: str, msg: str) -> None:
    with pytest.raises(ValueError, match=msg):
        parse_params(spec, desc)


def test_bad_tick(desc: D.RobotDescription) -> None:
    cq = np.tile(np.array(desc.nominal_pose), (20, 1))
    with pytest.raises(ValueError, match="not a whole number of physics steps"):
        Replay(desc, (), 0.0033, cq, np.zeros_like(cq), cq[0], np.zeros(10), nsim=1)

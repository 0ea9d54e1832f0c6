"""Fitting: recovers hidden gains and friction; recordings that cannot be fitted get clear errors."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from slider_stack.robot import description as D
from slider_stack.sysid import estimators as E
from slider_stack.sysid.fit import _check_sensitivity, fit
from slider_stack.sysid.recording import Recording, RecordingError
from slider_stack.sysid.rollout import parse_params

NAMES = "right_hip_pitch.kp,right_hip_pitch.kd,right_hip_pitch.frictionloss"


@pytest.mark.parametrize("method", ["mujoco", "scipy"])
def test_recovers_hidden_parameters(hip_recording: Recording, desc: D.RobotDescription, method: str,
                                    hidden: dict[str, float]) -> None:
    truth = np.array([hidden["kp"], hidden["kd"], hidden["frictionloss"]])
    f = fit(hip_recording, desc, NAMES, method=method, max_rollouts=200, nthread=2)
    err = np.abs(f.values / truth - 1)
    assert err.max() < 0.05, (f.values, err)
    assert f.result.rollouts < 100
    assert np.abs(f.q_fitted - hip_recording.q).mean() < 0.5 * np.abs(f.q_initial - hip_recording.q).mean()
    assert np.all(f.rel_std[:2] < 0.02)  # the gains are well determined by this recording


def test_baseline_improves_within_budget(hip_recording: Recording, desc: D.RobotDescription,
                                        hidden: dict[str, float]) -> None:
    f = fit(hip_recording, desc, "right_hip_pitch.kp", method="random", max_rollouts=25)
    assert f.result.rollouts == 25
    assert abs(f.values[0] - hidden["kp"]) < abs(50.0 - hidden["kp"])


def test_no_excitation_of_a_joint(hip_recording: Recording, desc: D.RobotDescription) -> None:
    with pytest.raises(RecordingError, match=r"no excitation for right_hip_roll.kp.*slider sysid record --joints"):
        fit(hip_recording, desc, "right_hip_pitch.kp,right_hip_roll.kp")


def test_no_excitation_at_all(hip_recording: Recording, desc: D.RobotDescription) -> None:
    still = replace(hip_recording, cmd_q=np.tile(hip_recording.cmd_q[0], (hip_recording.n, 1)),
                    q=np.tile(hip_recording.q[0], (hip_recording.n, 1)), cmd_qd=np.zeros_like(hip_recording.cmd_qd))
    with pytest.raises(RecordingError, match="no excitation for leg_rod.mass"):
        fit(still, desc, "leg_rod.mass")
    with pytest.raises(RecordingError, match="no excitation for right_hip_pitch.kp"):
        fit(still, desc, "right_hip_pitch.kp")


def test_motor_that_did_not_follow(hip_recording: Recording, desc: D.RobotDescription) -> None:
    dead = replace(hip_recording, q=np.tile(hip_recording.q[0], (hip_recording.n, 1)))
    with pytest.raises(RecordingError, match="right_hip_pitch was commanded over .* was the motor enabled"):
        fit(dead, desc, "right_hip_pitch.kp")


def test_kd_and_damping_need_a_velocity_reference(hip_recording: Recording, desc: D.RobotDescription) -> None:
    no_vref = replace(hip_recording, cmd_qd=np.zeros_like(hip_recording.cmd_qd))
    with pytest.raises(RecordingError, match="cannot be told apart"):
        fit(no_vref, desc, "right_hip_pitch.kd,right_hip_pitch.damping")


def test_missing_samples_and_wrong_names_stop_the_fit(hip_recording: Recording, desc: D.RobotDescription) -> None:
    q = hip_recording.q.copy()
    q[10, 1] = np.nan
    with pytest.raises(RecordingError, match="missing samples"):
        fit(replace(hip_recording, q=q), desc, "right_hip_pitch.kp")
    joints = ("right_hip_rol",) + hip_recording.joints[1:]
    with pytest.raises(RecordingError, match="unknown joint"):
        fit(replace(hip_recording, joints=joints, driven=()), desc, "right_hip_pitch.kp")
    with pytest.raises(ValueError, match="unknown method"):
        fit(hip_recording, desc, "right_hip_pitch.kp", method="newton")


def test_parameter_without_effect_is_an_error(desc: D.RobotDescription) -> None:
    ps = parse_params("right_hip_pitch.kp,right_hip_pitch.kd", desc)
    obj = E.Objective(lambda x: np.log(x[:, :1]) * np.ones((1, 5)), batch_size=3)  # ignores the second
    with pytest.raises(RecordingError, match=r"no excitation for \['right_hip_pitch.kd'\]"):
        _check_sensitivity(obj, ps, np.array([50.0, 5.0]), np.array([200.0, 20.0]))

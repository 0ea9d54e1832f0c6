"""Reward terms on hand-built states with known answers (report section 4.3)."""

import numpy as np
import pytest

from slider_stack.sim import reward as R
from slider_stack.sim.config import RewardScales


def inputs(**kw):
    n = 1
    base = dict(
        v_ref=np.zeros((n, 2)), linvel=np.zeros((n, 3)), angvel=np.zeros((n, 3)), rotation=np.tile(np.eye(3), (n, 1, 1)),
        specific_force=np.array([[0.0, 0.0, R.GRAVITY]]), height=np.array([0.69]), joint_force=np.zeros((n, 10)),
        joint_vel=np.zeros((n, 10)), foot_vel=np.zeros((n, 2, 3)), foot_force=np.full((n, 2), 78.0),
    )
    base.update(kw)
    return R.RewardInputs(**base)


C = RewardScales()


def test_standing_robot_with_zero_reference_costs_nothing_and_earns_the_constant():
    s = inputs()
    total, terms = R.reward(s, C)
    assert R.vel(s, C)[0] == 0.0
    assert all(v[0] == pytest.approx(0.0, abs=1e-12) for v in terms.values())
    assert total[0] == pytest.approx(2.0)


def test_velocity_cost_weights_x_five_and_y_two():
    s = inputs(v_ref=np.array([[0.5, 0.2]]), linvel=np.array([[0.3, -0.1, 9.0]]))
    assert R.vel(s, C)[0] == pytest.approx(5.0 * 0.2**2 + 2.0 * 0.3**2)


def test_sliding_loaded_foot_has_slip_cost_and_unloaded_or_still_does_not():
    fv = np.zeros((1, 2, 3))
    fv[0, 0] = (0.3, 0.4, 1.0)  # right foot slides at 0.5 m/s in the plane (z ignored)
    s = inputs(foot_vel=fv, foot_force=np.array([[100.0, 50.0]]))
    assert R.slip(s, C)[0] == pytest.approx(0.5 * 100.0)
    assert R.slip(inputs(foot_vel=fv, foot_force=np.array([[0.0, 50.0]])), C)[0] == 0.0
    total, terms = R.reward(s, C)
    assert terms["slip"][0] == pytest.approx(0.015 * 50.0)
    assert total[0] == pytest.approx(2.0 - 0.75)


def test_power_uses_per_joint_factors_squared():
    f, v = np.zeros((1, 10)), np.zeros((1, 10))
    f[0, 0], v[0, 0] = 10.0, 2.0  # hip roll: P = 20 W, factor 1
    f[0, 2], v[0, 2] = 100.0, 0.5  # slide: P = 50 W, factor 0.1
    s = inputs(joint_force=f, joint_vel=v)
    assert R.power(s, C)[0] == pytest.approx(20.0**2 + 0.1 * 50.0**2)
    assert R.reward(s, C)[1]["power"][0] == pytest.approx(0.5e-5 * 650.0)


def test_orientation_terms_for_a_tilted_and_turned_torso():
    a = 0.3
    pitch = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])  # about y
    s = inputs(rotation=pitch[None])
    assert R.body_up(s, C)[0] == pytest.approx(np.sin(a))
    assert R.body_forward(s, C)[0] == pytest.approx(np.sin(a))  # forward axis dips: f_z = -sin a
    yaw = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    s = inputs(rotation=yaw[None])
    assert R.body_up(s, C)[0] == pytest.approx(0.0)
    assert R.body_forward(s, C)[0] == pytest.approx(np.sin(a))


def test_body_motion_terms():
    s = inputs(angvel=np.array([[1.0, 2.0, 2.0]]), specific_force=np.array([[3.0, 0.0, R.GRAVITY + 4.0]]))
    assert R.body_angular_velocity(s, C)[0] == pytest.approx(3.0)
    assert R.body_acceleration(s, C)[0] == pytest.approx(5.0)  # a = (3, 0, 4) m/s^2
    # free fall: the accelerometer reads zero, the body accelerates at g
    assert R.body_acceleration(inputs(specific_force=np.zeros((1, 3))), C)[0] == pytest.approx(R.GRAVITY)


def test_fall_costs_200_below_0_4_m():
    total, terms = R.reward(inputs(height=np.array([0.39])), C)
    assert terms["fall"][0] == 200.0
    assert total[0] == pytest.approx(2.0 - 200.0)
    assert R.reward(inputs(height=np.array([0.41])), C)[1]["fall"][0] == 0.0


def test_zero_scale_switches_a_term_off_and_jump_height_is_a_gain():
    c = RewardScales(vel=0.0, alive=0.0, height=1.0)
    s = inputs(v_ref=np.array([[1.0, 0.0]]), height=np.array([0.8]))
    total, terms = R.reward(s, c)
    assert terms["vel"][0] == 0.0
    assert terms["height"][0] == pytest.approx(0.64)
    assert total[0] == pytest.approx(0.64)


def test_swing_contact_counts_feet_down_inside_their_clock_windows():
    c = RewardScales(swing_contact=1.0, swing_fraction=0.4)
    down = np.array([[100.0, 100.0]])
    # phase as cycle share: 0.1 right swings, 0.45 neither (double support), 0.6 left swings, 0.95 neither
    for share, want in ((0.1, 1.0), (0.45, 0.0), (0.6, 1.0), (0.95, 0.0)):
        s = inputs(foot_force=down, phase=np.array([2 * np.pi * share]))
        assert R.swing_contact(s, c)[0] == want, share
    np.testing.assert_array_equal(R.swing_windows(2 * np.pi * np.array([0.1, 0.6, 0.45, 1.1]), 0.4),
                                  [[True, False], [False, True], [False, False], [True, False]])
    # the right foot lifted in its window, the left down in its stance: free; a light touch (< 20 N) is no contact
    s = inputs(foot_force=np.array([[0.0, 150.0]]), phase=np.array([0.2 * 2 * np.pi]))
    assert R.swing_contact(s, c)[0] == 0.0
    s = inputs(foot_force=np.array([[15.0, 150.0]]), phase=np.array([0.2 * 2 * np.pi]))
    assert R.swing_contact(s, c)[0] == 0.0
    total, terms = R.reward(inputs(foot_force=down, phase=np.array([0.2 * 2 * np.pi])), c)
    assert terms["swing_contact"][0] == 1.0 and total[0] == pytest.approx(1.0)


def test_stance_air_counts_a_lifted_foot_while_the_other_swings():
    c = RewardScales(stance_air=1.0, swing_fraction=0.4)
    # right foot up, left down: free in the right's swing (0.2), a cost in the left's (0.7: the right must carry),
    # free in the double-support ends (0.45, 0.95)
    for share, want in ((0.2, 0.0), (0.7, 1.0), (0.45, 0.0), (0.95, 0.0)):
        s = inputs(foot_force=np.array([[0.0, 150.0]]), phase=np.array([2 * np.pi * share]))
        assert R.stance_air(s, c)[0] == want, share
    s = inputs(foot_force=np.array([[0.0, 0.0]]), phase=np.array([2 * np.pi * 0.2]))  # a flight in the right's swing
    assert R.stance_air(s, c)[0] == 1.0
    _, terms = R.reward(s, c)
    assert terms["stance_air"][0] == 1.0


def test_swing_contact_is_off_in_the_report_preset_and_its_window_is_checked():
    s = inputs(phase=np.array([0.1]), foot_force=np.array([[0.0, 0.0]]))
    _, terms = R.reward(s, C)
    assert C.swing_contact == 0.0 and terms["swing_contact"][0] == 0.0
    assert C.stance_air == 0.0 and terms["stance_air"][0] == 0.0
    for bad in (0.0, 1.0, -0.2):
        with pytest.raises(ValueError, match="reward.swing_fraction"):
            RewardScales(swing_fraction=bad)

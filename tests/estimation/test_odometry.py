"""The report's leg odometry: the contact switch on a scripted two-step sequence, worked out by hand."""

import numpy as np
import pytest

from slider_stack.estimation.odometry import initial_state, odometry_step

R_IDENT = np.eye(3)
DT = 0.01


def _feet(right: tuple[float, float, float], left: tuple[float, float, float]) -> np.ndarray:
    return np.array([right, left], dtype=float)


def test_two_step_sequence_matches_the_report() -> None:
    # Stance 1: the left foot is lowest -> it is the contact foot, locked at the origin (the report's start).
    s = initial_state()
    s, out = odometry_step(s, _feet((0.10, -0.18, -0.65), (-0.05, 0.18, -0.70)), R_IDENT, DT)
    assert out.contact_foot == 1 and not out.switched
    np.testing.assert_allclose(out.position, [0.05, -0.18, 0.70])  # p_X = p_C - R p_L with p_C = 0
    np.testing.assert_allclose(out.velocity, 0.0)  # no previous pose yet
    # the base moves forward 2 cm over the locked left foot
    s, out = odometry_step(s, _feet((0.08, -0.18, -0.66), (-0.07, 0.18, -0.70)), R_IDENT, DT)
    np.testing.assert_allclose(out.position, [0.07, -0.18, 0.70])
    np.testing.assert_allclose(out.velocity, [2.0, 0.0, 0.0])  # first-order difference, 2 cm / 10 ms
    # Swing right foot goes below the left one (the discrete step lands 5 mm under the floor): switch to right.
    s, out = odometry_step(s, _feet((0.06, -0.18, -0.705), (-0.09, 0.18, -0.70)), R_IDENT, DT)
    assert out.contact_foot == 0 and out.switched and s.switches == 1
    # p_C' = p_C + R (p_R - p_L) = (0.15, -0.36, -0.005), then z reset to the flat floor
    np.testing.assert_allclose(s.contact_point, [0.15, -0.36, 0.0])
    np.testing.assert_allclose(out.position, [0.15 - 0.06, -0.36 + 0.18, 0.705])
    # Stance 2 on the right foot, then the left foot becomes lowest again: switch back.
    s, out = odometry_step(s, _feet((0.00, -0.18, -0.70), (0.12, 0.18, -0.71)), R_IDENT, DT)
    assert out.contact_foot == 1 and out.switched and s.switches == 2
    np.testing.assert_allclose(s.contact_point, [0.15 + 0.12, -0.36 + 0.36, 0.0])
    np.testing.assert_allclose(out.position, [0.27 - 0.12, 0.0 - 0.18, 0.71])


def test_no_switch_while_the_same_foot_stays_lowest() -> None:
    s = initial_state()
    for k in range(5):
        s, out = odometry_step(s, _feet((0.0, -0.18, -0.60 - 0.001 * k), (0.0, 0.18, -0.70)), R_IDENT, DT)
    assert s.switches == 0 and out.contact_foot == 1


def test_rotation_decides_the_lowest_foot() -> None:
    # body rolled 0.2 rad about x: the right foot (y < 0) swings down in the world though both are equal in the body
    c, s_ = np.cos(0.2), np.sin(0.2)
    roll = np.array([[1, 0, 0], [0, c, -s_], [0, s_, c]])
    _, out = odometry_step(initial_state(), _feet((0, -0.18, -0.7), (0, 0.18, -0.7)), roll, DT)
    assert out.contact_foot == 0
    np.testing.assert_allclose(out.position, -roll @ np.array([0, -0.18, -0.7]))


@pytest.mark.parametrize("feet, rot", [
    (np.zeros((3, 3)), R_IDENT),
    (np.zeros((2, 3)), np.eye(2)),
    (np.full((2, 3), np.nan), R_IDENT),
])
def test_bad_inputs_raise(feet: np.ndarray, rot: np.ndarray) -> None:
    with pytest.raises(ValueError):
        odometry_step(initial_state(), feet, rot, DT)

"""The ankle linkage core: exact IK, analytic Jacobian, Newton FK, the report's baseline (linkage coordinates)."""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from slider_stack.kinematics import ankle as A
from slider_stack.bench._report_fk import report_fk, report_fk_scalar
from slider_stack.robot import description as D

LINK = D.default().ankle
SOL = A.solver(LINK)
ROLL = st.floats(-0.45, 0.45)
PITCH = st.floats(-0.23, 0.24)
SETTINGS = settings(max_examples=300, deadline=None)


def _reachable(roll: float, pitch: float, margin: float = 0.0) -> bool:
    lo, hi = LINK.motor_limits
    shrunk = dataclasses.replace(LINK, motor_limits=(lo + margin, hi - margin))
    return bool(A.reachable(shrunk, roll, pitch))


def _rod_length(roll: float, pitch: float, psi: float, y_sign: int, link: D.AnkleLinkage = LINK) -> float:
    """|B - C| (mm) written out from the facts, independently of the solver."""
    cr, sr, cp, sp = math.cos(-roll), math.sin(-roll), math.cos(-pitch), math.sin(-pitch)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    ax, ay, az = link.crank_pivot_mm
    cx, cy, cz = link.rod_foot_mm
    c = rx @ ry @ np.array([cx, y_sign * abs(cy), cz])
    b = np.array([ax, y_sign * abs(ay), az]) + link.crank_mm * np.array([math.cos(psi), 0.0, -math.sin(psi)])
    return float(np.linalg.norm(b - c))


def test_neutral_pose_facts() -> None:
    psi = A.ankle_ik_jacobian(LINK, 0.0, 0.0)[0]
    assert psi == pytest.approx([0.1808, 0.1808], abs=5e-5)
    assert psi[0] == pytest.approx(0.18078, abs=1e-5) and psi[0] == psi[1]
    assert A.neutral_angle(LINK) == pytest.approx(0.18078, abs=1e-5)
    for y_sign in (-1, 1):
        assert _rod_length(0.0, 0.0, psi[0], y_sign) == pytest.approx(LINK.rod_mm, abs=1e-9)
    np.testing.assert_allclose(A.neutral_jacobian(LINK), [[-1.272, 2.403], [1.272, 2.403]], atol=1e-3)


def test_pitch_moves_both_together_roll_oppositely() -> None:
    p0 = np.array(SOL.ik(0.0, 0.0))
    up = np.array(SOL.ik(0.0, 0.1)) - p0
    assert up[0] > 0.1 and up[1] > 0.1 and up[0] == pytest.approx(up[1], rel=1e-12)  # symmetric linkage
    side = np.array(SOL.ik(0.1, 0.0)) - p0
    assert side[0] * side[1] < 0 and min(abs(side)) > 0.05
    jac = A.neutral_jacobian(LINK)
    assert jac[0, 1] * jac[1, 1] > 0 and jac[0, 0] * jac[1, 0] < 0


def test_workspace_extents_match_facts() -> None:
    t = np.linspace(-0.6, 0.6, 12001)
    roll = t[A.reachable(LINK, t, 0.0)]
    pitch = t[A.reachable(LINK, 0.0, t)]
    assert roll.min() == pytest.approx(-0.42, abs=0.01) and roll.max() == pytest.approx(0.42, abs=0.01)
    assert pitch.min() == pytest.approx(-0.22, abs=0.01) and pitch.max() == pytest.approx(0.23, abs=0.01)
    grid = A.workspace_grid(LINK, 101)
    assert len(grid) > 3000 and A.reachable(LINK, grid[:, 0], grid[:, 1]).all()


@SETTINGS
@given(ROLL, PITCH)
def test_ik_closes_the_loop_and_matches_batch(roll: float, pitch: float) -> None:
    assume(_reachable(roll, pitch))
    psi = SOL.ik(roll, pitch)
    batch = A.ankle_ik_jacobian(LINK, roll, pitch)[0]
    assert psi == pytest.approx(batch.tolist(), abs=1e-14)
    assert A.ankle_ik(LINK, roll, pitch, -1) == pytest.approx(psi[0], abs=1e-14)
    for value, y_sign in zip(psi, (-1, 1)):
        assert _rod_length(roll, pitch, value, y_sign) == pytest.approx(LINK.rod_mm, abs=1e-9)
        assert np.isfinite(value)


@SETTINGS
@given(ROLL, PITCH)
def test_fk_of_ik_is_identity(roll: float, pitch: float) -> None:
    assume(_reachable(roll, pitch))
    psi = SOL.ik(roll, pitch)
    assert SOL.fk(*psi) == pytest.approx((roll, pitch), abs=1e-9)  # cold
    assert SOL.fk(*psi, guess=(roll + 0.02, pitch - 0.02)) == pytest.approx((roll, pitch), abs=1e-9)  # warm
    assert A.ankle_fk(LINK, np.array(psi)) == pytest.approx([roll, pitch], abs=1e-9)


def test_fk_of_ik_dense_grid_batch() -> None:
    grid = A.workspace_grid(LINK, 301)
    psi = A.ankle_ik_jacobian(LINK, grid[:, 0], grid[:, 1])[0]
    assert np.max(np.abs(A.ankle_fk(LINK, psi) - grid)) < 1e-9
    assert np.max(np.abs(A.ankle_fk(LINK, psi, guess=grid + 0.01) - grid)) < 1e-9
    psi3 = psi[:600].reshape(20, 30, 2)  # any leading shape
    assert A.ankle_fk(LINK, psi3).shape == (20, 30, 2)


@SETTINGS
@given(ROLL, PITCH)
def test_jacobian_matches_finite_differences(roll: float, pitch: float) -> None:
    assume(_reachable(roll, pitch, margin=0.01))
    eps = 1e-6
    _, _, *jac = SOL.ik_jacobian(roll, pitch)
    fd_r = (np.array(SOL.ik(roll + eps, pitch)) - SOL.ik(roll - eps, pitch)) / (2 * eps)
    fd_p = (np.array(SOL.ik(roll, pitch + eps)) - SOL.ik(roll, pitch - eps)) / (2 * eps)
    fd = np.array([[fd_r[0], fd_p[0]], [fd_r[1], fd_p[1]]])
    np.testing.assert_allclose(np.reshape(jac, (2, 2)), fd, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(A.ankle_ik_jacobian(LINK, roll, pitch)[1], fd, rtol=1e-6, atol=1e-7)


def test_ik_branch_is_continuous_across_the_workspace() -> None:
    t = np.linspace(0.0, 1.0, 20001)
    path = np.stack([0.42 * np.sin(2 * np.pi * 3 * t), 0.2 * np.sin(2 * np.pi * 2 * t + 0.3)], -1)
    ok = A.reachable(LINK, path[:, 0], path[:, 1])
    assert ok.mean() > 0.3
    psi = A.ankle_ik_jacobian(LINK, path[ok, 0], path[ok, 1])[0]
    assert np.all(np.isfinite(psi))
    both = (ok[1:] & ok[:-1])[ok[:-1]][: len(psi) - 1]  # consecutive path samples that are both reachable
    assert np.max(np.abs(np.diff(psi, axis=0))[both]) < 0.01  # no branch jump (a jump would be ~1 rad)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_input_raises(bad: float) -> None:
    with pytest.raises(A.UnreachableAnklePose, match="finite"):
        SOL.ik(bad, 0.0)
    with pytest.raises(A.UnreachableAnklePose, match="finite"):
        A.ankle_ik(LINK, 0.0, np.array([0.0, bad]), 1)
    with pytest.raises(A.UnreachableAnklePose, match="finite"):
        A.ankle_ik_jacobian(LINK, np.array([bad]), 0.0)
    with pytest.raises(A.UnreachableAnklePose, match="finite"):
        SOL.fk(0.2, bad)
    with pytest.raises(A.UnreachableAnklePose, match="finite"):
        A.ankle_fk(LINK, np.array([[0.2, 0.2], [bad, 0.2]]))
    with pytest.raises(A.UnreachableAnklePose, match="finite"):
        SOL.fk(0.2, 0.2, guess=(bad, 0.0))


def test_unreachable_pose_raises() -> None:
    with pytest.raises(A.UnreachableAnklePose, match="reach"):
        SOL.ik(0.9, 0.6)
    with pytest.raises(A.UnreachableAnklePose, match="1 point"):
        A.ankle_ik_jacobian(LINK, np.array([0.0, 0.9]), np.array([0.0, 0.6]))
    assert not A.reachable(LINK, 0.9, 0.6, motor_limits=False)
    assert A.reachable(LINK, 0.5, 0.0, motor_limits=False) and not A.reachable(LINK, 0.5, 0.0)


def test_fk_without_solution_raises() -> None:
    for psi in [(3.0, -2.0), (0.18, 3.0), (-1.5, -1.5), (1.9, 1.9)]:
        with pytest.raises(A.AnkleFKNotConverged):
            SOL.fk(*psi)
        with pytest.raises(A.AnkleFKNotConverged):
            A.ankle_fk(LINK, np.array([[0.18, 0.18], psi]))
    with pytest.raises(ValueError, match=r"\(\.\.\., 2\)"):
        A.ankle_fk(LINK, np.zeros(3))


@SETTINGS
@given(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0))
def test_fk_never_returns_garbage(psi_minus: float, psi_plus: float) -> None:
    """Any crank pair: either a pose whose IK gives those cranks back, or AnkleFKNotConverged."""
    for solve in (
        lambda: SOL.fk(psi_minus, psi_plus),
        lambda: tuple(A.ankle_fk(LINK, np.array([psi_minus, psi_plus]))),
    ):
        try:
            roll, pitch = solve()
        except A.AnkleFKNotConverged:
            continue
        assert SOL.ik(roll, pitch) == pytest.approx((psi_minus, psi_plus), abs=1e-9)


def test_iteration_cap_is_honoured() -> None:
    psi = SOL.ik(0.2, 0.05)
    assert _reachable(0.2, 0.05)
    with pytest.raises(A.AnkleFKNotConverged, match="1 iterations"):
        SOL.fk(*psi, guess=(0.0, 0.0), max_iter=1)
    with pytest.raises(A.AnkleFKNotConverged, match="1 iterations"):
        A.ankle_fk(LINK, np.array(psi), guess=np.zeros(2), max_iter=1)
    # quadratic convergence: from 1e-4 rad away two steps reach the step tolerance; from 0.01 rad, three
    assert SOL.fk(*psi, guess=(0.2001, 0.0499), max_iter=2) == pytest.approx((0.2, 0.05), abs=1e-12)
    assert SOL.fk(*psi, guess=(0.21, 0.04), max_iter=3) == pytest.approx((0.2, 0.05), abs=1e-12)


def test_report_baseline_is_exact_near_neutral_and_drifts_further_out() -> None:
    grid = A.workspace_grid(LINK, 201)
    psi = A.ankle_ik_jacobian(LINK, grid[:, 0], grid[:, 1])[0]
    err = np.max(np.abs(report_fk(LINK, psi) - grid), axis=-1)
    near = np.max(np.abs(grid), axis=-1) <= 0.1
    assert np.max(err[near]) < 2e-8
    assert np.max(err[~near]) > 1e-5  # the reason it is only a baseline
    m = SOL.ik(0.05, -0.04)
    assert report_fk_scalar(LINK, *m) == pytest.approx(report_fk(LINK, np.array(m)).tolist(), abs=1e-12)


def test_another_geometry_from_the_description_works_too() -> None:
    """Nothing is tied to the shipped numbers: a longer crank, shorter rod and offset heel still solve exactly."""
    link = dataclasses.replace(LINK, crank_mm=45.0, rod_mm=190.0, rod_foot_mm=(-100.0, 50.0, 5.0))
    grid = A.workspace_grid(link, 81)
    assert len(grid) > 500
    psi = A.ankle_ik_jacobian(link, grid[:, 0], grid[:, 1])[0]
    assert np.max(np.abs(A.ankle_fk(link, psi) - grid)) < 1e-9
    sol = A.solver(link)
    for (r, p), m in zip(grid[::37], psi[::37]):
        assert sol.fk(*m) == pytest.approx((r, p), abs=1e-9)
        assert _rod_length(r, p, sol.ik(r, p)[1], 1, link) == pytest.approx(190.0, abs=1e-9)


def test_scalar_within_agrees_with_reachable_and_refuses_non_finite_poses() -> None:
    solver = A.solver(LINK)
    grid = np.linspace(-0.45, 0.45, 31)
    roll, pitch = (a.ravel() for a in np.meshgrid(grid, grid))
    batch = A.reachable(LINK, roll, pitch)
    assert 0.1 < batch.mean() < 0.9  # both kinds of pose in the grid
    assert [solver.within(float(r), float(p), LINK.motor_limits) for r, p in zip(roll, pitch)] == batch.tolist()
    narrow = (LINK.motor_limits[0] + 0.1, LINK.motor_limits[1] - 0.1)
    shrunk = dataclasses.replace(LINK, motor_limits=narrow)
    assert [solver.within(float(r), float(p), narrow) for r, p in zip(roll, pitch)] == \
        A.reachable(shrunk, roll, pitch).tolist()
    for bad in (math.nan, math.inf):
        assert not solver.within(bad, 0.0, LINK.motor_limits) and not solver.within(0.0, bad, LINK.motor_limits)

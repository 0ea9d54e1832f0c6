"""The whole-robot motor <-> joint map: orders, slide ratio, ankle linkage, velocities, torques, bad input."""

import tomllib

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from slider_stack.kinematics import ankle as A
from slider_stack.kinematics.transmission import (
    AnkleFKNotConverged,
    NonFiniteState,
    Transmission,
    UnreachableAnklePose,
    WarmMotorToJoint,
)
from slider_stack.robot import description as D
from slider_stack.robot.model import joint_drives

DESC = D.default()
TR = Transmission.from_description(DESC)
J = {n: i for i, n in enumerate(DESC.joint_names)}
M = {n: i for i, n in enumerate(DESC.motor_names)}
SETTINGS = settings(max_examples=150, deadline=None)


def _desc_with(**motor_changes: dict) -> D.RobotDescription:
    """The shipped description with some motors' fields changed (e.g. direction, zero_offset)."""
    with D.default_path().open("rb") as f:
        raw = tomllib.load(f)
    overlay = {"motors": [{"name": n, **c} for n, c in motor_changes.items()]}
    return D.from_dict(D.merge_overlay(raw, overlay))


GRID = A.workspace_grid(DESC.ankle, 121)  # reachable foot poses, linkage coordinates


def _joint_state(u: np.ndarray) -> np.ndarray:
    """A joint vector from u in [0, 1]^10: within the joint limits, each foot somewhere in the reachable workspace."""
    lo, hi = np.array(DESC.joint_lower), np.array(DESC.joint_upper)
    q = lo + u * (hi - lo)
    for f in TR._feet:  # written in linkage coordinates, so the joints get the linkage's signs back
        k = int(u[f.j_roll] * (len(GRID) - 1))
        jitter = (u[f.j_pitch] - 0.5) * 1e-3
        roll, pitch = GRID[k] * (1.0 - abs(jitter))  # shrink toward neutral: stays reachable
        q[f.j_roll], q[f.j_pitch] = f.s_roll * roll, f.s_pitch * pitch
    return q


def _feet_reachable(q: np.ndarray) -> bool:
    for f in TR._feet:
        if not A.reachable(TR.linkage, f.s_roll * q[f.j_roll], f.s_pitch * q[f.j_pitch], motor_limits=True):
            return False
    return True


UNIT10 = hnp.arrays(np.float64, 10, elements=st.floats(0.0, 1.0))
VEC10 = hnp.arrays(np.float64, 10, elements=st.floats(-10.0, 10.0))


def test_orders_come_from_the_description() -> None:
    assert TR.joint_names == DESC.joint_names and TR.motor_names == DESC.motor_names
    assert TR.joint_names[:5] == (
        "right_hip_roll",
        "right_hip_pitch",
        "right_slide",
        "right_foot_roll",
        "right_foot_pitch",
    )
    assert TR.foot_motors("right") == ("right_foot_inner", "right_foot_outer")
    assert TR.foot_motors("left") == ("left_foot_inner", "left_foot_outer")


def test_neutral_pose_gives_the_facts_motor_angles() -> None:
    th = TR.joint_to_motor(np.zeros(10)).pos
    for name in ("right_foot_inner", "right_foot_outer", "left_foot_inner", "left_foot_outer"):
        assert th[M[name]] == pytest.approx(0.1808, abs=5e-5)
    for name in ("right_roll", "right_pitch", "right_slide", "left_roll", "left_pitch", "left_slide"):
        assert th[M[name]] == pytest.approx(DESC.motor(name).zero_offset, abs=1e-12)


def test_slide_ratio_and_reversed_right_motor() -> None:
    r = DESC.slide_ratio
    th = np.array(TR.joint_to_motor(np.zeros(10)).pos)
    th[M["right_slide"]] += 2.0  # 2 rad past each slide motor's zero offset
    th[M["left_slide"]] += 2.0
    tau = np.zeros(10)
    tau[M["right_slide"]] = tau[M["left_slide"]] = 1.5
    js = TR.motor_to_joint(th, np.where(tau > 0, 3.0, 0.0), tau)
    assert DESC.motor("right_slide").direction == -1 and DESC.motor("left_slide").direction == 1
    assert js.pos[J["right_slide"]] == pytest.approx(-2.0 * r) and js.pos[J["left_slide"]] == pytest.approx(2.0 * r)
    assert js.vel[J["right_slide"]] == pytest.approx(-3.0 * r) and js.vel[J["left_slide"]] == pytest.approx(3.0 * r)
    assert js.tau[J["right_slide"]] == pytest.approx(-1.5 / r) and js.tau[J["left_slide"]] == pytest.approx(1.5 / r)


def test_zero_offsets_and_directions_are_honoured() -> None:
    desc = _desc_with(
        right_slide={"zero_offset": 1.25},
        left_pitch={"direction": -1, "zero_offset": -0.5},
        right_foot_inner={"direction": -1, "zero_offset": 0.3},
        left_foot_outer={"zero_offset": -0.2},
    )
    tr = Transmission.from_description(desc)
    th = tr.joint_to_motor(np.zeros(10)).pos
    psi0 = A.neutral_angle(desc.ankle)
    assert th[M["right_slide"]] == pytest.approx(1.25)
    assert th[M["left_pitch"]] == pytest.approx(-0.5)
    assert th[M["right_foot_inner"]] == pytest.approx(0.3 - psi0)
    assert th[M["left_foot_outer"]] == pytest.approx(-0.2 + psi0)
    q = np.array(DESC.nominal_pose)
    q[J["left_hip_pitch"]] = 0.4
    q[J["right_foot_roll"]], q[J["right_foot_pitch"]] = 0.1, -0.05
    ms = tr.joint_to_motor(q, np.ones(10), np.ones(10))
    assert ms.pos[M["left_pitch"]] == pytest.approx(-0.5 - 0.4) and ms.vel[M["left_pitch"]] == pytest.approx(-1.0)
    back = tr.motor_to_joint(*ms)
    np.testing.assert_allclose(back.pos, q, atol=1e-12)
    np.testing.assert_allclose(back.vel, np.ones(10), atol=1e-12)
    np.testing.assert_allclose(back.tau, np.ones(10), atol=1e-12)


def test_foot_pitch_moves_both_motors_together_roll_oppositely() -> None:
    for side in ("right", "left"):
        base = np.array(TR.foot_ik(side, 0.0, 0.0))
        d_pitch = np.array(TR.foot_ik(side, 0.0, 0.1)) - base
        d_roll = np.array(TR.foot_ik(side, 0.1, 0.0)) - base
        assert d_pitch[0] * d_pitch[1] > 0 and abs(d_pitch[0]) > 0.1
        assert d_roll[0] * d_roll[1] < 0 and min(abs(d_roll)) > 0.05


def test_mirrored_pose_gives_the_same_motor_angles_on_both_feet() -> None:
    q = np.zeros(10)
    q[J["right_foot_roll"]], q[J["right_foot_pitch"]] = 0.12, -0.07
    q[J["left_foot_roll"]], q[J["left_foot_pitch"]] = -0.12, 0.07  # the description's mirror: roll and pitch flip
    th = TR.joint_to_motor(q).pos
    assert th[M["right_foot_inner"]] == pytest.approx(th[M["left_foot_inner"]], abs=1e-14)
    assert th[M["right_foot_outer"]] == pytest.approx(th[M["left_foot_outer"]], abs=1e-14)


def test_ankle_gains_through_the_jacobian_match_the_model() -> None:
    """K_joint = J^T K_motor J at neutral: the same joint stiffness the MuJoCo model is built with."""
    jac = TR.joint_jacobian(np.zeros(10))
    k_joint = jac.T @ np.diag([m.kp for m in DESC.motors]) @ jac
    drives = joint_drives(DESC)
    for name in DESC.joint_names:
        assert k_joint[J[name], J[name]] == pytest.approx(drives[name].kp, rel=1e-9), name


@SETTINGS
@given(UNIT10, VEC10, VEC10)
def test_round_trip_and_power_one_state(u: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> None:
    q = _joint_state(u)
    assume(_feet_reachable(q))
    ms = TR.joint_to_motor(q, qd, tau)
    js = TR.motor_to_joint(*ms)
    np.testing.assert_allclose(js.pos, q, atol=1e-9)
    np.testing.assert_allclose(js.vel, qd, atol=1e-9 * (1 + np.abs(qd).max()))
    np.testing.assert_allclose(js.tau, tau, atol=1e-9 * (1 + np.abs(tau).max()))
    scale = np.abs(ms.tau * ms.vel).sum() + 1e-300
    assert abs(ms.tau @ ms.vel - tau @ qd) <= 1e-9 * scale  # joint -> motor conserves power
    mt = np.asarray(tau) * 0.3 + 0.1
    mv = np.asarray(qd) * 0.7 - 0.2
    back = TR.motor_to_joint(ms.pos, mv, mt)
    assert abs(mt @ mv - back.tau @ back.vel) <= 1e-9 * (np.abs(mt * mv).sum() + 1e-300)  # motor -> joint too


@settings(max_examples=25, deadline=None)
@given(hnp.arrays(np.float64, (64, 10), elements=st.floats(0.0, 1.0)), st.integers(0, 2**31))
def test_batch_matches_one_state_and_round_trips(u: np.ndarray, seed: int) -> None:
    q = np.array([_joint_state(row) for row in u])
    q = q[[_feet_reachable(row) for row in q]]
    assume(len(q) > 0)
    rng = np.random.default_rng(seed)
    qd, tau = rng.normal(size=q.shape), rng.normal(size=q.shape)
    ms = TR.joint_to_motor(q, qd, tau)
    assert ms.pos.shape == q.shape
    for i in range(len(q)):
        one = TR.joint_to_motor(q[i], qd[i], tau[i])
        for a, b in zip(one, ms):
            np.testing.assert_allclose(a, b[i], atol=1e-13)
    js = TR.motor_to_joint(*ms)
    np.testing.assert_allclose(js.pos, q, atol=1e-9)
    np.testing.assert_allclose(js.vel, qd, atol=1e-9)
    np.testing.assert_allclose(js.tau, tau, atol=1e-9)
    np.testing.assert_allclose(np.sum(ms.tau * ms.vel, -1), np.sum(tau * qd, -1), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(TR.motor_torque_to_joint(ms.tau, q), tau, atol=1e-9)
    np.testing.assert_allclose(TR.motor_to_joint(ms.pos, guess=q + 0.01).pos, q, atol=1e-9)


def test_joint_jacobian_matches_finite_differences() -> None:
    q = np.array(DESC.nominal_pose)
    q[J["right_foot_roll"]], q[J["right_foot_pitch"]] = 0.2, 0.05
    q[J["left_foot_roll"]], q[J["left_foot_pitch"]] = -0.1, -0.08
    jac = TR.joint_jacobian(q)
    eps = 1e-6
    fd = np.empty((10, 10))
    for k in range(10):
        dq = np.zeros(10)
        dq[k] = eps
        fd[:, k] = (TR.joint_to_motor(q + dq).pos - TR.joint_to_motor(q - dq).pos) / (2 * eps)
    np.testing.assert_allclose(jac, fd, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(jac @ np.arange(10.0), TR.joint_to_motor(q, np.arange(10.0)).vel, atol=1e-12)
    batch = TR.joint_jacobian(np.stack([q, np.zeros(10)]))
    assert batch.shape == (2, 10, 10)
    np.testing.assert_allclose(batch[0], jac)


def test_warm_stream_matches_cold_and_survives_jumps() -> None:
    warm = WarmMotorToJoint(TR)
    t = np.arange(0, 2.0, 1.0 / DESC.motor_rate_hz)
    q = np.tile(np.array(DESC.nominal_pose), (len(t), 1))
    q[:, J["right_foot_roll"]] = 0.2 * np.sin(2 * np.pi * t)
    q[:, J["right_foot_pitch"]] = 0.1 * np.sin(2 * np.pi * 0.7 * t)
    ms = TR.joint_to_motor(q, np.ones_like(q), np.ones_like(q))
    for i in range(len(t)):
        out = warm(ms.pos[i], ms.vel[i], ms.tau[i])
        np.testing.assert_allclose(out.pos, q[i], atol=1e-9)
        np.testing.assert_allclose(out.tau, 1.0, atol=1e-9)
    # a jump (motors re-enabled elsewhere): the warm start fails or is far; the answer is still exact
    far = TR.joint_to_motor(np.zeros(10)).pos
    np.testing.assert_allclose(warm(far).pos, 0.0, atol=1e-9)
    warm.reset()
    np.testing.assert_allclose(warm(ms.pos[5]).pos, q[5], atol=1e-9)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("field", ["pos", "vel", "tau"])
def test_non_finite_input_never_reaches_a_motor(bad: float, field: str) -> None:
    q = np.zeros(10)
    arrays = {"pos": q.copy(), "vel": np.zeros(10), "tau": np.zeros(10)}
    arrays[field][J["left_foot_pitch"]] = bad
    with pytest.raises(NonFiniteState, match="left_foot_pitch"):
        TR.joint_to_motor(arrays["pos"], arrays["vel"], arrays["tau"])
    with pytest.raises(NonFiniteState, match="left_foot_pitch"):
        TR.joint_to_motor(np.stack([q, arrays["pos"]]), np.stack([q, arrays["vel"]]), np.stack([q, arrays["tau"]]))
    motor = {k: TR.joint_to_motor(q).pos if k == "pos" else np.zeros(10) for k in arrays}
    motor[field][M["right_roll"]] = bad
    with pytest.raises(NonFiniteState, match="right_roll"):
        TR.motor_to_joint(motor["pos"], motor["vel"], motor["tau"])
    with pytest.raises(NonFiniteState, match="right_roll"):
        TR.motor_to_joint(motor["pos"][None], motor["vel"][None], motor["tau"][None])


def test_unreachable_and_out_of_limit_poses_raise() -> None:
    q = np.zeros(10)
    q[J["right_foot_roll"]], q[J["right_foot_pitch"]] = 0.5, 0.3  # the rod cannot close the loop
    for x in (q, np.stack([np.zeros(10), q])):
        with pytest.raises(UnreachableAnklePose, match="right foot.*reach"):
            TR.joint_to_motor(x)
    q[J["right_foot_roll"]], q[J["right_foot_pitch"]] = 0.48, 0.0  # closes, but a crank passes its limit
    for x in (q, np.stack([np.zeros(10), q])):
        with pytest.raises(UnreachableAnklePose, match="motor_limits"):
            TR.joint_to_motor(x)
        assert np.all(np.isfinite(TR.joint_to_motor(x, check_motor_limits=False).pos))


def test_cranks_without_a_foot_pose_raise() -> None:
    th = TR.joint_to_motor(np.zeros(10)).pos
    th[M["left_foot_inner"]], th[M["left_foot_outer"]] = 3.0, -2.0
    with pytest.raises(AnkleFKNotConverged, match="left foot"):
        TR.motor_to_joint(th)
    with pytest.raises(AnkleFKNotConverged, match="left foot"):
        TR.motor_to_joint(np.stack([th, th]))


def test_bad_shapes_raise() -> None:
    with pytest.raises(ValueError, match=r"\(10,\) or \(N, 10\)"):
        TR.joint_to_motor(np.zeros((2, 9)))
    with pytest.raises(ValueError, match="10 numbers"):
        TR.joint_to_motor(np.zeros(9))
    with pytest.raises(ValueError, match="does not match"):
        TR.joint_to_motor(np.zeros((2, 10)), np.zeros((3, 10)))
    with pytest.raises(ValueError, match="side"):
        TR.foot_ik("middle", 0.0, 0.0)
    assert TR.joint_to_motor([0.0] * 10).pos.shape == (10,)  # lists are fine


def test_reachable_and_clip_feet() -> None:
    q = np.zeros((3, 10))
    q[1, J["right_foot_roll"]], q[1, J["right_foot_pitch"]] = 0.5, 0.3  # beyond the reach
    q[2, J["left_foot_roll"]] = 0.48  # closes, a crank beyond its limit
    assert TR.reachable(q).tolist() == [True, False, False]
    assert TR.reachable(q, motor_limits=False).tolist() == [True, False, True]
    clipped = TR.clip_feet(q)
    assert TR.reachable(clipped).all()
    np.testing.assert_array_equal(clipped[0], q[0])  # inside: untouched
    ratio = clipped[1, J["right_foot_roll"]] / q[1, J["right_foot_roll"]]
    assert 0.3 < ratio < 1 and clipped[1, J["right_foot_pitch"]] == pytest.approx(0.3 * ratio)  # along the ray
    assert not TR.reachable(clipped[1] * (1 + 1e-6))  # on the boundary: a hair further out is unreachable
    np.testing.assert_array_equal(np.delete(clipped[2], J["left_foot_roll"]), np.delete(q[2], J["left_foot_roll"]))
    inner = TR.clip_feet(q[1], margin=0.05)
    th = TR.joint_to_motor(inner).pos
    lo, hi = DESC.ankle.motor_limits
    assert np.all(th[[M["right_foot_inner"], M["right_foot_outer"]]] > lo + 0.05 - 1e-9)
    assert np.all(th[[M["right_foot_inner"], M["right_foot_outer"]]] < hi - 0.05 + 1e-9)
    with pytest.raises(ValueError, match="margin"):
        TR.clip_feet(q, margin=-0.1)


def test_clip_feet_of_one_goal_agrees_with_the_batch_search() -> None:
    # one joint vector takes a scalar fast path (both feet inside: returned as is); it must agree with the batch
    rng = np.random.default_rng(3)
    q = np.zeros((400, 10))
    for side in ("right", "left"):
        q[:, J[f"{side}_foot_roll"]] = rng.uniform(-0.35, 0.35, 400)
        q[:, J[f"{side}_foot_pitch"]] = rng.uniform(-0.35, 0.35, 400)
    batch = TR.clip_feet(q)
    single = np.array([TR.clip_feet(row) for row in q])
    inside = TR.reachable(q)
    assert 0.1 < inside.mean() < 0.9  # both kinds of goal are in the sample
    np.testing.assert_array_equal(single[inside], q[inside])
    np.testing.assert_allclose(single, batch, atol=1e-8)  # both within 1e-9 of the ray inside the boundary
    assert TR.reachable(single).all()
    for margin in (0.0, 0.05):  # a goal inside the limits but within the margin is still clipped
        np.testing.assert_allclose(np.array([TR.clip_feet(row, margin) for row in q[:50]]),
                                   TR.clip_feet(q[:50], margin), atol=1e-8)
    nan = np.zeros(10)
    nan[J["right_foot_roll"]] = np.nan
    for goal in (nan, nan[None]):
        with pytest.raises(NonFiniteState):
            TR.clip_feet(goal)

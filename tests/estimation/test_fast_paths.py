"""The estimator's fast step against the filter written out densely (the textbook F, Q, H, R and a general solve).

The fast `kalman.predict` / `kalman.update` do the mean and the measurement rows in scalar arithmetic, decouple a
gated row instead of cutting it out and solve by Cholesky; the leg forces use Cramer's rule. Each must give what
the dense form gives from the same state (1e-12), and over a recorded walk the same contact and slip decisions.
"""

import numpy as np
import pytest

from slider_stack.estimation import estimator as E
from slider_stack.estimation import kalman as K
from slider_stack.estimation.harness import HarnessConfig, run_episode

FEET = np.array([[0.02, -0.18, -0.695], [-0.01, 0.18, -0.695]])


def dense_predict(state, force_world, trust, dt, cfg, rotation=None):
    if dt <= 0:
        return state
    x, f = state.x.copy(), np.eye(K.N_STATE)
    f[0:3, 3:6] = np.eye(3) * dt
    if cfg.estimate_tilt:
        f[12:15, 15:18] = -(np.eye(3) if rotation is None else np.asarray(rotation)) * dt
    if force_world is None:
        a, acc_noise = np.zeros(3), cfg.degraded_accel_noise
    else:
        a, acc_noise = np.asarray(force_world, float) + K.GRAVITY, cfg.accel_noise
        if cfg.estimate_tilt:
            da = -K.skew(np.asarray(force_world, float))
            f[3:6, 12:15], f[0:3, 12:15] = da * dt, 0.5 * da * dt * dt
    x[0:3] += x[3:6] * dt + 0.5 * a * dt * dt + f[0:3, 12:15] @ x[12:15]
    x[3:6] += a * dt + f[3:6, 12:15] @ x[12:15]
    w = np.clip(np.asarray(trust, float), 0.0, 1.0)
    q = np.concatenate([np.full(3, cfg.position_noise**2), np.full(3, acc_noise**2),
                        np.repeat(cfg.foot_stance_noise**2 + (1 - w) * cfg.foot_swing_noise**2, 3),
                        np.full(3, cfg.tilt_noise**2 if cfg.estimate_tilt else 0.0),
                        np.full(3, cfg.gyro_bias_noise**2 if cfg.estimate_tilt else 0.0)]) * dt
    return K.KalmanState(x, f @ state.cov @ f.T + np.diag(q))


def dense_update(state, y, zv, trust, cfg):
    if y is None:
        return state, (False, False)
    w = np.maximum(np.clip(np.asarray(trust, float), 0.0, 1.0) ** cfg.trust_power, cfg.min_trust)
    h, z, var = np.zeros((14, K.N_STATE)), np.zeros(14), np.zeros(14)
    for i in range(2):
        r = 7 * i
        h[r:r + 3, 0:3], h[r:r + 3, 6 + 3 * i:9 + 3 * i], h[r + 3:r + 6, 3:6] = -np.eye(3), np.eye(3), np.eye(3)
        h[r + 6, 8 + 3 * i] = 1.0
        z[r:r + 3] = y[i]
        fvz = cfg.foot_velocity_noise if cfg.foot_velocity_noise_z is None else cfg.foot_velocity_noise_z
        var[r:r + 6] = [cfg.kinematics_noise**2] * 3 + [cfg.foot_velocity_noise**2 / w[i]] * 2 + [fvz**2 / w[i]]
        var[r + 6] = cfg.floor_height_noise**2 / w[i]
        if cfg.estimate_tilt:
            h[r:r + 3, 12:15] = K.skew(y[i])
        if zv is not None:
            z[r + 3:r + 6] = zv[i]
            if cfg.estimate_tilt:
                h[r + 3:r + 6, 12:15] = K.skew(zv[i])
    keep = np.ones(14, bool)
    if zv is None:
        keep[[3, 4, 5, 10, 11, 12]] = False
    if not cfg.flat_floor:
        keep[[6, 13]] = False
    e = z - h @ state.x
    s = h @ state.cov @ h.T + np.diag(var)
    gated = [False, False]
    if zv is not None:
        for i, r in enumerate((3, 10)):
            if np.sum(e[r:r + 3] ** 2 / np.diag(s)[r:r + 3]) > cfg.velocity_gate:
                keep[r:r + 3], gated[i] = False, True
    h, e, s = h[keep], e[keep], s[np.ix_(keep, keep)]
    gain = np.linalg.solve(s, h @ state.cov).T
    cov = state.cov - gain @ h @ state.cov
    return K.KalmanState(state.x + gain @ e, 0.5 * (cov + cov.T)), tuple(gated)


@pytest.mark.parametrize("trial", range(40))
def test_one_step_equals_the_dense_filter(trial: int) -> None:
    rng = np.random.default_rng(trial)
    cfg = K.KalmanConfig(estimate_tilt=trial % 5 != 0, flat_floor=trial % 7 != 0,
                         foot_velocity_noise_z=0.3 if trial % 4 == 0 else None)
    feet = FEET + rng.normal(0, 0.02, (2, 3))
    s0 = K.initialise(feet, cfg)
    a = rng.normal(size=(18, 18)) * 1e-3
    s0 = K.KalmanState(s0.x + rng.normal(0, 0.05, 18), s0.cov + a @ a.T)
    trust = rng.uniform(-0.2, 1.2, 2)
    force = None if trial % 11 == 0 else rng.normal([0, 0, 9.81], 2.0)
    rot = None if trial % 3 == 0 else np.linalg.qr(rng.normal(size=(3, 3)))[0]
    fast, dense = K.predict(s0, force, trust, 0.01, cfg, rot), dense_predict(s0, force, trust, 0.01, cfg, rot)
    np.testing.assert_allclose(fast.x, dense.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast.cov, dense.cov, rtol=0, atol=1e-12)
    vel = None if trial % 13 == 0 else rng.normal(0, 0.3 if trial % 2 else 0.02, (2, 3))  # odd trials slip
    fast_u = K.update(dense, feet, vel, trust, cfg)
    dense_u, gated = dense_update(dense, feet, vel, trust, cfg)
    np.testing.assert_allclose(fast_u.x, dense_u.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast_u.cov, dense_u.cov, rtol=0, atol=1e-12)
    assert fast_u.gated == gated


def test_the_slip_gate_is_exercised_both_ways() -> None:
    cfg, s = K.KalmanConfig(), K.initialise(FEET, K.KalmanConfig())
    assert K.update(s, FEET, np.zeros((2, 3)), np.ones(2), cfg).gated == (False, False)
    assert K.update(s, FEET, np.array([[0.0, 0, 0], [1.5, 0, 0]]), np.ones(2), cfg).gated == (False, True)


def test_foot_forces_equal_the_general_solve() -> None:
    legs = E.LegKinematics()
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = np.array(legs.desc.nominal_pose) + rng.normal(0, 0.05, 10)
        ls, tau = legs.feet(q, rng.normal(0, 0.5, 10)), rng.normal(0, 20, 10)
        jac = ls.jac
        ref = np.linalg.solve(jac @ jac.transpose(0, 2, 1), -(jac @ tau.reshape(2, 5, 1)))[..., 0]
        np.testing.assert_allclose(legs.foot_forces(ls, tau), ref, rtol=0, atol=1e-10)


def test_a_recorded_walk_makes_the_same_decisions(monkeypatch: pytest.MonkeyPatch) -> None:
    ep = run_episode(4, HarnessConfig(duration=3.5))  # the gate first fires after 2.2 s

    def replay() -> list[tuple]:
        est, out = E.KalmanEstimator(), []
        for t, joints, imu, prior in ep.inputs:
            e = est.step(t, joints, imu, prior)
            out.append((e, est.state.gated if est.state is not None else (False, False)))
        return out

    fast = replay()
    gates: list[tuple[bool, bool]] = []

    def update(state, y, zv, trust, cfg):
        new, gated = dense_update(state, y, zv, trust, cfg)
        gates.append(gated)
        return K.KalmanState(new.x, new.cov, gated)

    monkeypatch.setattr(K, "predict", dense_predict)
    monkeypatch.setattr(K, "update", update)
    dense = replay()
    assert len(fast) == len(dense) == len(ep.inputs)
    assert sum(g[0] or g[1] for _, g in fast) > 0  # the walk exercises the slip gate
    for (a, ga), (b, gb) in zip(fast, dense):
        assert ga == gb and (a.contact == b.contact).all() and a.health == b.health
        np.testing.assert_allclose(a.position, b.position, rtol=0, atol=1e-9)
        np.testing.assert_allclose(a.velocity_world, b.velocity_world, rtol=0, atol=1e-9)
        np.testing.assert_allclose(a.quat, b.quat, rtol=0, atol=1e-9)


def test_the_solve_without_scipy_equals_lapacks(monkeypatch) -> None:
    """The robot's base install has no SciPy: the Kalman gain's solve falls back to numpy and agrees to round-off."""
    rng = np.random.default_rng(3)
    a = rng.normal(size=(14, 14))
    s = a @ a.T + 14 * np.eye(14)
    b = rng.normal(size=(14, 18))
    with_lapack = K._solve_spd(s.copy(), b)  # LAPACK overwrites S
    monkeypatch.setattr(K, "_dposv", None)
    np.testing.assert_allclose(K._solve_spd(s, b), with_lapack, rtol=0, atol=1e-12)


def test_an_indefinite_innovation_falls_back_to_lu(monkeypatch) -> None:
    """S not positive definite (LAPACK's Cholesky fails and has overwritten it): the update solves S rebuilt."""
    if K._dposv is not None:  # with SciPy: the Cholesky reports the failure (without it numpy's LU is the path)
        assert K._solve_spd(np.diag([1.0, -2.0, 3.0]), np.arange(6.0).reshape(3, 2)) is None
    results = []

    def spy(s, b):
        results.append(solve(s, b))
        return results[-1]

    solve = K._solve_spd
    monkeypatch.setattr(K, "_solve_spd", spy)
    cfg = K.KalmanConfig()
    state = K.initialise(FEET, cfg)
    cov = state.cov.copy()
    cov[0, 0] = -1.0  # an indefinite covariance makes S indefinite
    bad = K.KalmanState(state.x, cov)
    fast = K.update(bad, FEET, np.zeros((2, 3)), np.ones(2), cfg)
    dense, _ = dense_update(bad, FEET, np.zeros((2, 3)), np.ones(2), cfg)
    assert len(results) == 1 and (results[0] is None) == (K._dposv is not None)
    np.testing.assert_allclose(fast.x, dense.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fast.cov, dense.cov, rtol=0, atol=1e-9)

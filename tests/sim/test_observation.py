"""The observation builder: layout, history, clock; single robot and batch give the same numbers."""

import numpy as np
import pytest

from slider_stack.sim import observation as O


def frame_args(n=None, seed=0):
    rng = np.random.default_rng(seed)
    lead = () if n is None else (n,)
    q = rng.normal(size=lead + (4,))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return (q, rng.normal(size=lead + (3,)), rng.normal(size=lead + (3,)), rng.uniform(0.5, 0.8, lead),
            rng.normal(size=lead + (10,)), rng.normal(size=lead + (10,)), np.linspace(-0.1, 0.1, 10))


def test_frame_layout_and_quaternion_sign():
    q, g, v, h, jp, jv, nom = frame_args()
    f = O.state_frame(-np.abs(q), g, v, h, jp, jv, nom)
    assert f.shape == (O.FRAME_SIZE,)
    assert f[0] >= 0 and np.allclose(f[:4], np.abs(q))
    assert np.allclose(f[4:7], g) and np.allclose(f[7:10], v) and f[10] == pytest.approx(h)
    assert np.allclose(f[11:21], jp - nom) and np.allclose(f[21:31], jv)


def test_batch_equals_single_robot():
    args = frame_args(5)
    fb = O.state_frame(*args)
    for i in range(5):
        single = O.state_frame(*(a[i] if a.ndim and a.shape[0] == 5 else a for a in args))
        assert np.array_equal(fb[i], single)


def test_history_pushes_newest_first_and_observation_size():
    f0, f1 = np.zeros(O.FRAME_SIZE), np.ones(O.FRAME_SIZE)
    h = O.push_history(O.initial_history(f0, 3), f1)
    assert np.array_equal(h[0], f1) and np.array_equal(h[1], f0) and np.array_equal(h[2], f0)
    obs = O.observation(h, np.array([0.5, -0.1]), 0.2, 0.8)
    assert obs.shape == (O.observation_size(3),) == (97,)
    assert np.allclose(obs[-4:], [0.5, -0.1, np.cos(np.pi / 2), np.sin(np.pi / 2)])


def test_clock_is_periodic_in_the_gait_period():
    assert np.allclose(O.gait_clock(0.1, 0.8), O.gait_clock(0.9, 0.8))

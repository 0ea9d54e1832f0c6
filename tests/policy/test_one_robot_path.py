"""PolicyCore's one-robot path (enabled and fresh not given) gives the batch path's targets and state, bit for bit."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from slider_stack.learn.runtime import OnnxPolicy
from slider_stack.policy.core import ACTED, NONFINITE, PolicyCore, PolicyInputs

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def core():
    walk = OnnxPolicy(ROOT / "policies/walk.onnx")
    return PolicyCore(walk.spec, walk, 0.75)


def _inputs(rng, stamp, stamp_per_s, gate):
    q = rng.normal(size=(1, 4))
    return PolicyInputs(quat=q / np.linalg.norm(q), gyro=rng.normal(size=(1, 3)), linvel=rng.normal(size=(1, 3)) * .3,
                        height=np.array([0.6 + 0.01 * rng.normal()]), joint_pos=rng.normal(size=(1, 10)) * 0.2,
                        joint_vel=rng.normal(size=(1, 10)), v_ref=np.array([[0.5, 0.1]]), stamp=np.array([stamp]),
                        stamp_per_s=stamp_per_s, **gate)


@pytest.mark.parametrize("stamps,per_s", [(np.arange(30, dtype=np.int64) * 20_000_000 + 7 * 10**9, 1e9),
                                          (np.arange(30) * 0.02 + 100.0, 1.0)])
def test_one_robot_path_equals_the_batch_path(core, stamps, per_s):
    fast, slow = core.initial_state(1), core.initial_state(1)
    seen = set()
    for k, stamp in enumerate(stamps):
        inp = _inputs(np.random.default_rng(k), stamp, per_s, {})
        if k == 12:  # a non-finite state: nothing sent, the walk restarts on the next step
            inp = PolicyInputs(**{**inp.__dict__, "gyro": np.array([[np.nan, 0.0, 0.0]])})
        t_fast, fast = core.step(inp, fast)
        t_slow, slow = core.step(PolicyInputs(**{**inp.__dict__, "enabled": np.array([True])}), slow)
        np.testing.assert_array_equal(t_fast, t_slow)
        for name in ("hist", "t0", "started", "status"):
            a, b = getattr(fast, name), getattr(slow, name)
            assert a.dtype == b.dtype and a.shape == b.shape, name
            np.testing.assert_array_equal(a, b, err_msg=name)
        seen.add(int(fast.status[0]))
    assert seen == {ACTED, NONFINITE}


def test_the_bound_one_row_call_equals_session_run(core):
    onnx = core.policy
    rng = np.random.default_rng(3)
    for _ in range(50):
        obs = rng.normal(size=(1, onnx.obs_size)) * 3
        ref = onnx.session.run(["action"], {"obs": obs.astype(np.float32)})[0]
        np.testing.assert_array_equal(onnx(obs), ref)
        np.testing.assert_array_equal(onnx(obs[0]), ref[0])
    batch = rng.normal(size=(3, onnx.obs_size))
    np.testing.assert_array_equal(onnx(batch), onnx.session.run(["action"], {"obs": batch.astype(np.float32)})[0])
    with pytest.raises(ValueError, match="observation must have"):
        onnx(np.zeros((1, onnx.obs_size + 1)))

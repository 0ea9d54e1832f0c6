"""PolicyCore: the numbers of the code it replaced (recorded by data/record_pre_change.py), gating, batching."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from slider_stack.learn.runtime import OnnxPolicy
from slider_stack.policy.core import ACTED, DISABLED, NONFINITE, STALE, PolicyCore, PolicyInputs

ROOT = Path(__file__).resolve().parents[2]
REC = np.load(Path(__file__).parent / "data" / "recorded_step.npz")


@pytest.fixture(scope="module")
def walk():
    return OnnxPolicy(ROOT / "policies/walk.onnx")


def inputs(k: int, stamp, stamp_per_s: float, n: int = 1, **kw) -> PolicyInputs:
    rep = lambda a: np.repeat(np.asarray(a)[None], n, 0)  # noqa: E731
    return PolicyInputs(quat=rep(REC["quat"][k]), gyro=rep(REC["gyro"][k]), linvel=rep(REC["linvel"][k]),
                        height=np.full(n, REC["height"][k]), joint_pos=rep(REC["joint_pos"][k]),
                        joint_vel=rep(REC["joint_vel"][k]), v_ref=rep(REC["v_ref"]), stamp=np.full(n, stamp),
                        stamp_per_s=stamp_per_s, **kw)


def test_the_policy_node_numbers_are_kept(walk):
    """ns stamps and action_scale 0.75, as the policy node ran before PolicyCore: bit for bit."""
    core = PolicyCore(walk.spec, walk, 0.75)
    state = core.initial_state(1)
    for k, stamp in enumerate(REC["stamps_ns"]):
        targets, state = core.step(inputs(k, stamp, 1e9), state)
        assert state.status[0] == ACTED
        np.testing.assert_array_equal(targets[0], REC["node_targets"][k])
    assert state.t0.dtype == np.int64 and state.t0[0] == REC["stamps_ns"][0]


def test_the_lockstep_numbers_are_kept(walk):
    core = PolicyCore(walk.spec, walk, 1.0)
    state = core.initial_state(1)
    t = REC["lockstep_t_s"]
    for k in range(len(t)):
        targets, state = core.step(inputs(k, t[k] - t[0], 1.0), state)
        np.testing.assert_array_equal(targets[0], REC["lockstep_targets"][k])


def test_the_env_decode_numbers_are_kept(walk):
    core = PolicyCore(walk.spec)  # the env's: no session
    got = core.decode(REC["env_actions"], (REC["env_offset"], REC["env_noise"]))
    np.testing.assert_array_equal(got, REC["env_targets"])
    with pytest.raises(RuntimeError, match="needs a policy"):
        core.step(inputs(0, 0, 1.0), core.initial_state(1))


def test_a_batch_steps_each_robot_as_alone_and_gates_per_robot(walk):
    core = PolicyCore(walk.spec, walk, 0.75)
    state = core.initial_state(4)
    stamps = REC["stamps_ns"]
    targets, state = core.step(inputs(0, stamps[0], 1e9, n=4), state)
    np.testing.assert_allclose(targets, np.repeat(REC["node_targets"][:1], 4, 0), rtol=0, atol=1e-6)
    # robot 1 disabled (walk restarts), robot 2 stale (walk kept), robot 3 fine
    gate = dict(enabled=np.array([True, False, True, True]), fresh=np.array([True, True, False, True]))
    targets, state = core.step(inputs(1, stamps[1], 1e9, n=4, **gate), state)
    assert list(state.status) == [ACTED, DISABLED, STALE, ACTED]
    assert np.isnan(targets[1:3]).all() and list(state.started) == [True, False, True, True]
    np.testing.assert_allclose(targets[[0, 3]], REC["node_targets"][[1, 1]], rtol=0, atol=1e-6)
    targets, state = core.step(inputs(2, stamps[2], 1e9, n=4), state)
    np.testing.assert_allclose(targets[[0, 3]], REC["node_targets"][[2, 2]], rtol=0, atol=1e-6)
    assert state.t0[1] == stamps[2]  # robot 1's walk started again here: its clock from 0
    assert not np.allclose(targets[1], REC["node_targets"][2])


def test_a_nonfinite_observation_sends_nothing_and_restarts(walk):
    core = PolicyCore(walk.spec, walk)
    state = core.initial_state(1)
    _, state = core.step(inputs(0, 0.0, 1.0), state)
    bad = inputs(1, 0.02, 1.0)
    bad.joint_vel[0, 3] = np.nan
    targets, state = core.step(bad, state)
    assert np.isnan(targets).all() and state.status[0] == NONFINITE and not state.started[0]


def test_the_policy_package_imports_no_torch_and_no_simulator():
    code = ("import sys, slider_stack.policy.spec, slider_stack.policy.core, slider_stack.learn.runtime\n"
            "from slider_stack.policy.spec import controller_gains\n"
            "from slider_stack.robot.description import default\n"
            "controller_gains(default())\n"
            "bad = [m for m in ('torch', 'mujoco', 'stable_baselines3', 'onnx') if m in sys.modules]\n"
            "print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stdout + r.stderr

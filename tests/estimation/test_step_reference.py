"""The Kalman estimator's whole step (inputs' checks, IMU window, legs, filter, tilt reset, outputs) equals a
recording made with the step before its speed work (issue 20), within 1e-9, with the same decisions.

``data/kalman_step_reference.npz`` holds the outputs of ``record()`` run on the code before a speed change (the
harness's seed-4 walk, 3.5 s: the slip gate fires; each tick offers the previous and the current IMU sample, so
the IMU window averages two). A change meant to move the numbers re-records it on the code before that change:
``python -c "import sys, numpy as np; sys.path.insert(0, 'tests/estimation'); from test_step_reference import
record; np.savez_compressed('tests/estimation/data/kalman_step_reference.npz', **record())"``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from slider_stack.estimation.estimator import EstimatorConfig, KalmanEstimator
from slider_stack.estimation.harness import HarnessConfig, run_episode
from slider_stack.estimation.kalman import KalmanConfig

DATA = Path(__file__).parent / "data" / "kalman_step_reference.npz"
# the filter's noises when the recording was made (the step's code is under test, not its tuning)
RECORDED = EstimatorConfig(kalman=KalmanConfig(accel_noise=0.1, foot_velocity_noise=0.05, foot_velocity_noise_z=None))


def record() -> dict[str, np.ndarray]:
    """Every tick's outputs: position, quat, world and body velocity, trust (n, 15); contact, gate (n, 4) and
    health status (n,) as codes."""
    ep = run_episode(4, HarnessConfig(duration=3.5))
    est, rows, flags, status = KalmanEstimator(config=RECORDED), [], [], []
    codes = {"init": 0, "ok": 1, "degraded": 2, "lost": 3}
    last = None
    for t, joints, imu, prior in ep.inputs:
        if last is not None and last is not imu:
            est.imu(last)
        if imu is not None:
            est.imu(imu)
        last = imu
        e = est.step(t, joints, imu, prior)
        rows.append(np.concatenate([e.position, e.quat, e.velocity_world, e.velocity_body, e.contact_trust]))
        gated = est.state.gated if est.state is not None else (False, False)
        flags.append([*e.contact, *gated])
        status.append(codes[e.health.status])
    return {"values": np.array(rows), "flags": np.array(flags, bool), "status": np.array(status)}


@pytest.fixture(scope="module")
def now() -> dict[str, np.ndarray]:
    return record()


def test_the_step_equals_the_recording(now: dict[str, np.ndarray]) -> None:
    ref = np.load(DATA)
    assert now["values"].shape == ref["values"].shape
    np.testing.assert_array_equal(now["status"], ref["status"])
    np.testing.assert_array_equal(now["flags"], ref["flags"])  # contact and slip-gate decisions
    ok = np.isfinite(ref["values"])
    assert np.array_equal(np.isfinite(now["values"]), ok)
    assert np.max(np.abs(now["values"][ok] - ref["values"][ok])) <= 1e-9


def test_the_recording_exercises_the_gate_and_both_contacts(now: dict[str, np.ndarray]) -> None:
    flags = now["flags"]
    assert flags[:, 2:].any()  # a foot's zero-velocity gated out (slip) somewhere
    assert flags[:, 0].any() and flags[:, 1].any() and (flags[:, 0] != flags[:, 1]).any()  # single support too

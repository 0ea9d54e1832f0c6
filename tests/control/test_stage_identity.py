"""The loop's outputs over a recorded stretch of lockstep ticks stay equal (1e-12) through every speed change.

``data/stage_recording.npz`` was recorded by ``control.stages.record(150)`` with the loop's code before its
per-stage cost was cut (the lockstep rig: emulated motors, Pico lines, the injected clock): every tick's joint state
(FK), the policy's targets and the command written after the update (IK, safety core).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from slider_stack.control import stages as G

DATA = Path(__file__).parent / "data" / "stage_recording.npz"
POLICY = Path(__file__).resolve().parents[2] / "policies" / "walk.onnx"


@pytest.fixture(scope="module")
def now():
    return G.record(150, str(POLICY))


@pytest.mark.parametrize("what", ["joints", "targets", "command"])
def test_outputs_equal_the_recording(now, what):
    ref = np.load(DATA)[what]
    got = getattr(now, what)
    assert got.shape == ref.shape
    assert np.array_equal(np.isnan(got), np.isnan(ref)), f"{what}: ticks with/without output differ"
    assert np.nanmax(np.abs(got - ref)) <= 1e-12, what


def test_the_recording_covers_hold_ramp_and_policy_ticks(now):
    assert now.counts["policy_steps"] == 60 and now.counts["internal_errors"] == 0
    assert np.isfinite(now.targets).all(1).sum() == 60  # every 2nd tick from 0.3 s on
    assert set(now.stage_ns) >= set(G.TIMED) and len(now.stage_ns["write_can"]) == 150 + 60

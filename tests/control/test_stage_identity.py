"""The loop's outputs over a recorded stretch of lockstep ticks stay equal (1e-12) through every speed change.

``data/stage_recording.npz`` was recorded by ``control.stages.record(150)`` with the loop's code before its
per-stage cost was cut (the lockstep rig: emulated motors, Pico lines, the injected clock): every tick's joint state
(FK), the policy's targets and the command written after the update (IK, safety core). The estimator's output feeds
the policy, so a change that is meant to move the numbers (the estimator's, the policy's) re-records it, on the
code before that change: ``python -c "from slider_stack.control import stages as G; import numpy as np;
r = G.record(150); np.savez_compressed('tests/control/data/stage_recording.npz', joints=r.joints,
targets=r.targets, command=r.command)"``.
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


def _args(**kw):
    import argparse

    return argparse.Namespace(**{"ticks": 20, "policy": str(POLICY), "baseline": None, "rounds": 1, **kw})


def test_bench_stages_only_reports_every_stage_and_the_yardstick():
    from slider_stack.bench import loop as B

    out = B.stages_only(_args())
    assert out["mode"] == "stages_only" and out["python_loop_ns_per_iter"] > 0
    for s in G.TIMED:
        st = out["stages_us"][s]
        assert st["n"] > 0 and 0 < st["min"] <= st["p50"] <= st["p99"], s
        assert st["p50_us_on_slow_host"] == pytest.approx(st["p50"] * G.SLOW_HOST_FACTOR, abs=0.5)
    with pytest.raises(SystemExit, match="ticks"):
        B.stages_only(_args(ticks=3))


@pytest.mark.slow
def test_bench_stages_only_against_a_baseline_revision_gives_ratios():
    from slider_stack.bench import loop as B

    out = B.stages_only(_args(baseline="HEAD"))
    for s in (*G.TIMED, "pre_write_policy_tick"):
        assert out["stages_us"][s]["ratio_p50"] > 0, s

"""The evaluation harness on the simulated robot: the scripted gait walks, a standing robot stays put."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from slider_stack.estimation import harness


@pytest.fixture(scope="module")
def walk() -> harness.Episode:
    return harness.run_episode(1)


@pytest.fixture(scope="module")
def stand() -> harness.Episode:
    return harness.run_episode(0, harness.HarnessConfig(duration=12.0), controller=harness.standing)


def test_scripted_gait_walks_forward_with_alternating_contacts(walk: harness.Episode) -> None:
    assert not walk.fell
    assert walk.truth_pos[-1, 0] - walk.truth_pos[0, 0] > 0.8  # metres in 10 s
    lifted = walk.truth_feet[:, :, 2] > 0.008  # sole centre clear of the floor
    for leg in range(2):
        lifts = np.count_nonzero(np.diff(lifted[:, leg].astype(int)) == 1)
        assert lifts >= 10, f"leg {leg} lifted {lifts} times"
    # the lower sole never leaves the floor by more than a centimetre (a stance foot rocks on its edge)
    assert walk.truth_feet[:, :, 2].min(axis=1).max() < 0.01
    assert walk.support_force < 20.0  # the soft torso support only steadies (weight 155 N)


def test_kalman_beats_the_report_on_a_walk(walk: harness.Episode) -> None:
    kf = harness.episode_metrics(walk, "kf")
    report = harness.episode_metrics(walk, "report")
    assert kf["drift_pct"] < 4.0 and kf["drift_pct"] < report["drift_pct"]
    assert kf["vel_rmse_mps"] < 0.06 and kf["vel_rmse_mps"] < 0.5 * report["vel_rmse_mps"]
    assert kf["height_rmse_m"] < 0.01


@pytest.mark.parametrize("name", ["kf"])
def test_standing_robot_stays_put(stand: harness.Episode, name: str) -> None:
    # the robot settles on its joint PD and the IMU's filter converges in the first second: judge 2 s .. 12 s
    k0 = int(np.searchsorted(stand.t, 2.0))
    est = stand.position[name][-1] - stand.position[name][k0]
    truth = stand.truth_pos[-1] - stand.truth_pos[k0]
    assert np.linalg.norm((est - truth)[:2]) < 0.01
    assert abs((est - truth)[2]) < 0.01


def test_metrics_arithmetic() -> None:
    n = 3
    t = np.arange(n) * 0.01
    truth = np.array([[0.0, 0.0, 0.7], [0.5, 0.0, 0.7], [1.0, 0.0, 0.7]])
    est = np.array([[2.0, 1.0, 0.7], [2.4, 1.0, 0.7], [2.9, 1.1, 0.8]])  # start offset is not an error
    vel = np.zeros((n, 3))
    ep = harness.Episode(t, truth, vel, {"kf": est}, {"kf": vel + [0.0, 0.0, 0.3]}, {"kf": np.zeros(n)},
                         {"kf": np.ones((n, 2), bool)}, np.ones((n, 2)), np.zeros((n, 2, 3)), np.zeros((n, 4)),
                         {"kf": np.zeros((n, 4))}, 0.0, False, [])
    m = harness.episode_metrics(ep, "kf")
    assert m["distance_m"] == pytest.approx(1.0)
    assert m["drift_pct"] == pytest.approx(100 * np.hypot(0.1, 0.1))
    assert m["vel_rmse_mps"] == pytest.approx(0.3)
    assert m["height_rmse_m"] == pytest.approx(np.sqrt(0.01 / 3))


def test_bench_prints_every_key() -> None:
    r = subprocess.run([sys.executable, "-m", "slider_stack.cli", "bench", "estimator", "--runs", "1",
                        "--duration", "2", "--repeats", "1", "--no-library", "--json"], capture_output=True,
                       text=True, timeout=300, check=False)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    for key in ("report_drift_pct", "kf_drift_pct", "kf_vel_rmse_mps", "report_vel_rmse_mps", "report_step_us",
                "kf_step_us", "machine"):
        assert key in out
    assert out["runs"] == 1 and out["kf_step_us"] > 0


def test_harness_rejects_nonsense() -> None:
    with pytest.raises(ValueError, match="n_runs"):
        harness.evaluate(0)
    with pytest.raises(ValueError, match="duration"):
        harness.HarnessConfig(duration=0.0)


def test_bench_reports_the_library_per_scenario_and_estimator(tmp_path) -> None:
    r = subprocess.run([sys.executable, "-m", "slider_stack.cli", "bench", "estimator", "--runs", "0", "--repeats",
                        "1", "--scenarios", "flat_0.5", "--library-seeds", "7", "--json"], capture_output=True,
                       text=True, timeout=300, check=False, cwd=tmp_path,
                       env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])})
    assert r.returncode == 0, r.stderr
    lib = json.loads(r.stdout.strip().splitlines()[-1])["library"]
    assert lib["walks"] == 1 and lib["falls"] == 0 and lib["seeds"] == [7]
    for kind in ("kf", "report"):
        assert set(lib[kind]["scenarios"]["flat_0.5"]) >= {"drift_pct", "drift_pct_worst", "vel_rmse_mps",
                                                           "height_above_feet_rmse_m"}
    assert lib["kf_step_us"] > 0 and len(lib["policies"]["walk"]) == 64  # the policy file's sha256
    assert (tmp_path / "runs" / "walks").is_dir()  # generated once, cached where it ran
    assert "walk library" in r.stderr  # progress on stderr, stdout's last line stays the JSON

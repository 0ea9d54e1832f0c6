"""Shipping a fine-tuned policy: the lineage's commands and the from-scratch run's time to walk are recorded."""

from __future__ import annotations

import json
from pathlib import Path

from slider_stack.learn import config as C
from slider_stack.learn.runner import config_dict
from slider_stack.learn.ship import ship


def _run(path: Path, seed: int, commands: list[str], time_to_walk: float | None, init: str | None) -> Path:
    path.mkdir(parents=True)
    raw = config_dict(C.load(task="walk"))
    raw["train"]["seed"] = seed
    (path / "config.json").write_text(json.dumps(raw))
    (path / "state.json").write_text(json.dumps({"evals": [], "train_wall_s": 100.0 + seed, "commands": commands,
                                                 "time_to_walk_s": time_to_walk, "walk_steps": 1000 * seed,
                                                 "init": init}))
    return path


def test_ship_records_the_lineage_and_the_from_scratch_time_to_walk(tmp_path):
    from tests.nodes.test_policy import make_policy

    make_policy(tmp_path / "p.onnx")
    root = _run(tmp_path / "scratch", 0, ["slider train --task walk --run-dir scratch"], 1187.0, None)
    tune = _run(tmp_path / "tune", 6, ["slider train --init scratch --run-dir tune"], 353.0, "scratch/x.zip")
    meta = ship(tune, tmp_path / "p.onnx", "walk", "slider train --init scratch --run-dir tune", tmp_path / "out",
                episodes=2, sweep_episodes=0, lineage=(root,))
    assert meta["time_to_walk_s"] == 1187.0 and meta["walk_steps"] == 0  # the from-scratch run's
    assert "fine-tune" in meta["time_to_walk_note"]
    assert [r["run"] for r in meta["lineage"]] == [str(root)]
    assert meta["lineage"][0]["commands"] == ["slider train --task walk --run-dir scratch"]
    assert meta["seed"] == 6 and meta["init"] == "scratch/x.zip"
    written = json.loads((tmp_path / "out" / "walk.json").read_text())
    assert written["lineage"] == meta["lineage"] and (tmp_path / "out" / "walk.onnx").is_file()
    alone = ship(root, tmp_path / "p.onnx", "walk", "slider train --task walk", tmp_path / "out2", episodes=2,
                 sweep_episodes=0)
    assert alone["time_to_walk_s"] == 1187.0 and alone["lineage"] == []


def test_a_checkpoints_wall_clock_is_its_own_not_the_whole_runs(tmp_path):
    import os

    from slider_stack.learn.ship import checkpoint_wall_s

    run = _run(tmp_path / "run", 1, [], None, None)
    ckpt = run / "checkpoints" / "step_500.onnx"
    ckpt.parent.mkdir()
    ckpt.write_bytes(b"")
    state = json.loads((run / "state.json").read_text())
    assert checkpoint_wall_s(run, state, run / "policy.onnx", None) == (101.0, "run")
    start = (run / "config.json").stat().st_mtime
    os.utime(ckpt, (start + 42.0, start + 42.0))  # an old run: only the files' times say when it was saved
    wall, source = checkpoint_wall_s(run, state, ckpt, 500)
    assert abs(wall - 42.0) < 1e-3 and "file times" in source
    state["checkpoints"] = [{"steps": 500, "train_wall_s": 40.5}]  # the runner's own record wins
    assert checkpoint_wall_s(run, state, ckpt, 500) == (40.5, "state.json checkpoints")


def test_an_adaptive_policy_is_evaluated_in_its_runs_env(tmp_path):
    """A policy that sets its step frequency (19 outputs, 5 frames) ships: ship evaluates it with its run's env
    config (the walk preset's env could not run it) and reports the frequency it chose, inside its band."""
    import numpy as np

    from slider_stack.learn.export import PolicyWeights, to_onnx
    from slider_stack.policy.spec import spec_from_env
    from slider_stack.robot.description import default

    cfg = C.load(Path(__file__).resolve().parents[2] / "slider_stack/learn/configs/adaptive_clean.toml")
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps(config_dict(cfg)))
    (run / "state.json").write_text(json.dumps({"evals": [], "train_wall_s": 5.0, "commands": ["c"]}))
    spec = spec_from_env(cfg.env, default())
    rng = np.random.default_rng(0)
    layers = ((rng.normal(0, 0.05, (16, spec.obs_size)).astype(np.float32), np.zeros(16, np.float32)),
              (rng.normal(0, 0.05, (spec.action_size, 16)).astype(np.float32), np.zeros(spec.action_size, np.float32)))
    w = PolicyWeights(np.zeros(spec.obs_size, np.float32), np.ones(spec.obs_size, np.float32), 10.0, 0.0, layers, "elu")
    onnx = to_onnx(w, run / "p.onnx", spec.to_metadata())
    meta = ship(run, onnx, "slider", "c", tmp_path / "out", episodes=2, sweep_episodes=0)
    lo, hi = cfg.env.action.frequency_hz
    assert lo <= meta["final_metrics"]["track_0.5"]["step_frequency_hz"] <= hi
    assert (tmp_path / "out" / "slider.onnx").is_file() and meta["config"]["env"]["task"] == "adaptive"

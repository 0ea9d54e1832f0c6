"""Ship a trained policy into ``policies/``: copy the ONNX file, evaluate it, and write its metadata JSON.

``python -m slider_stack.learn.ship RUN_DIR CHECKPOINT.onnx --name walk --command "slider train ..."`` writes
``policies/walk.onnx`` and ``policies/walk.json`` (command, config, seed, steps, wall-clock, evaluations, final
metrics by ``slider eval track``, git commit, ``time_to_walk_s``).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
from pathlib import Path
from typing import Any

from slider_stack.learn.runner import git_commit
from slider_stack.learn.runtime import OnnxPolicy
from slider_stack.policy.upgrade import upgrade_file
from slider_stack.sim.config import EnvConfig
from slider_stack.sim.track import sweep, track, walking

TIME_TO_WALK_NOTE = ("training wall-clock from scratch (checkpoint evaluations excluded) until the first checkpoint "
                     "met the walking criterion on held-out seeds")


def ship(run_dir: Path, onnx_path: Path, name: str, command: str, out_dir: Path, episodes: int = 100,
         sweep_episodes: int = 10, note: str = "", lineage: tuple[Path, ...] = ()) -> dict[str, Any]:
    """Copy and evaluate a run's policy; returns the metadata written next to it.

    ``lineage``: the runs this one was fine-tuned from (``--init``), the from-scratch run first; their commands,
    seeds, steps and wall-clock are recorded, and ``time_to_walk_s`` is the from-scratch run's.
    """

    state = json.loads((run_dir / "state.json").read_text())
    config = json.loads((run_dir / "config.json").read_text())
    steps = int(onnx_path.stem.split("_")[-1]) if onnx_path.stem.startswith("step_") else None
    wall, wall_source = checkpoint_wall_s(run_dir, state, onnx_path, steps)
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"{name}.onnx"
    shutil.copyfile(onnx_path, target)
    # a run exported before the policy spec gets it here, with the run's own gain scales

    upgrade_file(target, env_action=config["env"]["action"])
    policy = OnnxPolicy(target)
    # an adaptive policy runs in its run's env (its clock, extra outputs, history and randomisation); the
    # report's policies keep the walk preset's evaluation
    env_cfg = EnvConfig.from_dict(config["env"]) if config["env"].get("task") == "adaptive" else None
    final = track(policy, 0.5, 0.0, episodes, cfg=env_cfg)
    final["walking"] = walking(final)
    grid = sweep(policy, episodes=sweep_episodes, cfg=env_cfg) if sweep_episodes else None
    chain = [_run_record(r) for r in lineage]
    meta = {
        "policy": str(target), "command": command, "config": config, "seed": config["train"]["seed"],
        "steps": steps or state.get("walk_steps"), "train_wall_s": wall, "train_wall_s_source": wall_source,
        "run_train_wall_s": state["train_wall_s"],
        "time_to_walk_s": chain[0]["time_to_walk_s"] if chain else state.get("time_to_walk_s"),
        "walk_steps": chain[0]["walk_steps"] if chain else state.get("walk_steps"),
        "time_to_walk_note": TIME_TO_WALK_NOTE + (f" (the from-scratch run {chain[0]['run']}; this policy is a "
                                                  "fine-tune of it, see lineage)" if chain else "")
        + (f"; {note}" if note else ""),
        "lineage": chain,
        "run_commands": state.get("commands", []), "init": state.get("init"),
        "final_metrics": {"track_0.5": final, "sweep": grid},
        "evals_during_training": state["evals"],
        "git_commit": git_commit(), "machine_cores": os.cpu_count(),
        "joint_gains": "the model's joint-space gains from the motor-side gains (robot.model.joint_drives) "
                       f"times kp_scale {config['env']['action']['kp_scale']}, kd_scale "
                       f"{config['env']['action']['kd_scale']}, hip_pitch_kp_scale "
                       f"{config['env']['action']['hip_pitch_kp_scale']}, slide_kd_scale "
                       f"{config['env']['action']['slide_kd_scale']}",
    }
    (out_dir / f"{name}.json").write_text(json.dumps(meta, indent=1))
    return meta


def checkpoint_wall_s(run_dir: Path, state: dict[str, Any], onnx_path: Path,
                      steps: int | None) -> tuple[float, str]:
    """Training wall-clock (s) up to a checkpoint and where it comes from: the run's own record of the save or of
    the checkpoint's evaluation; for a run from before checkpoints were recorded, the checkpoint file's write time
    after the run's config.json (written as training starts); the whole run's for its final policy."""
    if steps is None:
        return float(state["train_wall_s"]), "run"
    for key in ("checkpoints", "evals"):
        for e in state.get(key, []):
            if e["steps"] == steps:
                return float(e["train_wall_s"]), f"state.json {key}"
    start = (run_dir / "config.json").stat().st_mtime
    return float(onnx_path.stat().st_mtime - start), "file times (checkpoint written after config.json)"


def _run_record(run_dir: Path) -> dict[str, Any]:
    """What reproduces one run of a lineage: its commands, seed, steps, wall-clock, time to walk and --init."""
    state = json.loads((run_dir / "state.json").read_text())
    config = json.loads((run_dir / "config.json").read_text())
    return {"run": str(run_dir), "commands": state.get("commands", []), "seed": config["train"]["seed"],
            "steps": config["train"]["steps"], "train_wall_s": state.get("train_wall_s"),
            "time_to_walk_s": state.get("time_to_walk_s"), "walk_steps": state.get("walk_steps"),
            "init": state.get("init")}


def main() -> None:
    """Command line of ship()."""
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("run_dir", type=Path)
    p.add_argument("onnx", type=Path)
    p.add_argument("--name", default="walk")
    p.add_argument("--command", required=True, help="the exact training command of the run")
    p.add_argument("--out", type=Path, default=Path("policies"))
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--lineage", type=Path, nargs="*", default=(), metavar="RUN",
                   help="the runs this one was fine-tuned from (--init), the from-scratch run first")
    p.add_argument("--sweep-episodes", type=int, default=10)
    p.add_argument("--note", default="", help="how the machine was used during the run (for time_to_walk_s)")
    a = p.parse_args()
    meta = ship(a.run_dir, a.onnx, a.name, a.command, a.out, a.episodes, a.sweep_episodes, a.note,
                tuple(a.lineage))
    print(json.dumps(meta["final_metrics"]["track_0.5"]))


if __name__ == "__main__":
    main()

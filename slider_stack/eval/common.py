"""What the validation trials share: the env config a policy was trained with, the eval config, sweep summaries.

``policy_env_config(path, metadata)`` recovers the training env config of an exported policy (its ``.json``
sidecar or its run's ``config.json``; else the ONNX metadata over the task preset), so the trial runs the robot
with the action scales, gains, history and gait clock the policy expects. ``trial_config`` turns it into a
one-stage config at a fixed v_ref with the training pushes off (a trial applies its own disturbance).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from slider_stack.robot.description import default
from slider_stack.sim.config import ActionConfig, EnvConfig, Stage, task_preset, with_randomisation

Policy = Callable[[np.ndarray], np.ndarray]


def _read_env_section(path: Path) -> Mapping[str, Any] | None:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if isinstance(data, dict) and isinstance(data.get("config"), dict) and "env" in data["config"]:
        return data["config"]["env"]  # a policy.json / walk.json written by the training runner
    if isinstance(data, dict) and isinstance(data.get("env"), dict) and "train" in data:
        return data["env"]  # a run folder's config.json
    return None


def policy_env_config(path: str | Path | None, metadata: Mapping[str, Any] | None = None) -> EnvConfig:
    """Training env config of the policy at ``path``: sidecar ``.json``, then the run's ``config.json``, then
    the ONNX ``metadata`` (action scales, gains, history, gait period) over the task preset."""
    if path is not None:
        p = Path(path)
        for candidate in (p.with_suffix(".json"), p.parent / "config.json", p.parent.parent / "config.json"):
            if candidate.is_file():
                env = _read_env_section(candidate)
                if env is not None:
                    return EnvConfig.from_dict(env)
    meta = dict(metadata or {})
    cfg = task_preset(str(meta.get("task", "walk")))
    action: dict[str, float] = {}
    scales = meta.get("action_scale")
    if scales is not None:
        for joint, s in zip(default().joints, scales):
            action[joint.group] = float(s)
    known = {f.name for f in fields(ActionConfig)}
    action |= {k: float(v) for k, v in meta.items() if k in known and k not in action}
    for e in (meta.get("policy_spec") or {}).get("extra_outputs", []):  # the bands the policy was trained with
        if e.get("name") == "step_frequency":
            action["frequency_hz"] = (float(e["lower"]), float(e["upper"]))
        elif str(e.get("name", "")).startswith("kp_factor."):
            action["stiffness"] = (float(e["lower"]), float(e["upper"]))
    changes: dict[str, Any] = {"action": replace(cfg.action, **action)}
    for key in ("history", "gait_period_s", "lock_to_slides"):
        if key in meta:
            changes[key] = type(getattr(cfg, key))(meta[key])
    return replace(cfg, **changes)


def trial_config(base: EnvConfig, vx: float, episode_s: float, randomise: bool) -> EnvConfig:
    """One-stage config of a trial: v_ref (vx, 0) m/s, ``episode_s`` long, randomisation on/off, no pushes."""
    if episode_s <= 0:
        raise ValueError(f"episode_s must be > 0, got {episode_s}")
    cfg = replace(base, episode_s=episode_s, stages=(Stage("trial", (vx, vx), (0.0, 0.0)),))
    cfg = replace(cfg, randomisation=replace(cfg.randomisation, push_interval_s=0.0))
    return with_randomisation(cfg, randomise)


def full_success(values: Sequence[float], rates: Sequence[float]) -> float:
    """Largest sweep value up to which every trial succeeded (rate 1 at it and at every smaller value); 0 if none."""
    best = 0.0
    for v, r in sorted(zip(values, rates)):
        if r < 1.0:
            break
        best = float(v)
    return best


def check_sweep(values: Sequence[float], name: str, low: float, high: float) -> tuple[float, ...]:
    """A sweep's values as a sorted tuple, each in (low, high]; ValueError naming the fix otherwise."""
    vals = tuple(sorted(float(v) for v in values))
    if not vals:
        raise ValueError(f"{name}: give at least one value")
    if not all(np.isfinite(v) and low < v <= high for v in vals):
        raise ValueError(f"{name}: every value must be in ({low}, {high}], got {list(vals)}")
    if len(set(vals)) != len(vals):
        raise ValueError(f"{name}: values repeat: {list(vals)}")
    return vals


def write_json(path: str | Path, data: Mapping[str, Any]) -> None:
    """Write a result as indented JSON (NaN written as null)."""
    Path(path).write_text(json.dumps(_clean(data), indent=1) + "\n")


def _clean(x: Any) -> Any:
    if isinstance(x, float) and not np.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, np.generic):
        return _clean(x.item())
    return x


def clean(data: Mapping[str, Any]) -> dict[str, Any]:
    """JSON-ready copy: numpy scalars as Python numbers, NaN/inf as None."""
    return _clean(dict(data))

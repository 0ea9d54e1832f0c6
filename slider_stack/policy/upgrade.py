"""Rewrite an older policy file's metadata to the policy spec; the graph and its weights are left as they are.

Uses the ``onnx`` package (a tool for the workstation, not for the robot's runtime)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from slider_stack.policy.spec import METADATA_KEY, PolicySpec, spec_from_legacy
from slider_stack.robot.description import default


def sidecar_action(path: Path) -> dict[str, Any] | None:
    """The training's ``config.env.action`` from the policy's sidecar .json (policies/walk.json), if any."""
    side = path.with_suffix(".json")
    if not side.is_file():
        return None
    data = json.loads(side.read_text())
    action = data.get("config", {}).get("env", {}).get("action") if isinstance(data, dict) else None
    return action if isinstance(action, dict) else None


def upgrade_file(path: str | Path, out: str | Path | None = None, desc: Any = None,
                 env_action: dict[str, Any] | None = None) -> tuple[PolicySpec, bool]:
    """Write ``path`` (or ``out``) with a policy spec in its metadata; (the spec, whether the file changed). A
    file that already has a valid spec is left alone; one whose flat keys a spec cannot come from is an error.
    ``env_action``: the training's ``config.env.action`` (gain scales; default: the sidecar .json's)."""
    import onnx

    path = Path(path)
    model = onnx.load(str(path))
    meta = {p.key: json.loads(p.value) for p in model.metadata_props}
    target = Path(out) if out is not None else path
    if METADATA_KEY in meta:
        spec = PolicySpec.from_metadata(meta, str(path))
        if target != path:
            onnx.save(model, str(target))
        return spec, False
    spec = spec_from_legacy(meta, desc if desc is not None else default(),
                            env_action if env_action is not None else sidecar_action(path))
    d = model.graph.input[0].type.tensor_type.shape.dim[1].dim_value
    if d != spec.obs_size:
        raise ValueError(f"{path}: the graph takes {d} observations, the metadata's history {spec.history} makes "
                         f"{spec.obs_size}")
    new = {**meta, **spec.to_metadata()}
    del model.metadata_props[:]
    for k, v in new.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = k, json.dumps(v)
    onnx.checker.check_model(model)
    target.parent.mkdir(parents=True, exist_ok=True)
    onnx.save(model, str(target))
    return spec, True

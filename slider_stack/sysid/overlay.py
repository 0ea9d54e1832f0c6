"""Fitted values as a robot-description overlay TOML, which ``description.load(path, overlay=...)`` merges.

Joint fields go to ``[[joints]] name = ... fitted = { kp = ..., ... }`` (kept together with any values the
description already had fitted for that joint); a leg body's mass goes to ``[masses.<mass set>.<body>]`` with
its inertia scaled by the same factor, as the fit's rollouts scaled it, so the overlay's model is the fit's.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from slider_stack.robot.description import JOINT_FIT_FIELDS, RobotDescription
from slider_stack.sysid.rollout import Param


def overlay_dict(desc: RobotDescription, params: Sequence[Param], values: Sequence[float]) -> dict[str, Any]:
    """The overlay as a TOML-shaped dict."""
    if len(params) != len(values):
        raise ValueError(f"overlay: {len(params)} params but {len(values)} values")
    fitted: dict[str, dict[str, float]] = {}
    masses: dict[str, dict[str, Any]] = {}
    inertials = desc.inertials()
    for p, v in zip(params, values):
        v = float(v)
        if not math.isfinite(v) or v < 0:
            raise ValueError(f"overlay: {p.name} = {v} is not a finite non-negative value")
        if p.body is not None:
            cur = inertials[p.body]
            masses[p.body] = {"mass": v, "inertia": [float(i * v / cur.mass) for i in cur.inertia]}
            continue
        for j in p.joints:
            if j not in fitted:
                old = asdict(desc.joint(j).fitted)
                fitted[j] = {k: float(x) for k, x in old.items() if x is not None}
            fitted[j][p.field] = v
    out: dict[str, Any] = {}
    if fitted:
        out["joints"] = [{"name": j, "fitted": {k: fitted[j][k] for k in JOINT_FIT_FIELDS if k in fitted[j]}}
                         for j in desc.joint_names if j in fitted]
    if masses:
        out["masses"] = {desc.mass_set: masses}
    return out


def _num(x: float) -> str:
    return repr(float(x))  # Python's shortest round-trip repr is valid TOML (1.5, 62.0, 1e-05)


def to_toml(overlay: dict[str, Any], header: str = "") -> str:
    """TOML text of an overlay_dict (only the shapes it produces)."""
    lines = [f"# {h}" for h in header.splitlines()] if header else []
    for item in overlay.get("joints", []):
        fields = ", ".join(f"{k} = {_num(v)}" for k, v in item["fitted"].items())
        lines += ["", "[[joints]]", f'name = "{item["name"]}"', f"fitted = {{ {fields} }}"]
    for set_name, bodies in overlay.get("masses", {}).items():
        for body, vals in bodies.items():
            inertia = ", ".join(_num(i) for i in vals["inertia"])
            lines += ["", f"[masses.{set_name}.{body}]", f"mass = {_num(vals['mass'])}", f"inertia = [{inertia}]"]
    return "\n".join(lines).lstrip("\n") + "\n"


def write_overlay(path: str | Path, desc: RobotDescription, params: Sequence[Param], values: Sequence[float],
                  header: str = "") -> Path:
    """Write the overlay TOML of ``values`` to ``path``; returns the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(to_toml(overlay_dict(desc, params, np.asarray(values, float)), header))
    return p

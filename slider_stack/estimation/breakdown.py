"""Error breakdown on the walk library: how much of the Kalman estimator's drift and velocity error each input
causes, measured by replacing that one input (or assumption) with the truth and replaying.

Rows (each against ``baseline``, the shipped estimator fed the latest IMU line at each step, as the deployed nodes
fed it):

- ``true_heading``: the estimator's yaw set to the true yaw before every step (tilt and the rest its own);
- ``true_orientation``: the whole orientation set to the truth before every step;
- ``true_contact``: contact trust from the true foot forces (touchdown and lift-off timing; no slip knowledge);
- ``no_slip_trust``: the estimator's own trust, zeroed while the true sole slides (> ``SLIP_MPS``);
- ``imu_window``: every IMU line offered as it arrives (`KalmanEstimator.imu`), the step integrating their mean
  instead of holding the latest line over the tick;
- ``fresh_imu``: the walks regenerated with the IMU line reaching the estimator at once (same physics);
- ``clean_imu``: regenerated without IMU noise and bias;
- ``accel_noise_X``: the filter's accelerometer noise density (its weight in the prediction) set to X.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from slider_stack.estimation import walks as W
from slider_stack.estimation.estimator import EstimatorConfig, KalmanEstimator

SLIP_MPS = 0.05  # a sole sliding faster than this is slipping
CONTACT_SHARE = 0.2  # true contact: this share of the two feet's force or more


def _yaw(q: np.ndarray) -> float:
    w, x, y, z = (float(c) for c in q)
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def _with_yaw(q: np.ndarray, yaw: float) -> np.ndarray:
    """q rotated about world z so that its yaw is ``yaw``."""
    d = yaw - _yaw(q)
    rz = np.array([math.cos(d / 2), 0.0, 0.0, math.sin(d / 2)])
    w1, x1, y1, z1 = rz
    w2, x2, y2, z2 = q
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


class _TruthFed(KalmanEstimator):
    """The Kalman estimator with one input taken from the truth (set per tick by `_replay`)."""

    def __init__(self, config: EstimatorConfig, mode: str) -> None:
        super().__init__(config=config)
        self.mode = mode
        self.truth_trust: list[float] | None = None

    def _contact_trust(self, foot_force_world, prior):  # type: ignore[override]
        w = super()._contact_trust(foot_force_world, prior)
        if self.truth_trust is None:
            return w
        if self.mode == "true_contact":
            return list(self.truth_trust)
        return [a * b for a, b in zip(w, self.truth_trust)]  # no_slip_trust

    def _height_trust(self, z0: float, z1: float) -> list[float]:
        return [1.0, 1.0] if self.mode == "true_contact" else super()._height_trust(z0, z1)

    def load_trust(self, specific_force_world) -> float:  # type: ignore[override]
        return 1.0 if self.mode == "true_contact" else super().load_trust(specific_force_world)


def _replay(walk: W.Walk, config: EstimatorConfig, mode: str, every_line: bool) -> W.Track:
    est = _TruthFed(config, mode)
    force = walk.foot_force
    share = force / np.maximum(force.sum(1, keepdims=True), 1e-9)
    contact = (share >= CONTACT_SHARE) & (force > 1.0)
    sliding = np.linalg.norm(walk.foot_vel[..., :2], axis=-1) > SLIP_MPS
    pos, vel, quat, cont, status = [], [], [], [], []
    for k, (t, joints, imu, new) in enumerate(walk.inputs()):
        for s in new if every_line else ():
            est.imu(s)
        if mode == "true_contact":
            est.truth_trust = contact[k].astype(float).tolist()
        elif mode == "no_slip_trust":
            est.truth_trust = (~sliding[k]).astype(float).tolist()
        if est.quat is not None and k > 0 and mode in ("true_heading", "true_orientation"):
            est.quat = walk.quat[k - 1].copy() if mode == "true_orientation" else _with_yaw(est.quat,
                                                                                           _yaw(walk.quat[k - 1]))
        e = est.step(t, joints, imu)
        pos.append(e.position)
        vel.append(e.velocity_world)
        quat.append(e.quat)
        cont.append(e.contact)
        status.append(e.health.status)
    return W.Track(np.array(pos), np.array(vel), np.array(quat), np.array(cont), tuple(status), {})


def _summary(walks: Sequence[W.Walk], tracks: Sequence[W.Track]) -> dict[str, float]:
    ms = [W.metrics(w, t) for w, t in zip(walks, tracks)]
    return {k: float(np.mean([m[k] for m in ms])) for k in ("drift_pct", "vel_rmse_mps", "height_rmse_m")} | {
        "drift_pct_max": float(max(m["drift_pct"] for m in ms))}


def breakdown(seeds: Sequence[int] = W.TUNING_SEEDS, scenarios: Sequence[W.Scenario] = W.SCENARIOS,
              config: EstimatorConfig | None = None, accel_noises: Sequence[float] = (0.02, 0.2, 1.0),
              walk_config: W.WalkConfig = W.WalkConfig(), every_line: bool = False,
              progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """The breakdown's rows (mean drift %, worst drift %, velocity and height RMSE over the walks); every_line:
    every row offers each IMU line (the estimator as the nodes now feed it)."""
    config = config or EstimatorConfig()
    base = [W.load_or_generate(sc, s, walk_config) for sc in scenarios for s in seeds]
    rows: dict[str, Any] = {}

    def row(name: str, walks: Sequence[W.Walk], cfg: EstimatorConfig, mode: str = "none",
            lines: bool = every_line) -> None:
        rows[name] = _summary(walks, [_replay(w, cfg, mode, lines) for w in walks])
        if progress:
            progress(f"{name}: {rows[name]}")

    row("baseline", base, config)
    if not every_line:
        row("imu_window", base, config, lines=True)
    for mode in ("true_heading", "true_orientation", "true_contact", "no_slip_trust"):
        row(mode, base, config, mode)
    fresh = dataclasses.replace(walk_config, imu_lag_s=0.0)
    row("fresh_imu", [W.load_or_generate(sc, s, fresh) for sc in scenarios for s in seeds], config)
    clean = dataclasses.replace(walk_config, imu_noise=False)
    row("clean_imu", [W.load_or_generate(sc, s, clean) for sc in scenarios for s in seeds], config)
    for a in accel_noises:
        cfg = dataclasses.replace(config, kalman=dataclasses.replace(config.kalman, accel_noise=a))
        row(f"accel_noise_{a:g}", base, cfg)
    return {"seeds": list(seeds), "walks": len(base), "every_line": every_line, "rows": rows}



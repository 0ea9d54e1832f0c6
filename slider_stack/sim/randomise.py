"""Domain randomisation as pure functions: ``randomise(nominal, rng, cfg) -> params`` for one episode of one robot.

``EpisodeParams`` holds one robot's physical and noise parameters for an episode; ``nominal_params`` derives the
unrandomised ones from the model, and ``stack`` batches many robots' params for writing into a batch's
per-simulation model fields.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import mujoco
import numpy as np

from slider_stack.sim.config import RandomisationConfig
from slider_stack.sim.observation import FRAME_SIZE, HEIGHT, LINVEL


@dataclass(frozen=True)
class EpisodeParams:
    """One robot's parameters for an episode (arrays in the description's joint order where per joint)."""

    body_mass: np.ndarray  # (nbody,) kg
    friction: float  # sliding friction of the foot pads
    kp: np.ndarray  # (10,) joint-space stiffness (Nm/rad, N/m)
    kd: np.ndarray  # (10,) joint-space damping
    force_limit: np.ndarray  # (10,) Nm or N
    latency_substeps: int  # physics steps the new targets wait before they act
    action_offset: np.ndarray  # (10,) added to the normalised action for the whole episode
    obs_offset: np.ndarray  # (31,) added to every observed state frame for the whole episode
    obs_scale: np.ndarray  # (31,) multiplies every observed state frame (before the offset) for the whole episode
    push_velocity: float  # max velocity kick (m/s) of this episode's pushes (0: none)
    obs_linvel_tau: float = 0.0  # time constant (s) of a first-order lag on the observed torso velocity


def nominal_params(model: mujoco.MjModel, actuators: np.ndarray, push_velocity: float = 0.0) -> EpisodeParams:
    """Unrandomised params read from a model (actuators: (10,) actuator ids in joint order)."""
    pad = model.geom_friction[model.geom_contype > 0]
    return EpisodeParams(
        body_mass=model.body_mass.copy(),
        friction=float(pad[0, 0]) if len(pad) else 1.0,
        kp=model.actuator_gainprm[actuators, 0].copy(),
        kd=-model.actuator_biasprm[actuators, 2].copy(),
        force_limit=model.actuator_forcerange[actuators, 1].copy(),
        latency_substeps=0,
        action_offset=np.zeros(len(actuators)),
        obs_offset=np.zeros(FRAME_SIZE),
        obs_scale=np.ones(FRAME_SIZE),
        push_velocity=push_velocity,
    )


def randomise(
    nominal: EpisodeParams, rng: np.random.Generator, cfg: RandomisationConfig, slide_mask: np.ndarray
) -> EpisodeParams:
    """Randomised copy of ``nominal`` for one episode (slide_mask: (10,) bool, which joints are belt slides)."""
    if not cfg.enabled:
        return nominal
    n = len(nominal.kp)

    def rel(width: float, size: int | None = None) -> np.ndarray:
        return 1.0 + rng.uniform(-width, width, size)

    mass = nominal.body_mass * rel(cfg.mass, len(nominal.body_mass))
    # belt ratio r: slide stiffness/damping go with 1/r^2 (K = kp / r^2), force with 1/r (F = tau / r)
    ratio = rel(cfg.slide_ratio)
    gain_ratio = np.where(slide_mask, 1.0 / ratio**2, 1.0)
    force_ratio = np.where(slide_mask, 1.0 / ratio, 1.0)
    p = replace(  # the draws in this order: seeds keep giving the same episodes
        nominal,
        body_mass=mass,
        friction=float(rng.uniform(*cfg.friction)),
        kp=nominal.kp * rel(cfg.kp, n) * gain_ratio,
        kd=nominal.kd * rel(cfg.kd, n) * gain_ratio,
        force_limit=nominal.force_limit * rel(cfg.strength, n) * force_ratio,
        latency_substeps=int(rng.integers(0, cfg.latency_substeps + 1)),
        action_offset=rng.normal(0.0, cfg.action_offset, n),
        obs_offset=rng.normal(0.0, cfg.obs_offset, FRAME_SIZE),
        push_velocity=cfg.push_velocity if cfg.push_interval_s > 0 else 0.0,
    )
    if tuple(cfg.obs_linvel_scale) != (1.0, 1.0) or cfg.obs_height_offset:  # drawn last, only when asked for
        scale = np.ones(FRAME_SIZE)
        scale[LINVEL] = rng.uniform(*cfg.obs_linvel_scale)
        offset = p.obs_offset.copy()
        offset[HEIGHT] += rng.uniform(-cfg.obs_height_offset, cfg.obs_height_offset)
        p = replace(p, obs_scale=scale, obs_offset=offset)
    if cfg.obs_linvel_lag_s:  # drawn after everything else, only when asked for
        p = replace(p, obs_linvel_tau=float(rng.uniform(0.0, cfg.obs_linvel_lag_s)))
    return p


def stack(params: list[EpisodeParams]) -> dict[str, np.ndarray]:
    """Batch of params as arrays (n, ...) by field name."""
    return {k: np.array([getattr(p, k) for p in params]) for k in EpisodeParams.__dataclass_fields__}

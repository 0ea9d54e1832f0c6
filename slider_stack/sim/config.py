"""Frozen configuration of the learning environment: reward scales, action, randomisation, curriculum, task.

Every number that shapes training lives here (defaults = the report's preset); robot numbers stay in the robot
description. ``EnvConfig.from_dict`` builds a config from a nested mapping (a TOML/YAML section) and rejects
unknown keys, naming the allowed ones.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Literal, Mapping

from slider_stack import config as C

# torso z (m) below which a robot has fallen: the training episode ends with the fall cost; the twin, the
# lockstep and the sim plant count a fall at the same height (the one definition)
FALL_HEIGHT_M = 0.4

TaskName = Literal["walk", "jump", "climb", "adaptive"]
TASKS: tuple[str, ...] = ("walk", "jump", "climb", "adaptive")


@dataclass(frozen=True)
class RewardScales:
    """Weights of the named cost terms (report section 4.3) and the constant: R = alive - sum(scale * term).

    A scale of 0 switches a term off. ``height`` is the jump task's reward torso z^2 (added, not subtracted).
    """

    vel: float = 1.0
    slip: float = 0.015
    power: float = 0.5e-5
    body_up: float = 2.5
    body_forward: float = 0.2
    body_angular_velocity: float = 0.02
    body_acceleration: float = 0.01
    fall: float = 200.0
    alive: float = 2.0
    height: float = 0.0
    vel_x_weight: float = 5.0  # inside C_vel: 5 (vx err)^2 + 2 (vy err)^2
    vel_y_weight: float = 2.0
    power_hip: float = 1.0  # per-joint factors of C_power (hip roll and pitch)
    power_slide: float = 0.1
    power_ankle: float = 1.0
    fall_height: float = FALL_HEIGHT_M  # torso z (m) below which the episode ends with the fall cost
    # clean stepping (off in the report's preset): each touchdown of a foot after its first in a gait cycle
    # costs this much; a foot touches down when its normal force rises above touchdown_force (N)
    extra_touchdowns: float = 0.0
    touchdown_force: float = 20.0
    # stepping on the gait clock (off in the report's preset): a foot in contact inside its swing window costs
    # this much per step. The right foot swings over the first swing_fraction of each clock cycle, the left
    # over the same fraction from half a cycle on, so one step per foot per cycle at the chosen frequency
    swing_contact: float = 0.0
    swing_fraction: float = 0.4
    # and a foot in the air while the other one is inside its swing window (the single support it must carry)
    # costs this much per step: with swing_contact the clock's whole contact schedule, one touchdown per cycle
    stance_air: float = 0.0

    def __post_init__(self) -> None:
        if not 0.0 < self.swing_fraction < 1.0:
            raise ValueError(f"reward.swing_fraction: the share of a gait cycle each foot swings, in (0, 1), got "
                             f"{self.swing_fraction}")


@dataclass(frozen=True)
class ActionConfig:
    """Joint position targets = nominal + scale * clip(action, -1, 1), per joint group (rad or m)."""

    hip_roll: float = 0.3
    hip_pitch: float = 0.6
    slide: float = 0.1
    foot_roll: float = 0.3
    foot_pitch: float = 0.3
    # Multipliers on the joint-space PD gains derived from the robot's motor-side gains (1.0 = as deployed).
    kp_scale: float = 1.0
    kd_scale: float = 1.0
    hip_pitch_kp_scale: float = 1.0  # extra multipliers for one joint group (training-only gain changes)
    slide_kd_scale: float = 1.0
    # Step frequency as an action (issue 21): an output after the joint actions maps [-1, 1] linearly onto this
    # band (Hz) and the gait clock's phase integrates it. (0, 0): off, the fixed gait_period_s clock.
    frequency_hz: tuple[float, float] = (0.0, 0.0)
    # Joint impedance as an action: per leg and joint group (hip roll, hip pitch, slide, the ankle's motor pair)
    # an output maps [-1, 1] linearly onto this band of factors on the nominal kp; kd follows sqrt(factor) up to
    # its nominal value (a constant damping ratio when softer; the hips' kd is already the motors' maximum).
    # (1, 1): off, the nominal gains.
    stiffness: tuple[float, float] = (1.0, 1.0)
    # the motor controller's kp slew limit (safety.kp_slew_per_s, factors of nominal per second) as the simulator
    # applies it to the chosen factors; 0: none (the factor acts at once)
    stiffness_slew_per_s: float = 0.0

    def __post_init__(self) -> None:
        lo, hi = self.frequency_hz
        if (lo, hi) != (0.0, 0.0) and not 0.0 < lo <= hi:
            raise ValueError(f"action.frequency_hz: (low, high) with 0 < low <= high, or (0, 0) for the fixed "
                             f"clock, got {self.frequency_hz}")
        lo, hi = self.stiffness
        if not 0.0 < lo <= 1.0 <= hi:
            raise ValueError(f"action.stiffness: (low, high) factors with 0 < low <= 1 <= high, got "
                             f"{self.stiffness}")
        if not self.stiffness_slew_per_s >= 0:
            raise ValueError(f"action.stiffness_slew_per_s: >= 0 (0: no limit), got {self.stiffness_slew_per_s}")

    @property
    def chooses_frequency(self) -> bool:
        """Whether the policy sets its step frequency."""
        return tuple(self.frequency_hz) != (0.0, 0.0)

    @property
    def chooses_stiffness(self) -> bool:
        """Whether the policy sets its joint stiffness."""
        return tuple(self.stiffness) != (1.0, 1.0)


@dataclass(frozen=True)
class RandomisationConfig:
    """Domain randomisation ranges (report section 4.1 plus model parameters); ``enabled`` switches all off.

    Relative ranges are half-widths of a uniform factor around 1; noise values are standard deviations in the
    units of the normalised action ([-1, 1]) or of each observed quantity.
    """

    enabled: bool = True
    action_offset: float = 0.02  # per-episode offset on each action
    action_noise: float = 0.02  # per-step noise on each action
    obs_offset: float = 0.01  # per-episode offset on each observed state value
    obs_noise: float = 0.02  # per-step noise on each observed state value
    # an estimator's errors, per episode (defaults off): a factor on the observed torso velocity (leg odometry
    # reads low while contacts are uncertain) and an offset (m, uniform +-) on the observed torso height
    obs_linvel_scale: tuple[float, float] = (1.0, 1.0)
    obs_height_offset: float = 0.0
    # and how it lags and wanders (defaults off): a first-order lag whose time constant (s) is drawn per episode
    # in [0, obs_linvel_lag_s], and extra per-step noise (m/s, std) on the observed torso velocity
    obs_linvel_lag_s: float = 0.0
    obs_linvel_noise: float = 0.0
    mass: float = 0.1  # relative, per body
    friction: tuple[float, float] = (0.6, 1.2)  # pad sliding friction, absolute range
    kp: float = 0.15  # relative, per joint
    kd: float = 0.15
    strength: float = 0.1  # relative force limit, per joint
    latency_substeps: int = 2  # actuation latency drawn from 0..N physics steps (2 ms each)
    slide_ratio: float = 0.05  # relative belt ratio: slide gains scale by 1/ratio^2, force by 1/ratio
    push_interval_s: float = 4.0  # mean time between pushes (0: no pushes)
    push_velocity: float = 0.3  # max horizontal velocity kick of the torso (m/s)
    init_joint_noise: float = 0.05  # initial joint position noise (rad or m)


@dataclass(frozen=True)
class Stage:
    """One curriculum stage: the reference velocity ranges (m/s) sampled per episode and, for climb, terrain."""

    name: str
    vx: tuple[float, float] = (0.5, 0.5)
    vy: tuple[float, float] = (0.0, 0.0)
    until_steps: int = 0  # total env steps at which training moves on (0: the last stage)
    # flat | slope | stairs | mixed (per robot: slopes and stairs up to the two maxima) | all (per robot: a third
    # each on flat ground, slopes and stairs)
    terrain: str = "flat"
    slope_deg: float = 0.0
    step_height: float = 0.0
    # fraction of episodes commanded with vx = 0 (vy still drawn): sideways walking from standing is the
    # hardest command (report section 4.4) and a uniform vx range gives it almost none of the batch
    vx_zero_fraction: float = 0.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.vx_zero_fraction <= 1.0:
            raise ValueError(f"stage {self.name!r}: vx_zero_fraction must be in [0, 1], got {self.vx_zero_fraction}")
        if self.terrain not in ("flat", "slope", "stairs", "mixed", "all"):
            raise ValueError(f"stage {self.name!r}: terrain must be flat, slope, stairs, mixed or all, got "
                             f"{self.terrain!r}")
        if self.vx[0] > self.vx[1] or self.vy[0] > self.vy[1]:
            raise ValueError(f"stage {self.name!r}: velocity ranges must be (low, high)")


@dataclass(frozen=True)
class EnvConfig:
    """The whole environment: task, episode, gait clock, reward, action, randomisation, curriculum."""

    task: TaskName = "walk"
    episode_s: float = 20.0
    gait_period_s: float = 0.8
    history: int = 3
    reward: RewardScales = field(default_factory=RewardScales)
    action: ActionConfig = field(default_factory=ActionConfig)
    randomisation: RandomisationConfig = field(default_factory=RandomisationConfig)
    stages: tuple[Stage, ...] = (Stage("forward_fixed", (0.5, 0.5)),)
    lock_to_slides: bool = False  # jump: only the slides move; the other joints hold the nominal pose

    def __post_init__(self) -> None:
        if self.task not in TASKS:
            raise ValueError(f"task must be one of {TASKS}, got {self.task!r}")
        if self.episode_s <= 0 or self.gait_period_s <= 0 or self.history < 1:
            raise ValueError("episode_s and gait_period_s must be > 0 and history >= 1")
        if not self.stages:
            raise ValueError("stages: give at least one curriculum stage")

    @staticmethod
    def from_dict(raw: Mapping[str, Any], base: "EnvConfig | None" = None, source: str = "env config",
                  key: str = "env") -> "EnvConfig":
        """Config from a nested mapping over ``base`` (default: the task's preset) by the one config loader:
        unknown keys, wrong types and ranges raise ConfigError naming ``source`` and the dotted key; ``stages``
        replaces the whole curriculum."""
        if base is None:
            task = raw.get("task", "walk") if isinstance(raw, Mapping) else "walk"
            base = task_preset(task if task in TASKS else "walk")
        return C.parse(EnvConfig, raw, source, key, base)

    def stage_at(self, total_steps: int) -> int:
        """Index of the curriculum stage for a total env step count."""
        for i, s in enumerate(self.stages):
            if s.until_steps <= 0 or total_steps < s.until_steps:
                return i
        return len(self.stages) - 1


def task_preset(task: str) -> EnvConfig:
    """Default config of a task: walk (report reward), jump (slides only, reward z^2), climb (slopes/stairs),
    adaptive (issue 21: step frequency and stiffness as actions, clean stepping, flat/slopes/stairs)."""
    if task == "walk":
        return EnvConfig(
            stages=(
                # the report's Fig. 9 idea: one speed until a gait exists, then widen; lateral is added while
                # the robot is already stepping (vx >= 0.2), and only then from standing (vx = 0)
                Stage("forward_fixed", (0.4, 0.6), until_steps=2_000_000),
                Stage("forward", (0.0, 0.8), until_steps=4_000_000),
                Stage("omni_moving", (0.2, 0.8), (-0.3, 0.3), until_steps=7_000_000),
                Stage("omni", (0.0, 0.8), (-0.3, 0.3)),
            )
        )
    if task == "jump":
        scales = RewardScales(vel=0.0, slip=0.0, power=0.0, body_up=0.0, body_forward=0.0,
                              body_angular_velocity=0.0, body_acceleration=0.0, fall=0.0, alive=0.0, height=1.0)
        return EnvConfig(task="jump", episode_s=4.0, reward=scales, lock_to_slides=True,
                         stages=(Stage("in_place", (0.0, 0.0)),))
    if task == "climb":
        return EnvConfig(
            task="climb",
            stages=(
                # every robot on its own course, half slopes and half stairs, their difficulty spread evenly up
                # to the stage's maxima; the maxima grow (fine-tune from a walking policy: `slider train --init`)
                Stage("mixed_8deg_3cm", (0.3, 0.6), until_steps=1_000_000, terrain="mixed", slope_deg=8.0,
                      step_height=0.03),
                Stage("mixed_13deg_4cm", (0.3, 0.6), until_steps=3_000_000, terrain="mixed", slope_deg=13.0,
                      step_height=0.045),
                Stage("mixed_16deg_6cm", (0.3, 0.6), terrain="mixed", slope_deg=16.0, step_height=0.06),
            ),
        )
    if task == "adaptive":
        # issue 21: one policy for flat, slopes and stairs that sets its own step frequency and joint stiffness,
        # with clean stepping rewarded; flat walking first (the walk preset's idea), then a third of the batch
        # each on flat ground, slopes and stairs, their difficulty growing
        return EnvConfig(
            task="adaptive",
            history=5,
            reward=RewardScales(extra_touchdowns=2.0),
            action=ActionConfig(frequency_hz=(0.9, 2.0), stiffness=(0.5, 1.5)),
            stages=(
                Stage("forward_fixed", (0.4, 0.6), until_steps=2_000_000),
                Stage("forward", (0.0, 1.0), until_steps=4_000_000, vx_zero_fraction=0.1),
                Stage("omni", (0.0, 1.0), (-0.3, 0.3), until_steps=6_000_000, vx_zero_fraction=0.2),
                Stage("all_8deg_3cm", (0.0, 1.0), (-0.2, 0.2), until_steps=9_000_000, terrain="all",
                      slope_deg=8.0, step_height=0.03, vx_zero_fraction=0.1),
                Stage("all_13deg_45mm", (0.0, 1.0), (-0.2, 0.2), until_steps=13_000_000, terrain="all",
                      slope_deg=13.0, step_height=0.045, vx_zero_fraction=0.1),
                Stage("all_16deg_6cm", (0.0, 1.0), (-0.2, 0.2), terrain="all", slope_deg=16.0, step_height=0.06,
                      vx_zero_fraction=0.1),
            ),
        )
    raise ValueError(f"task must be one of {TASKS}, got {task!r}")


def with_randomisation(cfg: EnvConfig, enabled: bool) -> EnvConfig:
    """The same config with domain randomisation switched on or off."""
    return replace(cfg, randomisation=replace(cfg.randomisation, enabled=enabled))

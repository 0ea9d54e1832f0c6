"""Safe excitation trajectories for a hung-up robot: per driven joint a ramp, a chirp, steps, a ramp back.

Joints are driven one after another (the others hold their nominal pose), inside the joint limits less a
margin, with the chirp's top frequency capped so its peak speed stays under half the motor's speed limit.
Pure functions: ``(description, config) -> (t, cmd_q, cmd_qd)`` over all joints in description order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from slider_stack.kinematics.ankle import neutral_jacobian
from slider_stack.robot.description import RobotDescription


@dataclass(frozen=True)
class ExcitationConfig:
    """Excitation of ``joints`` in turn: hold, ramp, chirp f0->f1 Hz, ``n_steps`` steps of ``step_s``, ramp."""

    joints: tuple[str, ...]
    rate_hz: float = 100.0
    hold_s: float = 0.5
    ramp_s: float = 0.5
    chirp_s: float = 5.0
    f0_hz: float = 0.3
    f1_hz: float = 2.5
    amplitude: float = 0.25  # fraction of the joint's half range
    margin: float = 0.1  # fraction of the joint's range kept clear of each limit
    n_steps: int = 4
    step_s: float = 0.6
    speed_fraction: float = 0.5  # of the joint's speed limit
    seed: int = 0

    def __post_init__(self) -> None:
        if not self.joints:
            raise ValueError("excitation: name at least one joint to drive (e.g. right_hip_pitch)")
        if not 0 < self.amplitude <= 1 or not 0 <= self.margin < 0.5:
            raise ValueError("excitation: amplitude must be in (0, 1] and margin in [0, 0.5)")
        if not 0 < self.f0_hz < self.f1_hz:
            raise ValueError(f"excitation: need 0 < f0_hz < f1_hz, got {self.f0_hz}, {self.f1_hz}")
        for name in ("rate_hz", "chirp_s", "speed_fraction"):
            if not getattr(self, name) > 0:
                raise ValueError(f"excitation: {name} must be > 0")
        if min(self.hold_s, self.ramp_s, self.step_s) < 0 or self.n_steps < 0:
            raise ValueError("excitation: hold_s, ramp_s, step_s and n_steps must be >= 0")


def joint_speed_limits(desc: RobotDescription) -> dict[str, float]:
    """Joint-space speed limit (rad/s or m/s) implied by each joint's motor(s) and transmission."""
    out: dict[str, float] = {}
    jac = np.abs(neutral_jacobian(desc.ankle))  # rows: motors, cols: roll, pitch
    for m in desc.motors:
        if m.role == "direct":
            out[m.joint] = m.model.v_max
        elif m.role == "slide":
            out[m.joint] = m.model.v_max * desc.slide_ratio
        else:
            out[f"{m.side}_foot_roll"] = m.model.v_max / jac[:, 0].max()
            out[f"{m.side}_foot_pitch"] = m.model.v_max / jac[:, 1].max()
    return out


def band(desc: RobotDescription, joint: str, cfg: ExcitationConfig) -> tuple[float, float]:
    """(centre, amplitude) of a joint's excitation: near its nominal, inside its limits less the margin."""
    jt = desc.joint(joint)
    lo, hi = jt.limits
    span = hi - lo
    a = cfg.amplitude * span / 2
    low, high = max(jt.nominal - a, lo + cfg.margin * span), min(jt.nominal + a, hi - cfg.margin * span)
    if high <= low:
        raise ValueError(f"excitation: {joint}: no room between the margins around nominal {jt.nominal}")
    return (low + high) / 2, (high - low) / 2


def _smoothstep(n: int) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)
    return s * s * (3 - 2 * s)


def generate(desc: RobotDescription, cfg: ExcitationConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t (T,), cmd_q (T, 10), cmd_qd (T, 10)): the whole excitation, in the description's joint order."""
    for j in cfg.joints:
        desc.joint(j)  # KeyError names the known joints
    dt = 1.0 / cfg.rate_hz
    nominal = np.array(desc.nominal_pose)
    speed = joint_speed_limits(desc)
    rng = np.random.default_rng(cfg.seed)
    n_hold = int(round(cfg.hold_s / dt))
    segments_q = [np.tile(nominal, (n_hold, 1))]
    segments_qd = [np.zeros((n_hold, nominal.size))]
    for joint in cfg.joints:
        col = desc.joint_names.index(joint)
        centre, amp = band(desc, joint, cfg)
        f1 = min(cfg.f1_hz, cfg.speed_fraction * speed[joint] / (2 * np.pi * amp))
        f0 = min(cfg.f0_hz, 0.5 * f1)
        n_ramp, n_chirp = int(round(cfg.ramp_s / dt)), int(round(cfg.chirp_s / dt))
        tc = np.arange(n_chirp) * dt
        phase = 2 * np.pi * (f0 * tc + (f1 - f0) * tc**2 / (2 * cfg.chirp_s))
        fade = max(min(0.5 / f0, 0.2 * cfg.chirp_s), dt)  # fade in/out over half a slow period at most
        taper = np.minimum(1.0, np.minimum(tc, cfg.chirp_s - tc) / fade)
        smooth = np.concatenate([
            nominal[col] + (centre - nominal[col]) * _smoothstep(n_ramp),
            centre + amp * taper * np.sin(phase),
        ])
        levels = centre + amp * rng.uniform(-1.0, 1.0, cfg.n_steps)
        steps = np.repeat(levels, int(round(cfg.step_s / dt)))
        back = centre + (nominal[col] - centre) * _smoothstep(n_ramp)
        # the steps' targets jump: their velocity target is zero (a step has no finite derivative)
        q_j = np.concatenate([smooth, steps, np.full(n_ramp, centre), back])
        qd_j = np.concatenate([np.gradient(smooth, dt), np.zeros(steps.size + n_ramp), np.gradient(back, dt)])
        q_seg = np.tile(nominal, (q_j.size, 1))
        qd_seg = np.zeros_like(q_seg)
        q_seg[:, col], qd_seg[:, col] = q_j, qd_j
        segments_q.append(q_seg)
        segments_qd.append(qd_seg)
    segments_q.append(np.tile(nominal, (n_hold, 1)))
    segments_qd.append(np.zeros((n_hold, nominal.size)))
    cmd_q, cmd_qd = np.concatenate(segments_q), np.concatenate(segments_qd)
    lo, hi = np.array(desc.joint_lower), np.array(desc.joint_upper)
    if (cmd_q < lo).any() or (cmd_q > hi).any():  # by construction never; a guard for edited configs
        raise ValueError("excitation: a target left the joint limits; lower amplitude or raise margin")
    return np.arange(cmd_q.shape[0]) * dt, cmd_q, cmd_qd

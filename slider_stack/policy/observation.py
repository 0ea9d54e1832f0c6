"""The policy observation, built ONLY from what the deployed robot knows (estimator output + joint encoders).

One function builds it in training (on batches) and on the robot (a single state): ``policy.core.PolicyCore``
calls ``state_frame`` on the estimator's output each control step, keeps the last ``history`` frames with
``push_history``, and calls ``observation`` (the env, the policy node and the lockstep all through it). Every
function takes leading batch dimensions ``...`` (none for a single robot, ``(N,)`` for a batch);
``observation_layout`` names every entry, as the policy spec records it.

Layout of one state frame (FRAME_SIZE = 31), joints in the description's order (right leg then left; roll,
pitch, slide, foot roll, foot pitch):
  [0:4]   torso orientation quaternion (w, x, y, z), world frame, w >= 0
  [4:7]   torso angular velocity (rad/s), torso frame (the gyro)
  [7:10]  torso linear velocity (m/s), world frame
  [10]    torso (hip) height above the ground (m)
  [11:21] joint positions minus the nominal pose (rad, m)
  [21:31] joint velocities (rad/s, m/s)
The observation is ``history`` frames, newest first, then v_ref (x, y) in m/s, then the gait clock
cos(2 pi t / T) and sin(2 pi t / T); a policy that chooses its step frequency sees cos and sin of the phase that
``advance_phase`` integrates instead.
"""

from __future__ import annotations

import numpy as np

FRAME_SIZE = 31
LINVEL = slice(7, 10)  # the frame's torso linear velocity
HEIGHT = 10  # the frame's torso height
N_JOINTS = 10
COMMAND_SIZE = 2
CLOCK_SIZE = 2


# one state frame's entries: (name, unit, length); joint entries follow the spec's joint order
FRAME_ENTRIES = (
    ("quat", "1 (w, x, y, z), world frame, w >= 0", 4),
    ("gyro", "rad/s, torso frame", 3),
    ("linvel", "m/s, world frame", 3),
    ("height", "m above the ground", 1),
    ("joint_pos", "rad | m, minus the nominal pose", N_JOINTS),
    ("joint_vel", "rad/s | m/s", N_JOINTS),
)


def observation_layout(history: int) -> tuple[tuple[str, str, int, int], ...]:
    """Every entry of the observation this module builds: (name, unit, start, stop), frame k (0 newest) first."""
    out, at = [], 0
    for k in range(history):
        for name, unit, n in FRAME_ENTRIES:
            out.append((f"frame{k}.{name}", unit, at, at + n))
            at += n
    out.append(("v_ref", "m/s (x, y)", at, at + COMMAND_SIZE))
    at += COMMAND_SIZE
    out.append(("clock", "1 (cos, sin of 2 pi t / period)", at, at + CLOCK_SIZE))
    return tuple(out)


def observation_size(history: int) -> int:
    """Length of the observation vector for ``history`` frames."""
    return history * FRAME_SIZE + COMMAND_SIZE + CLOCK_SIZE


def state_frame(
    quat: np.ndarray,
    gyro: np.ndarray,
    linvel: np.ndarray,
    height: np.ndarray | float,
    joint_pos: np.ndarray,
    joint_vel: np.ndarray,
    nominal: np.ndarray,
) -> np.ndarray:
    """One state frame (..., 31) from quat (..., 4), gyro (..., 3), linvel (..., 3), height (...), joints (..., 10)."""
    quat = np.asarray(quat, dtype=np.float64)
    sign = np.where(quat[..., :1] < 0, -1.0, 1.0)  # q and -q are one rotation: keep w >= 0
    h = np.asarray(height, dtype=np.float64)[..., None]
    return np.concatenate(
        [quat * sign, gyro, linvel, h, np.asarray(joint_pos) - np.asarray(nominal), joint_vel], axis=-1
    )


def initial_history(frame: np.ndarray, history: int) -> np.ndarray:
    """History (..., history, 31) filled with one frame (at a reset, every past frame is the current one)."""
    return np.repeat(np.asarray(frame)[..., None, :], history, axis=-2)


def push_history(hist: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """New history (..., H, 31) with ``frame`` newest (index 0) and the oldest frame dropped."""
    return np.concatenate([np.asarray(frame)[..., None, :], hist[..., :-1, :]], axis=-2)


def phase_clock(phase: np.ndarray | float) -> np.ndarray:
    """Gait clock (..., 2): cos and sin of a phase (rad)."""
    phase = np.asarray(phase, dtype=np.float64)
    return np.stack([np.cos(phase), np.sin(phase)], axis=-1)


def gait_clock(t: np.ndarray | float, period: float) -> np.ndarray:
    """Gait clock (..., 2) of a fixed period: cos and sin of 2 pi t / period, t in seconds since the episode (or
    walk) started."""
    return phase_clock(2.0 * np.pi * np.asarray(t, dtype=np.float64) / period)


def advance_phase(phase: np.ndarray | float, frequency_hz: np.ndarray | float, dt_s: np.ndarray | float) -> np.ndarray:
    """The clock phase (rad, in [0, 2 pi)) ``dt_s`` seconds on at a chosen step frequency: the one clock of a
    policy that sets its own frequency (issue 21), integrated by the env each step and by ``PolicyCore`` on the
    robot over the time between its measurements."""
    return np.mod(np.asarray(phase, np.float64) + 2.0 * np.pi * np.asarray(frequency_hz, np.float64) *
                  np.asarray(dt_s, np.float64), 2.0 * np.pi)


def observation(hist: np.ndarray, v_ref: np.ndarray, t: np.ndarray | float, period: float) -> np.ndarray:
    """Policy observation (..., H*31 + 4) from history (..., H, 31), v_ref (..., 2) m/s and time t (...) s."""
    flat = hist.reshape(*hist.shape[:-2], hist.shape[-2] * hist.shape[-1])
    return np.concatenate([flat, np.asarray(v_ref, dtype=np.float64), gait_clock(t, period)], axis=-1)


def observation_at_phase(hist: np.ndarray, v_ref: np.ndarray, phase: np.ndarray | float) -> np.ndarray:
    """Policy observation as ``observation`` with the clock at a phase (rad) instead of a fixed period's time."""
    flat = hist.reshape(*hist.shape[:-2], hist.shape[-2] * hist.shape[-1])
    return np.concatenate([flat, np.asarray(v_ref, dtype=np.float64), phase_clock(phase)], axis=-1)

"""Where recordings come from: a source turns joint commands into measured joint states.

A source is anything with ``name`` and ``run(t, cmd_q, cmd_qd) -> (q, qd)`` over (T, 10) joint-space arrays in
the description's order. ``SimSource`` is the hung-up MuJoCo model (with its own, possibly hidden, parameters
and sensor noise); the motor controller and the digital twin plug in the same way once they exist.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, Sequence

import numpy as np

from slider_stack.robot.description import RobotDescription
from slider_stack.sysid.excitation import ExcitationConfig, generate
from slider_stack.sysid.recording import Recording
from slider_stack.sysid.rollout import Replay


class Source(Protocol):
    """Drives the joints through commands at the motor rate and returns what the sensors read."""

    name: str

    def run(self, t: np.ndarray, cmd_q: np.ndarray, cmd_qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Measured (q, qd), each (T, 10), for commands (T, 10) sent at times t (s)."""
        ...


@dataclass(frozen=True)
class SimSource:
    """The hung-up MuJoCo model of ``desc`` plus Gaussian sensor noise (rad, rad/s; slides scaled by the belt)."""

    desc: RobotDescription
    noise_q: float = 1e-3
    noise_qd: float = 2e-2
    settle_s: float = 2.0
    seed: int = 0
    name: str = "sim"

    def run(self, t: np.ndarray, cmd_q: np.ndarray, cmd_qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Settle on the first command, replay the commands, add noise; (q, qd) each (T, 10)."""
        dt = float(np.median(np.diff(t)))
        n_settle = max(2, int(round(self.settle_s / dt)))
        hold = np.tile(cmd_q[0], (n_settle, 1))
        pre = Replay(self.desc, (), dt, hold, np.zeros_like(hold), cmd_q[0], np.zeros(cmd_q.shape[1]), nsim=1)
        q_pre, qd_pre = pre.simulate(np.zeros((1, 0)), velocities=True)
        replay = Replay(self.desc, (), dt, cmd_q, cmd_qd, q_pre[0, -1], qd_pre[0, -1], nsim=1)
        q, qd = replay.simulate(np.zeros((1, 0)), velocities=True)
        scale = np.array([self.desc.slide_ratio if j.kind == "slide" else 1.0 for j in self.desc.joints])
        rng = np.random.default_rng(self.seed)
        q = q[0] + rng.normal(0.0, self.noise_q, q[0].shape) * scale
        qd = qd[0] + rng.normal(0.0, self.noise_qd, qd[0].shape) * scale
        return q, qd


def record(source: Source, desc: RobotDescription, cfg: ExcitationConfig,
           joints: Sequence[str] | None = None) -> Recording:
    """Excite ``cfg.joints`` through ``source`` and return the recording of ``joints`` (default: all)."""
    t, cmd_q, cmd_qd = generate(desc, cfg)
    q, qd = source.run(t, cmd_q, cmd_qd)
    keep = [desc.joint_names.index(j) for j in desc.joint_names if joints is None or j in joints]
    names = tuple(desc.joint_names[c] for c in keep)
    return Recording(t=t, joints=names, cmd_q=cmd_q[:, keep], cmd_qd=cmd_qd[:, keep], q=q[:, keep],
                     qd=qd[:, keep], driven=tuple(cfg.joints),
                     meta={"source": source.name, "robot": desc.name, "rate_hz": cfg.rate_hz})

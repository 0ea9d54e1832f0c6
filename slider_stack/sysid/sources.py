"""Where recordings come from: a source turns joint commands into measured joint states.

A source is anything with ``name`` and ``run(t, cmd_q, cmd_qd) -> (q, qd)`` over (T, 10) joint-space arrays in
the description's order. ``SimSource`` is the hung-up MuJoCo model (with its own, possibly hidden, parameters
and sensor noise); ``ControllerSource`` drives a started motor controller (real buses, the ``ak_emulator``
interface, or the digital twin's buses) in real time through the transmission.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from slider_stack.kinematics.transmission import Transmission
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


class ControllerSource:
    """A started ``hardware.can.controller.MotorController``: each tick reads the motors, then sends the goal.

    Joint goals (and velocity targets) map to motor goals through ``kinematics.transmission``; the feedback maps
    back. The robot must hang (base fixed) and hold near the first command before ``run``: the controller
    refuses a goal more than its discontinuity threshold away from the measured pose.
    """

    name = "controller"

    def __init__(self, controller: Any, desc: RobotDescription, clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        self.controller, self.desc = controller, desc
        self._clock, self._sleep = clock, sleep  # injectable: a test steps a peer controller in lockstep
        self.transmission = Transmission.from_description(desc)
        unknown = [n for n in controller.names if n not in desc.motor_names]
        if unknown:
            raise ValueError(f"ControllerSource: the controller's motors {unknown} are not in the description")
        self._order = [desc.motor_names.index(n) for n in controller.names]  # controller slot -> motor index

    def _joints(self, guess: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        st = self.controller.status()
        pos, vel = np.zeros(len(self.desc.motors)), np.zeros(len(self.desc.motors))
        pos[self._order], vel[self._order] = st.position, st.velocity
        js = self.transmission.motor_to_joint(pos, vel, guess=guess)
        return np.asarray(js.pos, float), np.asarray(js.vel, float)

    def _send(self, q: np.ndarray, qd: np.ndarray) -> None:
        ms = self.transmission.joint_to_motor(q, qd)
        self.controller.set_position_goal(np.asarray(ms.pos)[self._order], np.asarray(ms.vel)[self._order])

    def approach(self, target: np.ndarray, dt: float, max_step: float = 0.4, tol: float = 0.05,
                 timeout_s: float = 15.0) -> None:
        """Walk the motor goals to the joint pose ``target`` at most ``max_step`` rad (motor) ahead of the
        measured motors, so the controller's discontinuity check never trips; RuntimeError if it is not reached."""
        goal_m = np.asarray(self.transmission.joint_to_motor(target).pos)[self._order]
        deadline = self._clock() + timeout_s
        while True:
            here = np.array(self.controller.status().position)
            gap = goal_m - here
            if np.abs(gap).max() < tol:
                return
            if self._clock() > deadline:
                worst = self.controller.names[int(np.argmax(np.abs(gap)))]
                raise RuntimeError(f"ControllerSource: motor {worst} did not reach the start pose within "
                                   f"{timeout_s:.0f} s (off by {np.abs(gap).max():.3f} rad): is it free to move?")
            self.controller.set_position_goal(here + np.clip(gap, -max_step, max_step))
            self._sleep(dt)

    def run(self, t: np.ndarray, cmd_q: np.ndarray, cmd_qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Approach the first command (unrecorded), then in real time at t[k] read the joints and send goal k;
        (q, qd) each (T, 10)."""
        dt = float(np.median(np.diff(t)))
        self.approach(cmd_q[0], dt)
        q, qd = np.zeros_like(cmd_q), np.zeros_like(cmd_q)
        start = self._clock() + dt - t[0]
        guess = None
        for k in range(t.size):
            delay = start + t[k] - self._clock()
            if delay > 0:
                self._sleep(delay)
            q[k], qd[k] = self._joints(guess)
            guess = q[k]
            self._send(cmd_q[k], cmd_qd[k])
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

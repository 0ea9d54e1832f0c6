"""Recording sources: the hung-up MuJoCo model, and the motor controller on emulated AK motors (real time)."""

from __future__ import annotations

import can
import numpy as np
import pytest

from slider_stack.robot import description as D
from slider_stack.sysid.excitation import ExcitationConfig
from slider_stack.sysid.recording import Recording, validate
from slider_stack.sysid.sources import ControllerSource, SimSource, record


def test_sim_source_noise_and_follow(hip_recording: Recording, desc: D.RobotDescription) -> None:
    c = hip_recording.column("right_hip_pitch")
    assert np.corrcoef(hip_recording.q[:, c], hip_recording.cmd_q[:, c])[0, 1] > 0.9
    clean = record(SimSource(desc, noise_q=0.0, noise_qd=0.0), desc,
                   ExcitationConfig(joints=("right_hip_pitch",), chirp_s=1.0, n_steps=0))
    # at rest on the first command: settled before the recording starts (no start-up transient)
    assert np.abs(clean.qd[:20]).max() < 1e-3
    noisy = record(SimSource(desc, noise_q=2e-3, noise_qd=0.0, seed=4), desc,
                   ExcitationConfig(joints=("right_hip_pitch",), chirp_s=1.0, n_steps=0))
    err = (noisy.q - clean.q)[:, [j.kind == "hinge" for j in desc.joints]]
    assert err.std() == pytest.approx(2e-3, rel=0.1)


class LockstepMotors:
    """The peer of ControllerSource in lockstep: ten motors that follow each goal with a first-order lag on a
    simulated clock that advances only when the source sleeps; like the real controller, a goal more than 1 rad
    from the measured position is refused and goals are clipped to each motor's limits. Its motor order is the
    description's rotated by three (matched by name, as a controller's bus order may differ)."""

    def __init__(self, desc: D.RobotDescription, tau: float = 0.02) -> None:
        from slider_stack.hardware.can.controller import motor_limits

        order = list(range(3, len(desc.motors))) + [0, 1, 2]
        self.names = tuple(desc.motor_names[i] for i in order)
        lo, hi = motor_limits(desc)
        self.lower, self.upper = lo[order], hi[order]
        self.tau, self.t = tau, 0.0
        self.p, self.v = np.zeros(len(self.names)), np.zeros(len(self.names))
        self.goal = self.p.copy()
        self.goals = 0
        self.low, self.high = self.p.copy(), self.p.copy()  # each motor's range of travel, by slot

    def travel(self) -> dict[str, float]:
        """How far each motor (by name) moved over the run."""
        return dict(zip(self.names, self.high - self.low))

    def clock(self) -> float:
        return self.t

    def sleep(self, dt: float) -> None:
        steps = max(1, round(dt / 1e-3))
        h = dt / steps
        for _ in range(steps):
            new = self.p + (self.goal - self.p) * (1.0 - np.exp(-h / self.tau))
            self.v, self.p = (new - self.p) / h, new
        self.low, self.high = np.minimum(self.low, self.p), np.maximum(self.high, self.p)
        self.t += dt

    def status(self):
        from types import SimpleNamespace

        return SimpleNamespace(position=tuple(self.p), velocity=tuple(self.v), reason="")

    def set_position_goal(self, p, v=0.0, *args, **kw) -> None:
        p = np.asarray(p, dtype=float)
        assert np.all(np.abs(p - self.p) <= 1.0), "a goal the controller's discontinuity check refuses"
        self.goal = np.clip(p, self.lower, self.upper)
        self.goals += 1


def test_controller_source_in_lockstep(desc: D.RobotDescription) -> None:
    # the default run's cover of the real-time test below: the approach, the motor order by name, the
    # transmission both ways and the recording, on a simulated clock
    peer = LockstepMotors(desc)
    rec = record(ControllerSource(peer, desc, clock=peer.clock, sleep=peer.sleep), desc,
                 ExcitationConfig(joints=("right_hip_pitch",), chirp_s=1.0, n_steps=1, step_s=0.3,
                                  hold_s=0.2, ramp_s=0.2))
    validate(rec, desc)
    c = rec.column("right_hip_pitch")
    assert np.corrcoef(rec.q[:, c], rec.cmd_q[:, c])[0, 1] > 0.9  # the lagged shaft followed the goals
    travel = peer.travel()
    assert max(travel, key=travel.get) == "right_pitch", travel  # the hip pitch motor, found by name
    s = rec.column("right_slide")  # the approach brought the slide to its nominal through the belt
    assert rec.q[0, s] == pytest.approx(desc.joint("right_slide").nominal, abs=5e-3)
    with pytest.raises(ValueError, match="not in the description"):
        peer.names = ("right_roll", "tail")
        ControllerSource(peer, desc)


@pytest.mark.slow  # real time: the recording samples the emulated motors on the wall clock; a loaded host
# lags it (correlation 0.76 under two CPU burners); the lockstep test above covers its logic
def test_controller_source_on_emulated_motors(desc: D.RobotDescription) -> None:
    from slider_stack.hardware.can.controller import ControllerConfig, MotorController
    from slider_stack.hardware.can.safety import SafetyConfig

    buses = {b: can.Bus(interface="ak_emulator", channel=b) for b in ("can0", "can1")}
    # a margin for a loaded host: a starved thread for 100 ms (the default 10 periods) is not what is tested here
    cfg = ControllerConfig(safety=SafetyConfig(stale_periods=100))
    try:
        with MotorController.from_description(desc, buses, cfg) as ctl:
            rec = record(ControllerSource(ctl, desc), desc,
                         ExcitationConfig(joints=("right_hip_pitch",), chirp_s=1.0, n_steps=1, step_s=0.3,
                                          hold_s=0.2, ramp_s=0.2))
            assert ctl.status().reason == ""
    finally:
        for b in buses.values():
            b.shutdown()
    validate(rec, desc)
    c = rec.column("right_hip_pitch")
    assert np.corrcoef(rec.q[:, c], rec.cmd_q[:, c])[0, 1] > 0.8  # the emulated shaft followed the goals
    s = rec.column("right_slide")  # and the approach brought the slide to its nominal through the belt
    assert rec.q[0, s] == pytest.approx(desc.joint("right_slide").nominal, abs=5e-3)

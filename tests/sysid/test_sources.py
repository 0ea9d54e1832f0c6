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

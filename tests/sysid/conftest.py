"""Shared small problems: a short hip-pitch recording of a 'real' robot whose hidden gains differ."""

from __future__ import annotations

from pathlib import Path

import pytest

from slider_stack.robot import description as D
from slider_stack.sysid.excitation import ExcitationConfig
from slider_stack.sysid.recording import Recording
from slider_stack.sysid.sources import SimSource, record

HIDDEN = {"kp": 62.0, "kd": 4.1, "frictionloss": 0.3}  # right_hip_pitch; the description has 50, 5, 0.1

PLANT = """
[[joints]]
name = "right_hip_pitch"
fitted = { kp = 62.0, kd = 4.1, frictionloss = 0.3 }
"""


@pytest.fixture(scope="session")
def hidden() -> dict[str, float]:
    return dict(HIDDEN)


@pytest.fixture(scope="session")
def desc() -> D.RobotDescription:
    return D.default()


@pytest.fixture(scope="session")
def plant_overlay(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("plant") / "plant.toml"
    p.write_text(PLANT)
    return p


@pytest.fixture(scope="session")
def short_cfg() -> ExcitationConfig:
    return ExcitationConfig(joints=("right_hip_pitch",), chirp_s=2.5, n_steps=2, step_s=0.5, hold_s=0.3)


@pytest.fixture(scope="session")
def hip_recording(plant_overlay: Path, short_cfg: ExcitationConfig) -> Recording:
    plant = D.load(overlay=plant_overlay)
    return record(SimSource(plant, noise_q=1e-3, noise_qd=2e-2, seed=1), D.default(), short_cfg)

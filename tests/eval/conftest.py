"""Fixtures of the validation-suite tests: a standing policy (zero actions = the nominal pose) as ONNX and numpy."""

from pathlib import Path

import numpy as np
import pytest

from slider_stack.learn.config import TrainConfig
from slider_stack.learn.export import PolicyWeights, to_onnx
from slider_stack.learn.runner import policy_metadata
from slider_stack.robot.description import default
from slider_stack.sim.observation import observation_size


@pytest.fixture(scope="session")
def standing_onnx(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real exported ONNX policy whose head is all zeros (it stands)."""
    cfg = TrainConfig()
    d = observation_size(cfg.env.history)
    w = PolicyWeights(np.zeros(d, np.float32), np.ones(d, np.float32), 10.0, 1e-8,
                      ((np.zeros((10, d), np.float32), np.zeros(10, np.float32)),), "elu")
    path = tmp_path_factory.mktemp("policy") / "stand.onnx"
    to_onnx(w, path, policy_metadata(cfg, default()))
    return path

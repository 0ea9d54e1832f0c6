"""Run an exported policy without torch: ``OnnxPolicy`` (onnxruntime, one thread) or ``NumpyPolicy``.

``OnnxPolicy`` runs one observation (the robot's loop, the policy node) through an IO binding on preallocated
input and output buffers: the same session and kernels as ``session.run``, without its per-call conversions and
allocations (about half of the call on one row).

Both map observations (D,) or (B, D) to normalised actions in [-1, 1] of the same leading shape; the caller
turns them into joint targets (``slider_stack.sim.core.BatchedEnv.targets`` in simulation).
"""

from __future__ import annotations

import json
import threading
from pathlib import Path
from typing import Any

import numpy as np

from slider_stack.learn.export import PolicyWeights
from slider_stack.policy.spec import PolicySpec


class OnnxPolicy:
    """An exported .onnx policy on onnxruntime (CPU, one intra-op thread); ``metadata`` holds its props."""

    def __init__(self, path: str | Path) -> None:
        import onnxruntime as ort

        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"no policy file {path}: train one with `slider train` or use policies/")
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = 1
        opts.inter_op_num_threads = 1
        try:
            self.session = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
        except Exception as e:  # onnxruntime raises its own types for a broken file
            raise ValueError(f"{path} is not a valid ONNX policy: {e}") from e
        props = self.session.get_modelmeta().custom_metadata_map
        self.metadata: dict[str, Any] = {k: json.loads(v) for k, v in props.items()}
        self.obs_size = int(self.session.get_inputs()[0].shape[1])
        self.path = path
        self._one_lock = threading.Lock()  # the one-row buffers serve one caller at a time; others take run()
        self._obs1 = np.zeros((1, self.obs_size), dtype=np.float32)
        self._act1: np.ndarray | None = None
        self._binding: Any = None
        try:
            self._bind_one(ort)
        except Exception:  # noqa: BLE001 - a graph the binding cannot take (e.g. a fixed batch) uses run()
            self._binding = None

    def _bind_one(self, ort: Any) -> None:
        out = self.session.get_outputs()
        act = next(o for o in out if o.name == "action")
        n_act = act.shape[-1]
        if not isinstance(n_act, int):
            probe = self.session.run(["action"], {"obs": self._obs1})[0]
            n_act = int(probe.shape[-1])
        self._act1 = np.zeros((1, n_act), dtype=np.float32)
        b = self.session.io_binding()
        b.bind_ortvalue_input("obs", ort.OrtValue.ortvalue_from_numpy(self._obs1))
        b.bind_ortvalue_output("action", ort.OrtValue.ortvalue_from_numpy(self._act1))
        self._binding = b

    @property
    def spec(self) -> PolicySpec:
        """The file's policy spec (a ValueError naming the field when it is missing or disagrees)."""
        spec = PolicySpec.from_metadata(self.metadata, str(self.path))
        if spec.obs_size != self.obs_size:
            raise ValueError(f"{self.path}: policy spec obs_size {spec.obs_size}, the graph takes {self.obs_size}")
        return spec

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Actions (..., 10) for observations (..., D)."""
        if self._binding is not None and np.size(obs) == self.obs_size and self._one_lock.acquire(blocking=False):
            try:
                return self._run_one(obs)
            finally:
                self._one_lock.release()
        obs = np.asarray(obs, dtype=np.float32)
        if obs.shape[-1] != self.obs_size:
            raise ValueError(f"observation must have {self.obs_size} values, got shape {obs.shape}")
        batch = obs.reshape(-1, self.obs_size)
        out = self.session.run(["action"], {"obs": batch})[0]
        return out.reshape(*obs.shape[:-1], out.shape[-1])

    def _run_one(self, obs: np.ndarray) -> np.ndarray:
        """One observation through the bound buffers (cast to float32 as ``run`` would); a fresh output array."""
        obs = np.asarray(obs)
        if obs.shape[-1] != self.obs_size:
            raise ValueError(f"observation must have {self.obs_size} values, got shape {obs.shape}")
        np.copyto(self._obs1, obs.reshape(1, self.obs_size), casting="unsafe")
        self.session.run_with_iobinding(self._binding)
        act = self._act1
        return act.reshape(*obs.shape[:-1], act.shape[-1]).copy()


class NumpyPolicy:
    """The same computation as the ONNX graph in plain numpy (float32)."""

    def __init__(self, w: PolicyWeights) -> None:
        self.w = w

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Actions (..., 10) for observations (..., D)."""
        w = self.w
        x = np.clip((np.asarray(obs, np.float32) - w.obs_mean) / np.sqrt(w.obs_var + w.obs_eps), -w.obs_clip,
                    w.obs_clip)
        for i, (wt, b) in enumerate(w.layers):
            x = x @ wt.T + b
            if i < len(w.layers) - 1:
                x = np.tanh(x) if w.activation == "tanh" else (np.maximum(x, 0) if w.activation == "relu"
                                                                 else np.where(x > 0, x, np.expm1(x)))
        return np.clip(x, -1.0, 1.0)

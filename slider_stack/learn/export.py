"""Export a trained policy (MLP + observation normalisation) to ONNX, built node by node with ``onnx.helper``.

The graph maps ``obs`` (B, D) float32 to ``action`` (B, 10) float32: clip((obs - mean) / sqrt(var + eps), +-c),
the MLP, the mean action head, clip to [-1, 1]. ``PolicyWeights`` is the plain-numpy form (also run by
``runtime.NumpyPolicy``); the policy contract (``slider_stack.policy.spec.PolicySpec``: joint order, action
scales, nominal pose, trained gains, clock, observation layout...) rides along as ONNX metadata_props so the robot
needs only the .onnx file and onnxruntime.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from slider_stack.policy.spec import LEGACY_REQUIRED, METADATA_KEY, PolicySpec, spec_from_legacy
from slider_stack.robot.description import default

ACTIVATIONS = ("tanh", "relu", "elu")


@dataclass(frozen=True)
class PolicyWeights:
    """Normalisation and MLP layers of a deterministic policy (float32 arrays)."""

    obs_mean: np.ndarray  # (D,)
    obs_var: np.ndarray  # (D,)
    obs_clip: float
    obs_eps: float
    layers: tuple[tuple[np.ndarray, np.ndarray], ...]  # (W (out, in), b (out,)) hidden layers, then the head
    activation: str

    def __post_init__(self) -> None:
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {ACTIVATIONS}, got {self.activation!r}")


def weights_from_sb3(model: Any, vecnorm: Any | None) -> PolicyWeights:
    """PolicyWeights of an SB3 PPO MlpPolicy and its VecNormalize (None: identity normalisation)."""
    import torch

    pol = model.policy
    layers = [m for m in pol.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)] + [pol.action_net]
    acts = {type(m).__name__.lower() for m in pol.mlp_extractor.policy_net if not isinstance(m, torch.nn.Linear)}
    activation = acts.pop() if acts else "tanh"
    d = pol.observation_space.shape[0]
    if vecnorm is not None and vecnorm.norm_obs:
        mean, var = vecnorm.obs_rms.mean, vecnorm.obs_rms.var
        clip, eps = float(vecnorm.clip_obs), float(vecnorm.epsilon)
    else:
        mean, var, clip, eps = np.zeros(d), np.ones(d), 1e9, 0.0
    return PolicyWeights(
        obs_mean=np.asarray(mean, np.float32), obs_var=np.asarray(var, np.float32), obs_clip=clip, obs_eps=eps,
        layers=tuple((m.weight.detach().numpy().astype(np.float32), m.bias.detach().numpy().astype(np.float32))
                     for m in layers),
        activation=activation,
    )


def to_onnx(w: PolicyWeights, path: str | Path, metadata: Mapping[str, Any] | None = None,
            spec: PolicySpec | None = None) -> Path:
    """Write the policy graph to ``path`` (.onnx); metadata values are stored as JSON strings. The policy spec
    (``spec``, else one built from the flat ``metadata`` keys on the default description) is written with its
    flat keys; metadata without the keys a spec needs (none at all: a bare test graph) is written without one."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    meta = dict(metadata or {})
    if spec is None and METADATA_KEY in meta:
        spec = PolicySpec.from_dict(meta[METADATA_KEY])
    elif spec is None and all(k in meta for k in LEGACY_REQUIRED):
        spec = spec_from_legacy(meta, default())
    d = w.obs_mean.shape[0]
    if spec is not None:
        if spec.obs_size != d or spec.action_size != w.layers[-1][0].shape[0]:
            raise ValueError(f"policy spec obs_size/action_size: {spec.obs_size}/{spec.action_size}, the weights "
                             f"take {d} and give {w.layers[-1][0].shape[0]}")
        # the caller's extra keys (task label, training notes) kept; its flat spec keys must agree with the spec
        meta = {**spec.to_metadata(), **{k: v for k, v in meta.items() if k != METADATA_KEY}}
        PolicySpec.from_metadata(json.loads(json.dumps(meta)), str(path))
    inits = [
        numpy_helper.from_array(w.obs_mean.astype(np.float32), "obs_mean"),
        numpy_helper.from_array((1.0 / np.sqrt(w.obs_var + w.obs_eps)).astype(np.float32), "obs_inv_std"),
        numpy_helper.from_array(np.array(-w.obs_clip, np.float32), "obs_lo"),
        numpy_helper.from_array(np.array(w.obs_clip, np.float32), "obs_hi"),
        numpy_helper.from_array(np.array(-1.0, np.float32), "act_lo"),
        numpy_helper.from_array(np.array(1.0, np.float32), "act_hi"),
    ]
    nodes = [
        helper.make_node("Sub", ["obs", "obs_mean"], ["centred"]),
        helper.make_node("Mul", ["centred", "obs_inv_std"], ["scaled"]),
        helper.make_node("Clip", ["scaled", "obs_lo", "obs_hi"], ["x0"]),
    ]
    x = "x0"
    for i, (wt, b) in enumerate(w.layers):
        inits += [numpy_helper.from_array(wt, f"W{i}"), numpy_helper.from_array(b, f"b{i}")]
        nodes.append(helper.make_node("Gemm", [x, f"W{i}", f"b{i}"], [f"h{i}"], transB=1))
        x = f"h{i}"
        if i < len(w.layers) - 1:
            op = {"tanh": "Tanh", "relu": "Relu", "elu": "Elu"}[w.activation]
            nodes.append(helper.make_node(op, [x], [f"a{i}"]))
            x = f"a{i}"
    nodes.append(helper.make_node("Clip", [x, "act_lo", "act_hi"], ["action"]))
    n_out = w.layers[-1][0].shape[0]
    graph = helper.make_graph(
        nodes, "slider_policy",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", d])],
        [helper.make_tensor_value_info("action", TensorProto.FLOAT, ["batch", n_out])],
        inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)], producer_name="slider-stack")
    model.ir_version = 8
    for k, v in meta.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = k, json.dumps(v)
    onnx.checker.check_model(model)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    onnx.save(model, str(path))
    return path

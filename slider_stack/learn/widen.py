"""Start a policy with more inputs or outputs from an exported one: ``slider train --init FILE.onnx``.

A report policy (10 joint actions, 3 state frames) becomes the starting point of an issue-21 policy (more
frames, a step frequency and stiffness outputs) that at first acts exactly as it did: each observation entry the
two specs share by name (``frame0.quat``, ``v_ref``, ``clock``...) keeps its weights and normalisation, new ones
get zero weights; the joint actions keep their rows, a new output gets zero weights and the bias that decodes to
what the old policy had fixed (its clock's frequency, stiffness factor 1). The value function starts afresh.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from slider_stack.learn.export import PolicyWeights
from slider_stack.learn.runtime import OnnxPolicy
from slider_stack.policy.spec import KP_FACTOR, STEP_FREQUENCY, PolicySpec


def onnx_weights(path: str) -> tuple[PolicyWeights, PolicySpec]:
    """The weights and spec of an exported policy (the graph ``learn.export.to_onnx`` writes)."""
    import onnx
    from onnx import numpy_helper

    spec = OnnxPolicy(path).spec
    model = onnx.load(path)
    t = {i.name: numpy_helper.to_array(i) for i in model.graph.initializer}
    ops = [n.op_type for n in model.graph.node if n.op_type in ("Elu", "Tanh", "Relu")]
    n_layers = sum(1 for k in t if k.startswith("W"))
    inv = t["obs_inv_std"].astype(np.float64)
    w = PolicyWeights(obs_mean=t["obs_mean"], obs_var=(1.0 / inv**2).astype(np.float32), obs_clip=float(t["obs_hi"]),
                      obs_eps=0.0, layers=tuple((t[f"W{i}"], t[f"b{i}"]) for i in range(n_layers)),
                      activation=ops[0].lower() if ops else "tanh")
    return w, spec


def widen(old: PolicyWeights, old_spec: PolicySpec, new_spec: PolicySpec) -> PolicyWeights:
    """``old``'s weights for ``new_spec``'s observation and outputs (see the module docstring)."""
    if tuple(old_spec.joint_names) != tuple(new_spec.joint_names) or old_spec.extra_outputs:
        raise ValueError("--init FILE.onnx: a policy of the same joints without extra outputs is needed")
    if not np.allclose(old_spec.kp, new_spec.kp) or not np.allclose(old_spec.kd, new_spec.kd):
        raise ValueError("--init FILE.onnx: the policy was trained with other nominal gains than this config's")
    if old_spec.action_scale != new_spec.action_scale or old_spec.lock_to_slides != new_spec.lock_to_slides:
        raise ValueError("--init FILE.onnx: the policy's action scales differ from this config's")
    d = new_spec.obs_size
    mean, var = np.zeros(d, np.float32), np.ones(d, np.float32)
    w0_old, b0 = old.layers[0]
    w0 = np.zeros((w0_old.shape[0], d), np.float32)
    by_name = {e.name: e for e in old_spec.observation}
    for e in new_spec.observation:
        o = by_name.get(e.name)
        if o is None:
            continue
        w0[:, e.start:e.stop] = w0_old[:, o.start:o.stop]
        mean[e.start:e.stop] = old.obs_mean[o.start:o.stop]
        var[e.start:e.stop] = old.obs_var[o.start:o.stop]
    wl_old, bl_old = old.layers[-1]
    n = len(new_spec.joint_names)
    wl = np.zeros((new_spec.action_size, wl_old.shape[1]), np.float32)
    bl = np.zeros(new_spec.action_size, np.float32)
    wl[:n], bl[:n] = wl_old, bl_old
    for e in new_spec.extra_outputs:
        value = 1.0 / old_spec.clock_period_s if e.name == STEP_FREQUENCY else 1.0
        if not (e.name == STEP_FREQUENCY or e.name.startswith(KP_FACTOR)):
            raise ValueError(f"--init FILE.onnx: no starting value for output {e.name!r}")
        if not e.lower <= value <= e.upper:
            raise ValueError(f"--init FILE.onnx: {e.name} {value:g} is outside the config's band "
                             f"[{e.lower:g}, {e.upper:g}]")
        bl[e.start] = (value - e.offset) / e.scale if e.scale else 0.0
    layers = ((w0, b0),) + tuple(old.layers[1:-1]) + ((wl, bl),)
    return PolicyWeights(mean, var, old.obs_clip, old.obs_eps, layers, old.activation)


def load_into(model: Any, venv: Any, w: PolicyWeights) -> None:
    """Write policy weights and observation normalisation into an SB3 PPO MlpPolicy and its VecNormalize."""
    import torch

    pol = model.policy
    linear = [m for m in pol.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)] + [pol.action_net]
    if len(linear) != len(w.layers) or any(m.weight.shape != wt.shape for m, (wt, _) in zip(linear, w.layers)):
        raise ValueError("--init FILE.onnx: its network's layer sizes differ from this config's ppo.net_arch")
    with torch.no_grad():
        for m, (wt, b) in zip(linear, w.layers):
            m.weight.copy_(torch.from_numpy(np.asarray(wt, np.float32)))
            m.bias.copy_(torch.from_numpy(np.asarray(b, np.float32)))
    venv.obs_rms.mean = w.obs_mean.astype(np.float64)
    venv.obs_rms.var = w.obs_var.astype(np.float64) - venv.epsilon
    venv.obs_rms.count = 1e6  # the statistics of a trained policy's states, not a fresh guess

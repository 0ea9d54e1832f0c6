"""PolicySpec through real ONNX files: round trip, missing and mismatched fields, versions, upgrade, gains."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import onnx
import pytest

from slider_stack.learn.export import PolicyWeights, to_onnx
from slider_stack.learn.runtime import OnnxPolicy
from slider_stack.policy.spec import (SPEC_VERSION, build_spec, check_gains, check_robot,
                                      controller_gains, spec_from_env)
from slider_stack.policy.upgrade import upgrade_file
from slider_stack.robot import description as D
from slider_stack.sim.config import task_preset

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ("policies/walk.onnx", "policies/climb.onnx")


def weights(d: int = 97) -> PolicyWeights:
    rng = np.random.default_rng(0)
    return PolicyWeights(np.zeros(d, np.float32), np.ones(d, np.float32), 5.0, 1e-8,
                         ((rng.normal(0, 0.1, (10, d)).astype(np.float32), np.zeros(10, np.float32)),), "tanh")


def write_meta(path: Path, meta: dict) -> None:
    """Rewrite a file's metadata (the graph kept), as a hand-edited or broken file would be."""
    model = onnx.load(str(path))
    del model.metadata_props[:]
    for k, v in meta.items():
        e = model.metadata_props.add()
        e.key, e.value = k, json.dumps(v)
    onnx.save(model, str(path))


@pytest.fixture()
def spec_file(tmp_path):
    desc = D.default()
    spec = spec_from_env(replace(task_preset("walk"), history=3), desc)
    return to_onnx(weights(), tmp_path / "p.onnx", spec=spec), spec


def test_spec_round_trips_through_a_real_onnx_file(spec_file):
    path, spec = spec_file
    back = OnnxPolicy(path).spec
    assert back == spec
    assert back.version == SPEC_VERSION and back.obs_size == 97 and back.action_size == 10
    assert back.observation[0].name == "frame0.quat" and back.observation[-1].name == "clock"
    assert back.observation[-1].stop == 97 and back.extra_outputs == () and back.recurrent_state == ()
    # the trained gains are the simulator's joint-space actuator gains (slide: motor kp / ratio^2)
    assert back.kp[2] == pytest.approx(D.default().motor("right_slide").kp / D.default().slide_ratio ** 2)


def test_a_missing_field_is_named(spec_file):
    path, spec = spec_file
    meta = OnnxPolicy(path).metadata
    raw = dict(meta["policy_spec"])
    del raw["kd"]
    write_meta(path, {**meta, "policy_spec": raw})
    with pytest.raises(ValueError, match="policy spec kd: missing"):
        OnnxPolicy(path).spec
    write_meta(path, {k: v for k, v in meta.items() if k != "policy_spec"})
    with pytest.raises(ValueError, match="'policy_spec' missing.*slider policy upgrade"):
        OnnxPolicy(path).spec


def test_a_mismatched_or_mistyped_field_is_named(spec_file):
    path, spec = spec_file
    meta = OnnxPolicy(path).metadata
    write_meta(path, {**meta, "history": 2})  # the flat key older readers use disagrees with the spec
    with pytest.raises(ValueError, match="'history' is 2, its policy spec says 3"):
        OnnxPolicy(path).spec
    bad = dict(meta["policy_spec"], action_scale=[0.3] * 9)
    write_meta(path, {**meta, "policy_spec": bad})
    with pytest.raises(ValueError, match="policy spec action_scale: 10 finite values"):
        OnnxPolicy(path).spec
    bad = dict(meta["policy_spec"], history="3")
    write_meta(path, {**meta, "policy_spec": bad})
    with pytest.raises(ValueError, match="policy spec history: an integer expected"):
        OnnxPolicy(path).spec
    bad = dict(meta["policy_spec"], surprise=1)
    write_meta(path, {**meta, "policy_spec": bad})
    with pytest.raises(ValueError, match="policy spec surprise: unknown field"):
        OnnxPolicy(path).spec
    obs = [dict(e) for e in meta["policy_spec"]["observation"]]
    obs[3]["unit"] = "deg"
    write_meta(path, {**meta, "policy_spec": dict(meta["policy_spec"], observation=obs)})
    with pytest.raises(ValueError, match=r"policy spec observation\[3\]"):
        OnnxPolicy(path).spec


def test_a_future_version_is_refused_clearly(spec_file):
    path, _ = spec_file
    meta = OnnxPolicy(path).metadata
    write_meta(path, {**meta, "policy_spec": dict(meta["policy_spec"], version=SPEC_VERSION + 1)})
    with pytest.raises(ValueError, match=f"version {SPEC_VERSION + 1} is newer than this slider-stack reads"):
        OnnxPolicy(path).spec


def test_export_refuses_a_spec_that_does_not_fit_the_weights(tmp_path):
    spec = build_spec(D.default(), action_scale=[0.3] * 10, history=2, gait_period_s=0.8, lock_to_slides=False,
                      task="walk")
    with pytest.raises(ValueError, match="obs_size/action_size"):
        to_onnx(weights(97), tmp_path / "p.onnx", spec=spec)


def test_upgrade_writes_the_spec_and_keeps_the_weights(tmp_path):
    old = tmp_path / "old.onnx"
    to_onnx(weights(), old)  # a bare graph: no metadata at all
    legacy = {"joint_names": list(D.default().joint_names), "nominal_pose": list(D.default().nominal_pose),
              "action_scale": [0.3, 0.6, 0.1, 0.3, 0.3] * 2, "lock_to_slides": False, "history": 3,
              "gait_period_s": 0.8, "policy_rate_hz": 50.0, "kp_scale": 1.0, "kd_scale": 1.0, "task": "walk"}
    write_meta(old, legacy)  # what the training runner wrote before the spec
    with pytest.raises(ValueError, match="policy_spec"):
        OnnxPolicy(old).spec
    before = onnx.load(str(old))
    new = tmp_path / "new.onnx"
    spec, changed = upgrade_file(old, new)
    after = onnx.load(str(new))
    assert changed and OnnxPolicy(new).spec == spec
    assert [i.name for i in after.graph.initializer] == [i.name for i in before.graph.initializer]
    for a, b in zip(before.graph.initializer, after.graph.initializer):
        assert a.SerializeToString() == b.SerializeToString()
    assert after.graph.node == before.graph.node
    assert spec.action_scale == tuple(legacy["action_scale"]) and spec.clock_period_s == 0.8
    assert upgrade_file(new)[1] is False  # already upgraded: left alone


def test_upgrade_refuses_metadata_it_cannot_read(tmp_path):
    old = tmp_path / "old.onnx"
    to_onnx(weights(), old)
    write_meta(old, {"action_scale": [0.3] * 10, "gait_period_s": 0.8})
    with pytest.raises(ValueError, match="'history' missing"):
        upgrade_file(old)


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_policies_load_through_the_spec(name):
    pol = OnnxPolicy(ROOT / name)
    spec = pol.spec
    assert spec.obs_size == pol.obs_size == 97 and spec.history == 3 and spec.clock_period_s == 0.8
    check_robot(spec, D.default(), name)
    check_gains(spec, *controller_gains(D.default()), source=name)
    # the shipped files carry their sidecar's gain scales (all 1): the spec's gains are the robot's
    assert spec.kp == controller_gains(D.default())[0]


def test_a_controller_gain_mismatch_is_refused_naming_joint_and_field(spec_file, tmp_path):
    path, spec = spec_file
    desc = D.default()
    check_gains(spec, *controller_gains(desc))  # the description's own gains pass
    soft = desc.with_overrides(motors=tuple(replace(m, kd=m.kd * 0.5) if m.name == "left_pitch" else m
                                            for m in desc.motors))
    with pytest.raises(ValueError, match="left_hip_pitch kd is .* in the controller, the policy was trained with"):
        check_gains(spec, *controller_gains(soft))
    kp, kd = controller_gains(desc)
    with pytest.raises(ValueError, match="right_slide kp"):
        check_gains(spec, kp[:2] + (kp[2] * 1.01,) + kp[3:], kd)


def test_the_policy_node_refuses_a_policy_trained_at_other_gains(tmp_path, domain, spawn):
    """Deploy-time check: a policy trained with kp_scale 0.8 on a robot whose controller sends the description's
    gains does not configure."""
    cfg = task_preset("walk")
    cfg = replace(cfg, action=replace(cfg.action, kp_scale=0.8))
    path = to_onnx(weights(), tmp_path / "soft.onnx", spec=spec_from_env(cfg, D.default()))
    proc = spawn("policy", json.dumps({"policy": str(path)}))
    out = proc.communicate(timeout=60)[0].decode()
    assert proc.returncode == 1
    assert "right_hip_roll kp is" in out and "in the controller, the policy was trained with" in out


def test_shipped_sidecar_gain_scales_match(tmp_path):
    """The upgrade read each shipped policy's gain scales from its sidecar .json."""
    for name in SHIPPED:
        side = json.loads((ROOT / name).with_suffix(".json").read_text())
        act = side["config"]["env"]["action"]
        copy = tmp_path / Path(name).name
        shutil.copy(ROOT / name, copy)
        cfg = replace(task_preset(side["config"]["env"]["task"]), history=3)
        cfg = replace(cfg, action=replace(cfg.action, **{k: act[k] for k in ("kp_scale", "kd_scale",
                                                                             "hip_pitch_kp_scale",
                                                                             "slide_kd_scale")}))
        assert OnnxPolicy(copy).spec.kp == spec_from_env(cfg, D.default()).kp

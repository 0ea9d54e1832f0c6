"""The one config loader: types, ranges, did-you-mean, `extends`; and every loader of the stack refuses a
misspelt key naming the file and the dotted key."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import pytest

from slider_stack import config as C
from slider_stack.robot import description as D


@dataclass(frozen=True)
class _Inner:
    kp: float = 1.0
    can_id: int = field(default=1, metadata=C.bounds(ge=1, le=255))


@dataclass(frozen=True)
class _Outer:
    name: str
    inner: _Inner = _Inner()
    mode: Literal["a", "b"] = "a"
    values: tuple[float, ...] = ()
    by_name: dict[str, _Inner] = field(default_factory=dict)


@pytest.mark.parametrize("raw, key, reason", [
    ({"name": "x", "inner": {"kpp": 1.0}}, "inner.kpp", "unknown key (did you mean 'kp'?)"),
    ({"name": "x", "inner": {"can_id": True}}, "inner.can_id", "must be an integer, got True"),
    ({"name": "x", "inner": {"can_id": 256}}, "inner.can_id", "must be >= 1 and <= 255, got 256"),
    ({"name": "x", "inner": {"kp": True}}, "inner.kp", "must be a number, got True"),
    ({"name": "x", "inner": {"kp": float("inf")}}, "inner.kp", "must be finite"),
    ({}, "name", "missing"),
    ({"name": "x", "mode": "c"}, "mode", "must be one of 'a', 'b'"),
    ({"name": "x", "values": [1.0, True]}, "values[1]", "must be a number"),
    ({"name": "x", "by_name": {"m1": {"k": 1}}}, "by_name.m1.k", "unknown key"),
])
def test_parse_refuses_naming_source_and_key(raw: dict, key: str, reason: str) -> None:
    with pytest.raises(C.ConfigError) as e:
        C.parse(_Outer, raw, "f.toml")
    assert (e.value.source, e.value.key) == ("f.toml", key) and reason in e.value.reason
    assert str(e.value).startswith(f"f.toml: {key}: ")


def test_parse_converts_and_merges_over_a_base() -> None:
    out = C.parse(_Outer, {"name": "y", "inner": {"can_id": 3}, "values": [1, 2]},
                  base=_Outer("x", _Inner(2.0, 5), "b"))
    assert out == _Outer("y", _Inner(2.0, 3), "b", (1.0, 2.0))


def test_extends_merges_tables_and_named_lists(tmp_path: Path) -> None:
    (tmp_path / "base.yaml").write_text("a: {x: 1, y: 2}\nnodes:\n  - {name: n1, kind: k, params: {p: 1, q: 2}}\n"
                                        "  - {name: n2, kind: k}\n")
    (tmp_path / "child.yaml").write_text("extends: base.yaml\na: {y: 3}\nnodes:\n  - {name: n1, params: {q: 5}}\n"
                                         "  - {name: n2, drop: true}\n  - {name: n3, kind: k}\n")
    assert C.read(tmp_path / "child.yaml", by_name=("nodes",)) == {
        "a": {"x": 1, "y": 3},
        "nodes": [{"name": "n1", "kind": "k", "params": {"p": 1, "q": 5}}, {"name": "n3", "kind": "k"}]}
    # other lists (a training config's curriculum stages) are replaced whole
    assert C.read(tmp_path / "child.yaml")["nodes"][0] == {"name": "n1", "params": {"q": 5}}
    (tmp_path / "loop.yaml").write_text("extends: loop.yaml\n")
    with pytest.raises(C.ConfigError, match="cycle"):
        C.read(tmp_path / "loop.yaml")
    (tmp_path / "bad.yaml").write_text("extends: base.yaml\nnodes:\n  - {name: nx, drop: true}\n")
    with pytest.raises(C.ConfigError, match=r"nodes\[nx\]: drops an entry"):
        C.read(tmp_path / "bad.yaml", by_name=("nodes",))


def test_a_closed_list_changes_entries_by_name_and_refuses_a_new_one(tmp_path: Path) -> None:
    (tmp_path / "base.yaml").write_text("motors:\n  - {name: m1, kp: 1, kd: 2}\n  - {name: m2, kp: 3}\n")
    (tmp_path / "child.yaml").write_text("extends: base.yaml\nmotors:\n  - {name: m2, kp: 4}\n")
    assert C.read(tmp_path / "child.yaml", by_name=("motors",), closed=("motors",)) == {
        "motors": [{"name": "m1", "kp": 1, "kd": 2}, {"name": "m2", "kp": 4}]}  # order and the rest kept
    (tmp_path / "bad.yaml").write_text("extends: base.yaml\nmotors:\n  - {name: m3, kp: 4}\n")
    assert len(C.read(tmp_path / "bad.yaml", by_name=("motors",))["motors"]) == 3  # open: appended
    with pytest.raises(C.ConfigError, match=r"motors\[m3\]: no such entry to change") as e:
        C.read(tmp_path / "bad.yaml", by_name=("motors",), closed=("motors",))
    assert e.value.source == str(tmp_path / "bad.yaml")


def test_unset_takes_a_parents_key_back_to_its_default(tmp_path: Path) -> None:
    (tmp_path / "p.toml").write_text("[ppo]\nreset_log_std = -1.8\nn_epochs = 3\n")
    (tmp_path / "c.toml").write_text('extends = "p.toml"\nunset = ["ppo.reset_log_std"]\n')
    assert C.read(tmp_path / "c.toml") == {"ppo": {"n_epochs": 3}}
    (tmp_path / "bad.toml").write_text('extends = "p.toml"\nunset = ["ppo.reset_log_st"]\n')
    with pytest.raises(C.ConfigError, match="unset: 'ppo.reset_log_st' is not set"):
        C.read(tmp_path / "bad.toml")


def test_a_directory_is_refused_by_name(tmp_path: Path) -> None:
    with pytest.raises(C.ConfigError, match="is a directory"):
        C.read(tmp_path)


# ------------------------------------------------------------------ every loader, a misspelt key in a file

def _description(tmp_path: Path, old: str, new: str) -> Path:
    text = D.default_path().read_text()
    assert old in text
    p = tmp_path / "robot.toml"
    p.write_text(text.replace(old, new, 1))
    return p


def _write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _robot_top(tmp_path: Path) -> tuple:
    p = _description(tmp_path, "slide_ratio = 0.0085", "torso_masss = 3.0\nslide_ratio = 0.0085")
    return (lambda: D.load(p)), str(p), "torso_masss"


def _robot_joint(tmp_path: Path) -> tuple:
    p = _description(tmp_path, 'name = "right_hip_roll"\n', 'name = "right_hip_roll"\nfited = {kp = 10.0}\n')
    return (lambda: D.load(p)), str(p), "joints[right_hip_roll].fited"


def _robot_can_id(tmp_path: Path) -> tuple:
    p = _description(tmp_path, "can_id = 2\n", "can_id = true\n")
    return (lambda: D.load(p)), str(p), "motors[right_pitch].can_id"


def _overlay(tmp_path: Path) -> tuple:
    p = _write(tmp_path, "overlay.toml", '[[motors]]\nname = "right_pitch"\nkpp = 60.0\n')
    return (lambda: D.load(overlay=p)), str(p), "motors[right_pitch].kpp"


def _graph(tmp_path: Path) -> tuple:
    from slider_stack.graph.launch import load_graph

    p = _write(tmp_path, "g.yaml", "nodes:\n  - {name: a, kind: talker, parms: {rate_hz: 5}}\n")
    return (lambda: load_graph(p)), str(p), "nodes[a].parms"


def _graph_extends(tmp_path: Path) -> tuple:
    from slider_stack.graph.launch import load_graph

    _write(tmp_path, "base.yaml", "nodes:\n  - {name: a, kind: talker}\n")
    p = _write(tmp_path, "child.yaml", "extends: base.yaml\nnodes:\n  - {name: a, stop_ordr: 3}\n")
    return (lambda: load_graph(p)), str(p), "nodes[a].stop_ordr"


def _train(tmp_path: Path) -> tuple:
    from slider_stack.learn import config as LC

    p = _write(tmp_path, "t.toml", "[ppo]\nlearning_rat = 1e-3\n")
    return (lambda: LC.load(p)), str(p), "ppo.learning_rat"


def _train_env(tmp_path: Path) -> tuple:
    from slider_stack.learn import config as LC

    p = _write(tmp_path, "t.toml", "[env.reward]\nvelocity = 1.0\n")
    return (lambda: LC.load(p)), str(p), "env.reward.velocity"


def _train_extends(tmp_path: Path) -> tuple:
    from slider_stack.learn import config as LC

    _write(tmp_path, "parent.toml", "[train]\nnum_envs = 8\n")
    p = _write(tmp_path, "child.toml", 'extends = "parent.toml"\n[train]\nnum_env = 4\n')
    return (lambda: LC.load(p)), str(p), "train.num_env"


def _from_file(tmp_path: Path, text: str, build):  # noqa: ANN001, ANN202
    p = _write(tmp_path, "c.yaml", text)
    return (lambda: build(C.read(p), str(p))), str(p)


def _bus(tmp_path: Path) -> tuple:
    from slider_stack.hardware.can.bus import BusConfig

    return (*_from_file(tmp_path, "interface: virtual\nchanel: x\n", BusConfig.from_dict), "chanel")


def _controller(tmp_path: Path) -> tuple:
    from slider_stack.hardware.can.controller import ControllerConfig

    return (*_from_file(tmp_path, "safety: {watchdog: 0.5}\n", ControllerConfig.from_dict), "safety.watchdog")


def _safety(tmp_path: Path) -> tuple:
    from slider_stack.hardware.can.safety import SafetyConfig

    return (*_from_file(tmp_path, "stale_period: 3\n", SafetyConfig.from_dict), "stale_period")


def _twin(tmp_path: Path) -> tuple:
    from slider_stack.twin.plant import TwinConfig

    return (*_from_file(tmp_path, "imu_noize: false\n", TwinConfig.from_dict), "imu_noize")


def _serial(tmp_path: Path) -> tuple:
    from slider_stack.hardware.imu.serial_reader import SerialConfig

    return (*_from_file(tmp_path, "bauds: 9600\n", SerialConfig.from_mapping), "bauds")


def _estimator(tmp_path: Path) -> tuple:
    from slider_stack.nodes.estimator import estimator_config

    return (*_from_file(tmp_path, "kalman: {acel_noise: 0.2}\n", estimator_config), "kalman.acel_noise")


def _env(tmp_path: Path) -> tuple:
    from slider_stack.sim.config import EnvConfig

    return (*_from_file(tmp_path, "randomisation: {frction: [0.5, 1.0]}\n",
                        lambda raw, src: EnvConfig.from_dict(raw, source=src)), "env.randomisation.frction")


def _node_params(tmp_path: Path) -> tuple:
    from slider_stack.graph import params as P
    from slider_stack.nodes.motor_controller import MotorControllerParams

    build = lambda raw, src: P.parse(MotorControllerParams, raw, src)  # noqa: E731
    return (*_from_file(tmp_path, "joint_spac: true\n", build), "joint_spac")


def _calibration(tmp_path: Path) -> tuple:
    from slider_stack.bringup.overlay import write_calibration

    offsets = {m.name: m.zero_offset for m in D.default().motors}
    p = write_calibration(tmp_path / "cal.toml", offsets, {"hung_readings": offsets, "methods": {}})
    p.write_text(p.read_text().replace('name = "left_pitch"\nzero_offset', 'name = "left_pitch"\nzero_offest'))
    return (lambda: D.load(p)), str(p), "motors[left_pitch].zero_offest"  # slider --robot CALIBRATION


def _calibration_record(tmp_path: Path) -> tuple:
    from slider_stack.bringup.overlay import load_calibration, record_path, write_calibration

    offsets = {m.name: m.zero_offset for m in D.default().motors}
    p = write_calibration(tmp_path / "cal.toml", offsets, {"hung_readings": offsets, "methods": {}})
    rec = record_path(p)
    rec.write_text(rec.read_text().replace('"left_pitch"', '"left_pich"', 1))
    return (lambda: load_calibration(p)), str(rec), "hung_readings.left_pich"


def _bringup(tmp_path: Path) -> tuple:
    from slider_stack.bringup.config import BringupConfig

    return (*_from_file(tmp_path, "limits: {AK10-9: {home_sped: 0.5}}\n", BringupConfig.from_dict),
            "limits.AK10-9.home_sped")


def _miswiring(tmp_path: Path) -> tuple:
    from slider_stack.twin.miswiring import Miswiring

    return (*_from_file(tmp_path, "stop_eror: {right_hip_pitch: [0.0, 0.01]}\n", Miswiring.from_dict), "stop_eror")


LOADERS = [_robot_top, _robot_joint, _robot_can_id, _overlay, _graph, _graph_extends, _train, _train_env,
           _train_extends, _bus, _controller, _safety, _twin, _serial, _estimator, _env, _node_params,
           _calibration, _calibration_record, _bringup, _miswiring]


@pytest.mark.parametrize("loader", LOADERS, ids=[f.__name__.lstrip("_") for f in LOADERS])
def test_every_loader_refuses_a_broken_key_naming_file_and_key(tmp_path: Path, loader) -> None:  # noqa: ANN001
    call, path, key = loader(tmp_path)
    with pytest.raises(C.ConfigError) as e:
        call()
    assert path in e.value.source and e.value.key == key, str(e.value)
    assert str(e.value).startswith(f"{e.value.source}: {key}: ")

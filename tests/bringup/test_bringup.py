"""Bring-up on the twin as a miswired robot: calibration against hidden offsets and stop errors, every fault named
and the robot not enabled, bounds held, the rotor turn of a power cycle caught, the calibrated walk.

Bring-up sees only the motors' replies, the IMU and the operator (a person watching the twin); the tests read
the twin's truth to judge it. The lockstep clock is the plant's: no wall-clock assertions.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from slider_stack.bringup import core as C
from slider_stack.bringup.config import BringupConfig
from slider_stack.bringup.io import LockstepIO
from slider_stack.bringup.log import BringupLog, read_log
from slider_stack.bringup.operator import TwinOperator
from slider_stack.bringup.overlay import load_calibration, robot_path, write_calibration
from slider_stack.bringup.session import BringupAbort, Refused, Session, calibrate, check, scan, stand
from slider_stack.robot import description as D
from slider_stack.twin import miswiring as M
from slider_stack.twin.plant import TwinConfig, TwinPlant

DESC = D.default()
CFG = BringupConfig()


class Truth:
    """The test's view of the twin (never bring-up's): how far past its limits a joint went, the largest motor
    torque applied, the most motors enabled at once."""

    def __init__(self) -> None:
        self.excursion = 0.0
        self.torque = np.zeros(len(DESC.motors))
        self.enabled = 0

    def __call__(self, plant: TwinPlant) -> None:
        q = plant.joint_state()[0]
        lo, hi = np.array(DESC.joint_lower), np.array(DESC.joint_upper)
        self.excursion = max(self.excursion, float(np.max(np.maximum(lo - q, q - hi))))
        self.torque = np.maximum(self.torque, np.abs(plant.motor_torques()))
        self.enabled = max(self.enabled, sum(m.enabled for m in plant.motors))


def rig(mw: M.Miswiring, desc: D.RobotDescription = DESC, cfg: BringupConfig = CFG, log: BringupLog | None = None,
        **operator: object) -> tuple[Session, TwinPlant, Truth]:
    plant = TwinPlant(DESC, TwinConfig(), mw)
    truth = Truth()
    s = Session(LockstepIO(plant, truth), desc, cfg, TwinOperator(plant, **operator), log)
    return s, plant, truth


def hidden_error(desc_offsets: dict[str, float], mw: M.Miswiring) -> dict[str, float]:
    """Calibrated offset minus the build's true one, per motor (rad at the motor)."""
    return {m.name: desc_offsets[m.name] - (m.zero_offset + mw.offset(m)) for m in DESC.motors}


def torque_limits() -> np.ndarray:
    return np.array([CFG.model_limits(m).torque_nm for m in DESC.motors])


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    """One build (seed 1) calibrated once, its overlay written; shared by the tests that need a calibration."""
    mw = M.draw(DESC, 1)
    log_path = tmp_path_factory.mktemp("bringup") / "calibrate.mcap"
    s, plant, truth = rig(mw, log=BringupLog(log_path))
    out = calibrate(s)
    s.log.close()
    path = write_calibration(tmp_path_factory.mktemp("cal") / "calibration.toml", out["offsets"], out["record"])
    return {"mw": mw, "out": out, "path": path, "session": s, "truth": truth, "log": log_path}


def test_calibration_recovers_hidden_offsets_within_bounds(calibrated: dict) -> None:
    err = hidden_error(calibrated["out"]["offsets"], calibrated["mw"])
    assert max(abs(e) for e in err.values()) < 0.01, err
    s, truth = calibrated["session"], calibrated["truth"]
    assert truth.excursion < 0.05  # the hips homed against stops that sit off their limits
    assert truth.enabled == 1  # calibration moves one motor at a time
    assert np.all(np.array(list(s.max_torque.values())) <= torque_limits() + 1e-9)
    assert np.all(truth.torque <= torque_limits() * 1.05)  # applied between ticks, at the changing state
    topics = {t for t, _ in read_log(calibrated["log"])}
    assert topics == {"/bringup/ticks", "/bringup/events"}


def test_overlay_is_a_plain_description_overlay(calibrated: dict) -> None:
    desc, record = load_calibration(calibrated["path"])
    text = Path(calibrated["path"]).read_text()
    assert "[[motors]]" in text and "zero_offset" in text and "[bringup" not in text
    for m in desc.motors:
        assert m.zero_offset == pytest.approx(calibrated["out"]["offsets"][m.name], abs=1e-6)
    assert set(record["hung_readings"]) == set(DESC.motor_names)
    merged = D.load(robot_path(calibrated["path"]))  # the whole description, for slider --robot FILE
    assert merged == desc


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(10))
def test_calibration_ten_seeds(seed: int) -> None:
    mw = M.draw(DESC, 100 + seed)
    s, _, truth = rig(mw)
    err = hidden_error(calibrate(s)["offsets"], mw)
    assert max(abs(e) for e in err.values()) < 0.01, err
    assert truth.excursion < 0.05
    assert np.all(np.array(list(s.max_torque.values())) <= torque_limits() + 1e-9)


def test_walk_with_overlay_walks_and_without_it_does_not(calibrated: dict) -> None:
    from slider_stack.twin.lockstep import LockstepConfig, run

    mw = calibrated["mw"]
    build = {"offsets": dict(mw.offsets), "stop_error": {k: list(v) for k, v in mw.stop_error.items()}}
    cfg = LockstepConfig(seconds=3.0, vx=0.5, replies="codec", miswiring=build)
    with_overlay = run("policies/walk.onnx", replace(cfg, overlay=str(calibrated["path"])))
    without = run("policies/walk.onnx", replace(cfg, seconds=1.0))
    assert with_overlay["falls"] == 0 and with_overlay["released"]
    assert with_overlay["distance_m"] >= 0.8 * 0.5 * 3.0
    # the shipped offsets hold the crooked stance the hidden offsets make: the harness never lets it go
    assert without["falls"] == 1 or not without["released"]


def _never_enabled(plant: TwinPlant) -> bool:
    return all("enable" not in [k for _, k in m.history] for m in plant.motors)


def test_silent_motor_named_nothing_enabled() -> None:
    s, plant, _ = rig(M.draw(DESC, 2, silent=("left_pitch",)))
    with pytest.raises(Refused) as e:
        calibrate(s)
    assert [(f.kind, f.motor) for f in e.value.findings] == [("missing", "left_pitch")]
    assert _never_enabled(plant)


def test_wrong_model_named_nothing_enabled() -> None:
    s, plant, _ = rig(M.draw(DESC, 3, reply_length={"right_pitch": 6}, firmware={"right_pitch": "v1.1"}))
    out = scan(s)
    assert [(f["kind"], f["motor"]) for f in out["findings"]] == [("reply_length", "right_pitch")]
    assert "6 bytes" in out["findings"][0]["message"]
    with pytest.raises(Refused):
        calibrate(s)
    assert _never_enabled(plant)


def test_reversed_motor_named_full_robot_not_enabled() -> None:
    s, plant, truth = rig(M.draw(DESC, 4, reversed=("right_pitch",)))
    with pytest.raises(Refused) as e:
        calibrate(s)
    assert ("reversed", "right_pitch") in [(f.kind, f.motor) for f in e.value.findings]
    assert truth.enabled <= 1 and not any(m.enabled for m in plant.motors)
    assert truth.excursion < 0.05


def test_swapped_ids_named_full_robot_not_enabled() -> None:
    s, plant, truth = rig(M.draw(DESC, 5, swapped=("right_roll", "right_pitch")))
    with pytest.raises(Refused) as e:
        calibrate(s)
    named = {f.motor for f in e.value.findings}
    assert "right_pitch" in named  # its id drives the roll, which the jig holds
    assert truth.enabled <= 1 and not any(m.enabled for m in plant.motors)


def test_swapped_ids_named_by_the_operator_at_check(calibrated: dict) -> None:
    desc, record = load_calibration(calibrated["path"])
    mw = replace(calibrated["mw"], swapped=("right_foot_inner", "right_foot_outer"))
    s, plant, _ = rig(mw, desc)
    with pytest.raises(Refused) as e:
        check(s, record)
    kinds = {(f.kind, f.motor) for f in e.value.findings}
    assert {"right_foot_inner", "right_foot_outer"} <= {m for _, m in kinds}
    assert not any(m.enabled for m in plant.motors)


def test_power_cycle_shift_detected_and_refused(calibrated: dict) -> None:
    desc, record = load_calibration(calibrated["path"])
    mw = replace(calibrated["mw"], rotor_turns={"right_roll": 1})
    s, plant, _ = rig(mw, desc, accept=False)
    with pytest.raises(Refused) as e:
        check(s, record)
    f = [x for x in e.value.findings if x.motor == "right_roll"]
    assert f and f[0].kind == "turns" and "+1 rotor turn" in f[0].message
    assert _never_enabled(plant)


def test_lost_operator_disables_motors(calibrated: dict) -> None:
    desc, record = load_calibration(calibrated["path"])
    cfg = replace(CFG, operator_timeout_s=0.5)
    s, plant, truth = rig(calibrated["mw"], desc, cfg, lost_after=1)  # walks away before the jig comes off
    with pytest.raises(BringupAbort, match="did not answer"):
        check(s, record)
    assert truth.enabled == len(DESC.motors)  # they were holding when the operator was lost
    assert not any(m.enabled for m in plant.motors)
    assert all(m.history[-1][1] == "disable" for m in plant.motors)


@pytest.mark.slow
def test_stand_after_power_cycle_corrected(calibrated: dict) -> None:
    desc, record = load_calibration(calibrated["path"])
    mw = replace(calibrated["mw"], rotor_turns={"left_pitch": -1})
    s, plant, truth = rig(mw, desc, accept=True)
    out = stand(s, record)
    assert out["ok"] and out["corrections"] == {"left_pitch": pytest.approx(-2 * math.pi / 9)}
    err = hidden_error({m.name: m.zero_offset for m in s.desc.motors}, mw)
    assert max(abs(e) for e in err.values()) < 0.01
    assert out["stand_error"] < 0.1 and out["imu"] == "upright" and plant.falls == 0
    assert truth.excursion < 0.05
    assert np.all(np.array(list(s.max_torque.values())) <= torque_limits() + 1e-9)


# ------------------------------------------------------------------------------------------------ the pure core


def test_homing_core_stalls_only_pushing_and_bounds_travel() -> None:
    p = C.HomingParams(sign=1.0, speed=0.4, kd=3.0, torque_cap=14.0, stall_speed=0.1, stall_s=0.3,
                       max_travel=0.5, timeout_s=10.0)
    st, cmd = C.homing_step(C.HomingState(), 0.0, 0.0, 0.0, 0.01, p)
    assert cmd.kp == 0.0 and cmd.v == pytest.approx(0.4)
    t = 0.0
    while st.phase == "move":  # blocked from the start: the feed-forward rises to its cap, then the stall counts
        t += 0.01
        st, cmd = C.homing_step(st, 0.0, 0.0, t, 0.01, p)
        assert abs(cmd.t) <= 14.0 and cmd.kd * abs(cmd.v) + abs(cmd.t) <= 15.2 + 1e-9
    assert st.phase == "done" and st.stop == 0.0 and t > 0.45
    st2, _ = C.homing_step(replace(C.HomingState(), t0=0.0, start=0.0), 0.6, 0.4, 1.0, 0.01, p)
    assert st2.phase == "failed" and "without meeting a stop" in st2.reason


def test_guard_scales_torque_to_the_limit() -> None:
    cmd, bounded = C.bound_command(C.P.Command(p=1.0, v=0.0, kp=100.0, kd=1.0, t=0.0), 0.0, 0.0, 10.0, 500, 5, 1.0)
    assert bounded and C.command_torque(cmd, 0.0, 0.0) == pytest.approx(10.0)
    same, b2 = C.bound_command(C.P.Command(p=0.01, v=0.0, kp=100.0, kd=1.0, t=0.0), 0.0, 0.0, 10.0, 500, 5, 1.0)
    assert not b2 and same.kp == 100.0


def test_rotor_turn_resolution() -> None:
    roll = DESC.motor("right_roll")  # AK80-80: 0.0785 rad a turn
    turn = 2 * math.pi / 80
    assert C.resolve_turns(roll, 0.101 + turn, 0.1, 0.025).turns == 1
    assert C.resolve_turns(roll, 0.1 + 0.04, 0.1, 0.025).unique is False  # half a turn off: refuse
    assert C.resolve_turns(roll, 0.105, 0.1, 0.025).turns == 0


def test_scan_findings_name_each_mismatch() -> None:
    r = {m.name: C.ProbeReply(m.bus, m.can_id, m.can_id, 8, 0.0, 0) for m in DESC.motors}
    r["left_roll"] = C.ProbeReply("can0", 11, 11, 8, 0.0, 0)  # on the other bus
    replies = [*r.values(), C.ProbeReply("can1", 99, 99, 8)]
    del_ = [x for x in replies if not (x.bus == "can0" and x.probed_id == 3)]  # right_slide silent
    kinds = {(f.kind, f.motor) for f in C.compare_scan(DESC, del_, CFG)}
    assert kinds == {("wrong_bus", "left_roll"), ("extra", "id 99"), ("missing", "right_slide")}


def test_motor_falling_silent_while_enabled_disables_all(calibrated: dict) -> None:
    from slider_stack.hardware.can.emulator import Faults

    desc, record = load_calibration(calibrated["path"])
    s, plant, _ = rig(calibrated["mw"], desc)

    def drill(p: TwinPlant) -> None:  # the slide's connector shakes loose once every motor holds
        if all(m.enabled for m in p.motors):
            p.banks["can0"].set_faults("right_slide", Faults(silent=True))

    s.io.on_step = drill
    with pytest.raises(BringupAbort, match="right_slide .* stopped answering"):
        check(s, record)
    assert not any(m.enabled for m in plant.motors)  # a silent motor still hears its disable frame


def test_walk_graph_runs_the_miswired_build_under_the_calibrated_stack(calibrated: dict, tmp_path: Path) -> None:
    import json

    from slider_stack.twin.node import TwinParams
    from slider_stack.twin.walk import WalkConfig, build_graph

    mw = calibrated["mw"]
    build = json.dumps({"offsets": dict(mw.offsets)})
    robot = str(robot_path(calibrated["path"]))
    twin, stack = build_graph(WalkConfig(robot=robot, miswire=build), tmp_path, [])
    assert twin.robot is None and stack.robot == str(Path(robot).resolve())
    from slider_stack.graph import params as GP

    params = GP.parse(TwinParams, twin.node("twin").params, "twin")
    assert M.Miswiring.from_dict(params.miswiring).offsets == pytest.approx(dict(mw.offsets))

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
from slider_stack.bringup.overlay import load_calibration, write_calibration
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


def test_overlay_is_a_description_through_the_config_loader(calibrated: dict) -> None:
    desc, record = load_calibration(calibrated["path"])
    text = Path(calibrated["path"]).read_text()
    assert "extends = " in text and text.count("[[motors]]") == len(DESC.motors) and "[bringup" not in text
    for m in desc.motors:
        assert m.zero_offset == pytest.approx(calibrated["out"]["offsets"][m.name], abs=1e-6)
    assert set(record["hung_readings"]) == set(DESC.motor_names)
    assert D.load(calibrated["path"]) == desc  # slider --robot FILE loads the overlay as it is
    assert D.load(overlay=calibrated["path"]) == desc  # and it is an overlay of the shipped description
    assert desc.with_overrides(motors=DESC.motors) == DESC  # nothing but the offsets changed


@pytest.mark.parametrize("old, new, key, reason", [
    ("zero_offset = ", "zero_ofset = ", "motors[right_roll].zero_ofset", "did you mean 'zero_offset'"),
    ('name = "right_roll"', 'name = "right_rol"', "motors[right_rol]", "did you mean 'right_roll'"),
    ("zero_offset = ", "zero_offset = 20.0 # ", "motors[right_roll].zero_offset", "position range"),
    ("zero_offset = ", 'zero_offset = "0" # ', "motors[right_roll].zero_offset", "must be a number"),
])
def test_a_broken_overlay_is_refused_naming_file_and_key(tmp_path: Path, old: str, new: str, key: str,
                                                          reason: str) -> None:
    from slider_stack import config as CL

    offsets = {m.name: m.zero_offset + 0.01 for m in DESC.motors}
    p = write_calibration(tmp_path / "cal.toml", offsets, {"hung_readings": offsets, "methods": {}})
    p.write_text(p.read_text().replace(old, new, 1))
    with pytest.raises(CL.ConfigError) as e:
        load_calibration(p)
    assert e.value.source == str(p) and e.value.key == key and reason in e.value.reason, str(e.value)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(10))
def test_calibration_ten_seeds(seed: int) -> None:
    mw = M.draw(DESC, 100 + seed)
    s, _, truth = rig(mw)
    err = hidden_error(calibrate(s)["offsets"], mw)
    assert max(abs(e) for e in err.values()) < 0.01, err
    assert truth.excursion < 0.05
    assert np.all(np.array(list(s.max_torque.values())) <= torque_limits() + 1e-9)


def test_rehearsal_with_overlay_walks_and_without_it_does_not(calibrated: dict, tmp_path: Path) -> None:
    """One seed of `slider bringup rehearse` with the lockstep walk in place of the real-time one."""
    import json

    from slider_stack.twin import rehearse as R
    from slider_stack.twin.lockstep import LockstepConfig, run

    def calibrate(seed: int, overlay: Path) -> dict[str, float]:  # the fixture's calibration of this seed's build
        assert seed == 1
        write_calibration(overlay, calibrated["out"]["offsets"], calibrated["out"]["record"])
        return calibrated["out"]["offsets"]

    def walk(robot: str | None, miswire: str, run_dir: Path) -> dict:
        cfg = LockstepConfig(seconds=3.0 if robot else 1.0, vx=0.5, replies="codec", miswiring=json.loads(miswire),
                             overlay=robot)
        out = run("policies/walk.onnx", cfg)
        return {**out, "commanded_distance_m": cfg.vx * cfg.seconds, "reason": "done"}

    results: list[dict] = []
    summary = R.rehearse(DESC, [1], tmp_path, calibrate, walk, emit=results.append)
    (r,) = results
    assert r["offset_error_max_rad"] < 0.01 and r["offsets_ok"]
    assert r["with_overlay"]["started"] and not r["with_overlay"]["fell"]
    assert r["with_overlay"]["distance_fraction"] >= 0.8 and r["walks_with_overlay"]
    # the shipped offsets hold the crooked stance the hidden offsets make: the harness never lets it go (or it falls)
    assert r["refused_or_fell_without"] and r["ok"]
    assert summary["ok"] and summary["seeds_ok"] == 1 and summary["offset_error_max_rad"] == r["offset_error_max_rad"]
    assert D.load(r["calibration"]) == load_calibration(r["calibration"])[0]

    def refused(seed: int, overlay: Path) -> dict[str, float]:
        raise RuntimeError(f"calibrate seed {seed}: the bus does not match the description")

    failed = R.rehearse(DESC, [1, 2], tmp_path / "f", refused, walk, emit=results.append)
    assert not failed["ok"] and failed["seeds_ok"] == 0 and failed["offset_error_max_rad"] is None
    assert results[-1]["error"].startswith("calibrate seed 2") and "NOT OK" in R.format_result(results[-1])


def test_rehearsal_commands_parse_as_the_cli_and_name_the_overlay(tmp_path: Path) -> None:
    import json

    from slider_stack.twin import rehearse as R
    from slider_stack.cli import build_parser

    mw = R.build(DESC, 7)
    assert mw == M.draw(DESC, 7) and mw.hung and mw.jig  # what `calibrate --twin --miswire-seed 7` draws
    miswire = R.walk_miswire(mw)
    parser = build_parser()
    overlay = tmp_path / "calibration.toml"
    with_args = parser.parse_args(R.walk_argv(str(overlay), miswire, tmp_path / "w", 20.0, 0.5)[3:])
    without = parser.parse_args(R.walk_argv(None, miswire, tmp_path / "wo", 20.0, 0.5)[3:])
    assert with_args.robot == str(overlay) and without.robot is None
    assert with_args.slider_command == "walk" and with_args.json and with_args.seconds == 20.0
    assert not with_args.loop  # slider walk's default graph
    walked = M.Miswiring.from_dict(json.loads(with_args.miswire))
    assert walked.offsets == mw.offsets and walked.stop_error == mw.stop_error and not walked.hung
    cal = parser.parse_args(R.calibrate_argv(7, overlay)[3:])
    assert (cal.step, cal.twin, cal.miswire_seed, cal.operator, cal.calibration) == \
        ("calibrate", True, 7, "twin", str(overlay))


@pytest.mark.parametrize("summary, started, fell, fraction", [
    ({"reason": "done", "falls": 0, "distance_m": 9.0, "commanded_distance_m": 10.0}, True, False, 0.9),
    ({"reason": "the harness did not let go within 30 s (stack not standing)", "falls": 0, "distance_m": None,
      "commanded_distance_m": 0.0}, False, False, 0.0),
    ({"reason": "done", "falls": 1, "distance_m": float("nan"), "commanded_distance_m": 10.0}, True, True, 0.0),
    ({"reason": "error: walk: exit 1 and no JSON result"}, False, False, 0.0),  # neither a walk nor a refusal
])
def test_rehearsal_reads_a_walk_summary(summary: dict, started: bool, fell: bool, fraction: float) -> None:
    from slider_stack.twin import rehearse as R

    out = R.walk_outcome(summary)
    assert (out["started"], out["fell"], out["distance_fraction"]) == (started, fell, fraction)
    ok = R.judge(0.004, out, R.walk_outcome(summary))
    assert ok["walks_with_overlay"] == (started and not fell and fraction >= 0.8)
    assert ok["refused_or_fell_without"] == (out["refused"] or fell)
    assert out["refused"] == summary["reason"].startswith("the harness")
    assert not R.judge(0.011, out, out)["offsets_ok"]


@pytest.mark.slow
def test_rehearse_ten_seeds_real_time() -> None:
    """The acceptance as the lead runs it: `slider bringup rehearse --seeds 10 --json` (about 20 minutes on a
    quiet machine: per seed a lockstep calibration and two real-time walks)."""
    import json
    import subprocess

    from slider_stack.twin.rehearse import slider_argv

    proc = subprocess.run(slider_argv("bringup", "rehearse", "--seeds", "10", "--json"), stdout=subprocess.PIPE,
                          text=True, timeout=3600)
    summary = json.loads(proc.stdout.splitlines()[-1])
    assert summary["offset_error_max_rad"] < 0.01 and summary["seeds_offsets_ok"] == 10, summary
    assert summary["with_overlay"]["walked"] == 10 and summary["with_overlay"]["fell"] == 0, summary
    assert summary["without_overlay"]["walked"] == 0, summary
    assert summary["ok"] and proc.returncode == 0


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
    robot = str(calibrated["path"])
    twin, stack = build_graph(WalkConfig(robot=robot, miswire=build), tmp_path, [])
    assert twin.robot is None and stack.robot == str(Path(robot).resolve())
    from slider_stack.graph import params as GP

    params = GP.parse(TwinParams, twin.node("twin").params, "twin")
    assert M.Miswiring.from_dict(params.miswiring).offsets == pytest.approx(dict(mw.offsets))

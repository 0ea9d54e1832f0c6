"""`slider walk` end to end: the twin and the robot's node graph as processes, the summary, the graph-level drills.

These start eight processes each and need the CPU in real time (20-40 s each; a starved host makes the stack
fault, as it should): they are marked slow. Run them with `python -m pytest tests/twin -m slow`.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from mcap.reader import make_reader

from slider_stack.twin.walk import SUMMARY_KEYS, WalkConfig, json_line, walk


def topics_in(path: Path) -> dict[str, int]:
    """Message count per topic of an MCAP file (it must be readable: the recording survived)."""
    counts: dict[str, int] = {}
    with open(path, "rb") as f:
        for _schema, channel, _message in make_reader(f).iter_messages():
            name = channel.topic.lstrip("/")
            counts[name] = counts.get(name, 0) + 1
    return counts


def node_stats(s: dict, name: str) -> dict:
    """A robot node's stats file of a walk."""
    return json.loads((Path(s["run_dir"]) / "robot" / f"{name}.stats.json").read_text())


@pytest.mark.slow
def test_walk_stands_with_the_zero_policy_records_and_rejects_serial_garbage(tmp_path: Path) -> None:
    rec = tmp_path / "run.mcap"
    cfg = WalkConfig(seconds=4.0, vx=0.5, policy=str(tmp_path / "none.onnx"), record=str(rec),
                     drills=("serial_garbage@0.5~2.5",), run_dir=str(tmp_path / "run"), quiet=True, nodes=True)
    s = walk(cfg)
    line = json.loads(json_line(s))
    assert set(SUMMARY_KEYS) <= set(line)
    assert s["reason"] == "done", s
    assert any("zero-action" in n for n in s["notes"])
    assert s["falls"] == 0 and abs(s["distance_m"]) < 0.2  # the zero policy stands: no drift, no fall
    assert s["commanded_distance_m"] == pytest.approx(2.0, rel=0.25)
    assert s["loop_us_p99"] is not None and s["loop_us_p99"] > 0 and s["missed_deadlines"] is not None
    assert all(code == 0 for code in s["exit_codes"].values()), s["exit_codes"]  # nothing crashed
    assert any(d["fault"] == "serial_garbage" for d in s["drills"])
    assert node_stats(s, "imu")["rejected_lines"] > 10  # garbage counted and dropped, good lines kept flowing
    assert set(s["controller_events"]) <= {"stopped"}, s["controller_events"]  # no fault or watchdog while standing
    topics = topics_in(rec)
    assert topics.get("twin/ground_truth", 0) > 100 and topics.get("motor_states", 0) > 100


@pytest.mark.slow
def test_drill_imu_unplugged_degrades_the_estimate_and_the_watchdog_acts(tmp_path: Path) -> None:
    rec = tmp_path / "run.mcap"
    s = walk(WalkConfig(seconds=4.0, policy=str(tmp_path / "none.onnx"), record=str(rec),
                        drills=("imu_unplugged@0.5~2",), run_dir=str(tmp_path / "run"), quiet=True, nodes=True))
    assert s["estimator_degraded_msgs"] > 0  # the estimate said it was degraded, not fresh
    imu = node_stats(s, "imu")
    assert imu["disconnects"] >= 1 and imu["connects"] >= 2  # unplugged, then found again
    health = node_stats(s, "policy")["estimator_health"]  # the estimator runs in the policy's process
    assert health.get("degraded", 0) + health.get("lost", 0) > 0
    # the policy refuses a degraded state, goals stop, the motor controller's watchdog disables the motors
    assert node_stats(s, "policy")["skipped_stale"] > 0
    assert any("watchdog" in e for e in s["controller_events"]), s["controller_events"]
    twin = json.loads((Path(s["run_dir"]) / "twin" / "twin.stats.json").read_text())["twin"]
    assert not any(twin["motors_enabled"].values())
    assert all(code == 0 for code in s["exit_codes"].values()), s["exit_codes"]
    assert topics_in(rec).get("odom", 0) > 0


@pytest.mark.slow
def test_drill_policy_killed_watchdog_disables_and_recording_survives(tmp_path: Path) -> None:
    rec = tmp_path / "run.mcap"
    s = walk(WalkConfig(seconds=3.0, policy=str(tmp_path / "none.onnx"), record=str(rec),
                        drills=("policy_killed@0.5",), run_dir=str(tmp_path / "run"), quiet=True, nodes=True))
    assert any(d["fault"] == "policy_killed" for d in s["drills"]), s
    assert s["exit_codes"]["policy"] == -9
    assert any("watchdog" in e for e in s["controller_events"]), s["controller_events"]
    twin = json.loads((Path(s["run_dir"]) / "twin" / "twin.stats.json").read_text())["twin"]
    assert not any(twin["motors_enabled"].values())  # the watchdog disabled every motor
    assert topics_in(rec).get("controller_status", 0) > 0


@pytest.mark.slow
def test_drill_motor_silent_through_the_graph_reports_the_motor(tmp_path: Path) -> None:
    s = walk(WalkConfig(seconds=2.0, policy=str(tmp_path / "none.onnx"), drills=("motor_silent:right_slide@0.5",),
                        run_dir=str(tmp_path / "run"), quiet=True))
    mc = node_stats(s, "motor_controller")
    assert mc["mode"] == "error" and "right_slide" in mc["reason"]
    assert not math.isnan(s["commanded_distance_m"])


def test_twin_criterion_by_hand() -> None:
    from slider_stack.twin.evaluate import twin_criterion

    runs = [{"falls": 0, "mean_vx_err_mps": 0.05, "distance_m": 9.0, "commanded_distance_m": 10.0, "loop_us_p99": 900.0,
             "missed_deadlines": 0},
            {"falls": 1, "mean_vx_err_mps": 0.4, "distance_m": 2.0, "commanded_distance_m": 10.0, "loop_us_p99": 2000.0,
             "missed_deadlines": 3},
            {"falls": 0, "mean_vx_err_mps": 0.15, "distance_m": 8.0, "commanded_distance_m": 10.0, "loop_us_p99": None,
             "missed_deadlines": None}]
    c = twin_criterion(runs)
    assert c["fall_rate"] == pytest.approx(1 / 3) and c["success_rate"] == pytest.approx(1 / 3)
    assert c["mean_vx_err_mps"] == pytest.approx(0.10)  # the fallen run's error is left out
    assert c["distance_ratio"] == pytest.approx(19 / 30) and c["loop_us_p99_max"] == 2000.0
    assert c["missed_deadlines"] == 3
    with pytest.raises(ValueError):
        twin_criterion([])


def test_walk_config_refuses_bad_drills_and_speeds() -> None:
    with pytest.raises(ValueError, match="unknown fault"):
        WalkConfig(drills=("motor_on_fire@3",))
    with pytest.raises(ValueError, match="SECONDS"):
        WalkConfig(drills=("policy_killed@soon",))
    with pytest.raises(ValueError, match="--nodes"):
        WalkConfig(drills=("policy_killed@3",))  # the composed loop has no policy process to kill
    with pytest.raises(ValueError, match="--vx"):
        WalkConfig(vx=float("nan"))


def test_walk_graph_pins_the_twin_and_closes_the_loop_in_the_motor_controller(tmp_path: Path, monkeypatch) -> None:
    import os

    from slider_stack.twin import walk as W

    notes: list[str] = []
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1, 2}, raising=False)
    twin, robot = W.build_graph(WalkConfig(record=str(tmp_path / "r.mcap"), nodes=True), tmp_path, notes)
    assert twin.nodes[0].cpus == (0,)
    by_name = {n.name: n for n in robot.nodes}
    assert all(by_name[n].cpus == (1, 2) for n in ("motor_controller", "imu", "policy"))
    assert by_name["recorder"].cpus == (0,)  # off the control path: on the twin's side
    assert "joint_controller" not in by_name and by_name["motor_controller"].params["joint_space"] is True
    assert "estimator" not in by_name and by_name["policy"].params["estimator"] == "kalman"
    assert any("CPUs" in n for n in notes)
    _, free = W.build_graph(WalkConfig(pin=False), tmp_path, [])
    assert all(n.cpus is None for n in free.nodes)
    # the default: the composed loop, its bridge and its watchdog on the robot's CPUs, sharing one folder
    _, composed = W.build_graph(WalkConfig(), tmp_path, [])
    by_name = {n.name: n for n in composed.nodes}
    assert set(by_name) == {"control_loop", "loop_bridge", "loop_watchdog"}
    assert all(n.cpus == (1, 2) for n in composed.nodes)
    shm = by_name["control_loop"].params["shm"]
    assert by_name["loop_bridge"].params["shm"] == shm and by_name["loop_watchdog"].params["heartbeat"].startswith(shm)
    assert by_name["control_loop"].params["imu_port"] == f"{tmp_path}/imu"
    assert by_name["control_loop"].params["loop"]["policy"].endswith("walk.onnx")
    slow = {n.name: n for n in W.build_graph(WalkConfig(slow=2), tmp_path, [])[1].nodes}
    assert slow["control_loop"].params["loop"]["realtime_priority"] is None  # FIFO threads ignore a CFS quota
    assert slow["loop_watchdog"].realtime_priority is None
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {3}, raising=False)
    assert W.cpu_split() == (None, None)  # one CPU: nothing to split


@pytest.mark.slow
def test_drill_loop_killed_the_watchdog_disables_every_motor_within_100ms(tmp_path: Path) -> None:
    """SIGKILL the composed loop's process mid-walk: loop_watchdog disables every motor. Judged on the twin's
    emulated motors, on their own clock: each motor's first disable frame after its last command."""
    s = walk(WalkConfig(seconds=4.0, drills=("loop_killed@2",), run_dir=str(tmp_path / "run"), quiet=True))
    assert any(d["fault"] == "loop_killed" for d in s["drills"]), s
    assert s["exit_codes"]["control_loop"] == -9 and s["exit_codes"]["loop_watchdog"] == 0
    twin = json.loads((Path(s["run_dir"]) / "twin" / "twin.stats.json").read_text())["twin"]
    assert not any(twin["motors_enabled"].values())
    for name, ev in twin["motor_events"].items():
        after = [t for t in ev["disabled_t"] if t >= ev["last_command_t"]]
        assert after and after[0] - ev["last_command_t"] <= 0.1, (name, ev)
    assert s["watchdog_trips"] and "heartbeat" in s["watchdog_trips"][0]["reason"] or "gone" in \
        s["watchdog_trips"][0]["reason"]


@pytest.mark.slow
def test_composed_walk_keeps_the_summary_keys_and_adds_stages_and_scheduling(tmp_path: Path) -> None:
    s = walk(WalkConfig(seconds=4.0, run_dir=str(tmp_path / "run"), quiet=True))
    line = json.loads(json_line(s))
    assert set(SUMMARY_KEYS) <= set(line) and s["reason"] == "done", s
    assert s["loop_sched_policy"].startswith(("SCHED_FIFO", "SCHED_OTHER"))
    assert {"fk", "policy", "ik", "safety", "write", "estimate"} <= set(s["loop_stage_us"])
    assert s["loop_us_p99"] is not None and s["loop_samples"] > 50
    assert all(code == 0 for code in s["exit_codes"].values()), s["exit_codes"]
    # the estimate against the twin's truth at the estimates' stamps: finite, and loose bounds a working loop meets
    assert 0 <= s["estimator_vel_rmse_mps"] < 1.0 and 0 <= s["estimator_height_rmse_m"] < 0.1, s


@pytest.mark.slow
@pytest.mark.parametrize("drill, expect", [
    ("motor_silent:right_pitch@1", "stale feedback: motor right_pitch"),
    ("bus_silent:can1@1", "stale feedback"),
    ("imu_unplugged@1", "watchdog: no goal"),
    ("serial_garbage@0.5~2.5", ""),
])
def test_composed_loop_real_time_drills(tmp_path: Path, drill: str, expect: str) -> None:
    """The lockstep drills (tests/control) in real time on the twin: the composed loop's own safety acts."""
    s = walk(WalkConfig(seconds=3.0, drills=(drill,), run_dir=str(tmp_path / "run"), quiet=True))
    loop = node_stats(s, "control_loop")
    assert any(d.get("fault") == drill.partition(":")[0].partition("@")[0] for d in s["drills"]), s["drills"]
    if expect:
        assert expect in (loop["reason"] or ""), loop["reason"]
        assert loop["mode"] in ("error", "watchdog")
    else:
        assert loop["imu_rejected_lines"] > 10 and loop["mode"] == "stopped" and s["reason"] == "done"
    if drill.startswith("imu"):
        assert s["estimator_degraded_msgs"] > 0


def test_walk_runs_reports_the_acceptance_figures(monkeypatch, capsys) -> None:
    """`slider walk --runs N --json`: per-run lines, then one JSON object with the criterion and the loop's
    acceptance figures (runs without a fall, at 80 % of the distance, misses per tick, longest run of misses)."""
    from slider_stack.twin import commands, walk as W

    runs = iter([
        {"falls": 0, "distance_m": 9.0, "commanded_distance_m": 10.0, "mean_vx_err_mps": 0.05, "loop_us_p99": 900.0,
         "missed_deadlines": 1, "controller_ticks": 2000, "max_consecutive_misses": 1, "reason": "done",
         "loop_sched_policy": "SCHED_FIFO 85"},
        {"falls": 1, "distance_m": 3.0, "commanded_distance_m": 10.0, "mean_vx_err_mps": 0.3, "loop_us_p99": 1400.0,
         "missed_deadlines": 0, "controller_ticks": 2000, "max_consecutive_misses": 0, "reason": "done",
         "loop_sched_policy": "SCHED_FIFO 85"}])
    monkeypatch.setattr(W, "walk", lambda cfg: next(runs))
    assert commands._walk_runs(WalkConfig(), 2, True) == 0
    crit = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert crit["runs_without_fall"] == 1 and crit["runs_at_80pct_distance"] == 1
    assert crit["misses_per_tick"] == pytest.approx(1 / 4000) and crit["max_consecutive_misses"] == 1
    assert crit["loop_us_p99_max"] == 1400.0 and crit["loop_sched_policy"] == ["SCHED_FIFO 85"]


def test_slider_walk_runs_the_composed_loop_unless_asked_for_the_separate_nodes() -> None:
    from slider_stack.cli import build_parser

    parser = build_parser()
    assert parser.parse_args(["walk"]).nodes is False
    assert parser.parse_args(["walk", "--nodes"]).nodes is True
    assert parser.parse_args(["walk", "--loop"]).loop is True
    with pytest.raises(SystemExit):
        parser.parse_args(["walk", "--loop", "--nodes"])

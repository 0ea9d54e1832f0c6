"""`slider doctor` (each check says what is wrong and how to fix it) and the `slider bringup` command line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from slider_stack.bringup import doctor as Dr
from slider_stack.cli import main

CHECKS = {"realtime", "can", "usb_latency", "imu", "clocksource", "cpu_governor"}


def test_doctor_json_reports_every_check_on_this_machine(capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["doctor", "--json", "--imu", "/nonexistent/ttyACM9", "--imu-seconds", "0.1"])
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert {c["name"] for c in out["checks"]} == CHECKS
    imu = next(c for c in out["checks"] if c["name"] == "imu")
    assert imu["status"] == "fail" and "not found" in imu["detail"] and imu["fix"]
    assert rc == 1 and out["ok"] is False
    for c in out["checks"]:
        assert c["status"] in ("ok", "warn", "fail")
        assert c["status"] == "ok" or c["fix"] or c["name"] in ("cpu_governor", "clocksource")


def test_doctor_judges_say_what_and_how() -> None:
    assert Dr.judge_realtime(1000, 0, 0).status == "fail"
    assert "limits.d" in Dr.judge_realtime(1000, 0, 0).fix
    assert Dr.judge_realtime(1000, 1 << Dr.CAP_SYS_NICE, 0).status == "ok"
    slow = Dr.judge_can(["can0", "can1"], {"can0": {"operstate": "up", "kind": "can", "bitrate": 500000},
                                           "can1": {"operstate": "up", "kind": "can", "bitrate": 1000000}}, [])
    assert slow.status == "fail" and "can0" in slow.detail and "bitrate 1000000" in slow.fix
    assert Dr.judge_can(["can0", "can1"], {}, ["/dev/ttyACM1", "/dev/ttyACM2"]).status == "ok"
    assert Dr.judge_can(["can0", "can1"], {}, []).status == "fail"
    lat = Dr.judge_latency({"ttyUSB0": 16})
    assert lat.status == "fail" and "ttyUSB0/latency_timer" in lat.fix
    assert Dr.judge_latency({"ttyUSB0": 1}).status == "ok"
    assert Dr.judge_imu("/dev/ttyACM0", 150.0).status == "fail"
    assert Dr.judge_imu("/dev/ttyACM0", 207.0).status == "ok"
    assert Dr.judge_clock("hpet").status == "warn" and "tsc" in Dr.judge_clock("hpet").fix
    assert Dr.judge_governor({"cpu0": "powersave"}).fix.startswith("sudo cpupower")


def test_bringup_help_explains_the_procedure(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["bringup", "--help"])
    text = capsys.readouterr().out
    for word in ("scan", "calibrate", "check", "stand", "rotor-turn", "jig", "slider doctor"):
        assert word in text


def test_bringup_scan_on_the_twin_names_a_wrong_firmware(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["bringup", "scan", "--twin", "--miswire-seed", "3", "--miswire", '{"reply_length": {"left_roll": 7}}',
               "--out-dir", str(tmp_path), "--json"])
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert rc == 1 and [(f["kind"], f["motor"]) for f in out["findings"]] == [("reply_length", "left_roll")]
    report = json.loads((tmp_path / "bringup_scan.json").read_text())
    assert report["limits"]["max_enabled_at_once"] == 0 and (tmp_path / "bringup_scan.mcap").stat().st_size > 0

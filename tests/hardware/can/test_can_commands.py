"""`slider can encode|decode` and `slider motors` (on the ak_emulator interface), and `slider bench can`."""

from __future__ import annotations

import argparse
import json

import pytest

from slider_stack.bench import can as bench_can
from slider_stack.cli import main


def run_json(capsys, argv: list[str]) -> tuple[int, dict]:
    rc = main(argv)
    return rc, json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_encode_json(capsys) -> None:
    rc, out = run_json(capsys, ["can", "encode", "--model", "AK10-9", "--p", "1.0", "--v", "0", "--kp", "50",
                                "--kd", "1", "--t", "0", "--id", "2", "--json"])
    assert rc == 0 and out["id"] == 2 and out["hex"] == "8a3c7ff1993337ff" and out["clamped"] == []
    assert out["ranges"]["v_max"] == 23.24 and abs(out["p"] - 1.0) < 1e-3 and abs(out["kp"] - 50) < 0.13


def test_encode_reports_clamped_fields_and_special_frames(capsys) -> None:
    rc, out = run_json(capsys, ["can", "encode", "--model", "AK80-64", "--p", "20", "--t", "-500", "--json"])
    assert rc == 0 and out["clamped"] == ["p", "t"] and out["p"] == 12.5 and out["ranges"]["firmware"] == "v1.1"
    rc, out = run_json(capsys, ["can", "encode", "--special", "enable", "--json"])
    assert out["hex"] == "fffffffffffffffc" and out["special"] == "enable"


def test_decode_reply_command_and_special(capsys) -> None:
    rc, out = run_json(capsys, ["can", "decode", "--model", "AK60-6", "076b847ce6aa2300", "--json"])
    assert rc == 0 and out["id"] == 7 and abs(out["position"] + 2.0) < 1e-3 and out["temperature"] == 35.0
    assert out["error_text"] == "no fault" and out["ranges"]["t_max"] == 9.0
    rc, out = run_json(capsys, ["can", "decode", "--model", "AK10-9", "--command", "8a3c7ff1993337ff", "--json"])
    assert abs(out["kp"] - 50) < 0.13
    rc, out = run_json(capsys, ["can", "decode", "fffffffffffffffd", "--json"])
    assert out["special"] == "disable"
    main(["can", "decode", "--model", "AK60-6", "0380007ff7ff"])
    assert "position" in capsys.readouterr().out


@pytest.mark.parametrize("hexs", ["zz", "0102"])
def test_decode_bad_input_is_a_clean_error(capsys, hexs: str) -> None:
    assert main(["can", "decode", hexs]) == 2
    assert "error" in capsys.readouterr().err


def test_motors_on_the_emulator(capsys) -> None:
    rc, out = run_json(capsys, ["motors", "status", "--bus", "can0", "--interface", "ak_emulator", "--json"])
    assert rc == 0 and [m["id"] for m in out["motors"]] == [1, 2, 3, 50, 51]
    assert all(m["answered"] and m["temperature"] == 30.0 and m["error"] == 0 for m in out["motors"])
    rc, out = run_json(capsys, ["motors", "enable", "--bus", "can1", "--interface", "ak_emulator", "--json"])
    assert rc == 0 and len(out["motors"]) == 5
    rc, out = run_json(capsys, ["motors", "status", "--bus", "can1", "--interface", "ak_emulator", "--passive",
                                "--listen", "0.05", "--timeout", "0.05", "--json"])
    assert rc == 1 and not any(m["answered"] for m in out["motors"])  # nothing talks, nothing answers
    rc, out = run_json(capsys, ["motors", "disable", "--bus", "can0", "--interface", "ak_emulator", "--ids", "1",
                                "77", "--timeout", "0.05", "--json"])
    assert rc == 1 and [m["answered"] for m in out["motors"]] == [True, False]


def test_motors_unknown_bus_is_a_clean_error(capsys) -> None:
    assert main(["motors", "status", "--bus", "can7", "--interface", "ak_emulator"]) == 2


def test_bench_smoke() -> None:
    # the bench runs and its numbers agree; how many round trips miss 50 ms and how many ticks fit in 0.3 s
    # depend on the host's load: those bounds are test_bench_on_an_idle_host's (slow)
    out = bench_can.run(argparse.Namespace(cycles=30, seconds=0.3, realtime_priority=0))
    assert 0 <= out["roundtrip_misses"] < 30 and out["loop_ticks"] >= 1
    assert 0 < out["roundtrip_us_p50"] <= out["roundtrip_us_p99"]
    assert {"roundtrip_us_p99", "loop_jitter_us_p99", "baseline_sleep_jitter_us_p99"} <= set(out)


@pytest.mark.slow  # wall-clock bounds: 50 ms per round trip, 20 of 30 ticks in 0.3 s, no stale fault
def test_bench_on_an_idle_host() -> None:
    out = bench_can.run(argparse.Namespace(cycles=30, seconds=0.3, realtime_priority=0))
    assert out["roundtrip_misses"] == 0 and out["loop_final_mode"] == "run" and out["loop_ticks"] >= 20


def test_motors_without_a_bus_is_a_clean_error(capsys) -> None:
    assert main(["motors", "status", "--bus", "can0", "--interface", "socketcan", "--channel", "nonexistent0"]) == 2
    assert "cannot open socketcan bus" in capsys.readouterr().err

"""`slider imu emulate` and `slider imu listen` as real processes over a pty, and `slider bench imu`."""

import argparse
import json
import subprocess
import sys
from pathlib import Path

from slider_stack.bench import imu as bench_imu
from slider_stack.cli import main


def test_emulate_then_listen(tmp_path: Path) -> None:
    link = tmp_path / "pico"
    emu = subprocess.Popen([sys.executable, "-m", "slider_stack.cli", "imu", "emulate", "--link", str(link),
                            "--scenario", "stand", "--seconds", "60"],  # ended below, once the listener is done
                           stdout=subprocess.PIPE, text=True)
    try:
        first = emu.stdout.readline()
        assert "emulated Pico on" in first and link.is_symlink()
        out = subprocess.run([sys.executable, "-m", "slider_stack.cli", "imu", "listen", "--port", str(link),
                              "--seconds", "2", "--json"], capture_output=True, text=True, timeout=30)
        assert out.returncode == 0, out.stderr
        res = json.loads(out.stdout.strip().splitlines()[-1])
        assert res["accepted"] > 0  # lines came through; how many in 2 s depends on the host's load (bench imu)
        assert res["rate_hz"] > 0  # its value is load-dependent: the rate target is `slider bench imu`'s matter
        assert res["rejected"] <= 1  # at most the line cut by joining mid-stream
        assert "connected at 115200 baud" in out.stderr
    finally:
        emu.terminate()
        emu.wait(10)


def test_listen_refuses_bootloader_baud(capsys) -> None:  # noqa: ANN001
    assert main(["imu", "listen", "--port", "/dev/null", "--baud", "1200", "--seconds", "1"]) == 2
    assert "bootloader" in capsys.readouterr().err


def test_bench_imu_reports_the_keys() -> None:
    args = argparse.Namespace(robot=None, seconds=2.0, settle=2.0, seeds=1, acc_bias=0.01)
    res = bench_imu.run(args)
    for key in ("complementary_tilt_rms_deg", "best_tilt_rms_deg", "best_filter", "update_us"):
        assert key in res
    assert res["best_filter"] in res["tilt_rms_deg"]
    assert set(res["update_us"]) >= {"complementary", "vqf"}
    assert res["best_tilt_rms_deg"] <= res["complementary_tilt_rms_deg"]

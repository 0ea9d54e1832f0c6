"""`slider bringup` as a process on the real-time twin's slcan ptys: killed mid-motion, the motors stop.

SIGTERM: the process's handler disables every motor. SIGKILL: nothing of the process runs; the motors' own CAN
timeout (the twin's ``firmware_watchdog_s``) drops their torque to zero.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from slider_stack.robot import description as D
from slider_stack.twin import miswiring as M
from slider_stack.twin.plant import TwinConfig
from slider_stack.twin.runner import Twin

ROOT = Path(__file__).resolve().parents[2]


def _start(twin: Twin, out: Path) -> subprocess.Popen[bytes]:
    paths = twin.paths()
    cmd = [sys.executable, "-m", "slider_stack.cli", "bringup", "calibrate", "--bus", f"can0=slcan:{paths['can0']}",
           "--bus", f"can1=slcan:{paths['can1']}", "--imu", paths["imu"], "--operator", "yes",
           "--out-dir", str(out), "--calibration", str(out / "cal.toml")]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen(cmd, cwd=out, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)


def _wait(pred, timeout_s: float) -> bool:  # noqa: ANN001
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.01)
    return False


@pytest.mark.slow  # a real-time twin and a bring-up process: 20-30 s each on this loaded 2-core machine
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_killed_bringup_stops_the_motors(tmp_path: Path, sig: signal.Signals) -> None:
    desc = D.default()
    mw = M.draw(desc, 7)
    with Twin(desc, TwinConfig(firmware_watchdog_s=0.2), miswiring=mw) as twin:
        motor = twin.plant.banks["can0"].motor("right_pitch")
        proc = _start(twin, tmp_path)
        try:
            moving = _wait(lambda: motor.enabled and motor.command.kp > 0, 60.0)
            if not moving:
                proc.kill()
                pytest.fail(f"bring-up never moved right_pitch:\n{proc.communicate()[0].decode()[-3000:]}")
            proc.send_signal(sig)
            proc.wait(timeout=10)
            if sig == signal.SIGTERM:
                assert _wait(lambda: not any(m.enabled for m in twin.plant.motors), 2.0)
                assert proc.returncode == 128 + signal.SIGTERM
            else:
                assert _wait(lambda: motor.watchdog_tripped, 2.0)
                assert abs(motor.torque()) == 0.0
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()

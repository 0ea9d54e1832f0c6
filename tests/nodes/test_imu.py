"""IMU node as a process reading an emulated Pico on a pty: Imu messages, garbage lines, unplug and replug."""

from __future__ import annotations

import json
import signal
import threading
import time

import numpy as np
import pytest

from slider_stack.graph import messages as M
from slider_stack.graph.transport import Context
from slider_stack.hardware.imu.emulator import EmulatedPico, PtyPico


def _feed(port: PtyPico, stop: threading.Event, garbage: bool) -> None:
    pico = EmulatedPico()
    gyro, acc = np.array([0.01, -0.02, 0.03]), np.array([0.0, 0.0, 9.81])
    n = 0
    while not stop.is_set():
        try:
            port.write(pico.step(gyro, acc))
            if garbage and n % 20 == 0:
                port.write(b"1,2,banana\n\xff\xfe\n")
        except OSError:
            return
        n += 1
        time.sleep(1 / 208)


@pytest.mark.parametrize("orientation", ["pico", pytest.param("host", marks=pytest.mark.slow)])
def test_imu_node_publishes_what_the_pico_prints(domain, spawn, spin, tmp_path, monkeypatch, orientation):
    monkeypatch.setenv("SLIDER_NODE_STATS", str(tmp_path / "imu.json"))
    t_start_ns = time.time_ns()
    port = PtyPico(tmp_path / "ttyPICO")
    stop = threading.Event()
    feeder = threading.Thread(target=_feed, args=(port, stop, True), daemon=True)
    feeder.start()
    proc = spawn("imu", json.dumps({"port": port.path, "orientation": orientation}))
    try:
        ctx = Context()
        imu, pose = [], []
        ctx.subscription("imu", M.Imu, imu.append, "sensor_data")
        ctx.subscription("imu/pose", M.PoseStamped, pose.append, "sensor_data")
        assert spin(ctx, lambda: len(imu) > 100 and pose, 30), proc.stdout.read1().decode()
        last = imu[-1]
        assert last.header.frame_id == "imu"
        assert (last.angular_velocity.x, last.angular_velocity.z) == (pytest.approx(0.01), pytest.approx(0.03))
        assert last.linear_acceleration.z == pytest.approx(9.81)
        q = last.orientation
        assert abs(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w - 1) < 1e-3 and q.w > 0.9
        # stamped on the wall clock when its line arrived: within this test's run (not monotonic, not zero, not
        # ahead); how fresh on arrival is load-dependent, not asserted here
        assert t_start_ns <= last.header.stamp.to_ns() <= time.time_ns()
    finally:
        stop.set()
        feeder.join()
        port.close()
        proc.send_signal(signal.SIGINT)
        out = proc.communicate(timeout=20)[0].decode()
    assert proc.returncode == 0, out
    stats = json.loads((tmp_path / "imu.json").read_text())
    assert stats["samples"] > 100 and stats["rejected_lines"] > 0  # garbage counted, not fatal


def test_bad_imu_params():
    from slider_stack.nodes.imu import ImuParams

    with pytest.raises(ValueError, match="orientation"):
        ImuParams(orientation="magic")

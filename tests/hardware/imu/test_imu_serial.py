"""The serial reader end to end over real pseudo-terminals: garbage, partial lines, unplug and replug."""

import logging
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import serial

from slider_stack.hardware.imu.emulator import EmulatedPico, PtyPico, stream
from slider_stack.hardware.imu.protocol import ImuSample
from slider_stack.hardware.imu.serial_reader import SerialConfig, SerialImuReader

sys.path.insert(0, str(Path(__file__).parent))
from pico_writer import BAD, EXPECTED_BAD  # noqa: E402

WRITER = Path(__file__).with_name("pico_writer.py")


def _wait(cond, timeout: float = 10.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.01)
    return cond()


def test_every_good_sample_in_order_every_bad_one_counted(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO, logger="slider_stack.hardware.imu.serial_reader")
    link = tmp_path / "ttyPico"
    n1, n2 = 1000, 800
    proc = subprocess.Popen([sys.executable, str(WRITER), str(link), str(n1), str(n2)],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    got: list[ImuSample] = []
    reader = SerialImuReader(SerialConfig(port=str(link), reconnect_s=0.05), on_sample=got.append)

    def send(command: str) -> None:
        proc.stdin.write(command + "\n")
        proc.stdin.flush()

    try:
        assert proc.stdout.readline().strip() == "ready"
        reader.start()
        assert _wait(lambda: reader.stats.connects == 1)
        send("go")
        assert _wait(lambda: reader.stats.decode.accepted == n1)
        send("cut")
        assert _wait(lambda: reader.stats.buffered_bytes == 30)
        send("unplug")
        assert proc.stdout.readline().strip() == "ready"  # unplugged and plugged back in
        assert _wait(lambda: reader.stats.connects == 2)
        assert reader.stats.disconnects == 1
        send("go")
        assert proc.stdout.readline().strip() == "done"
        assert _wait(lambda: reader.stats.decode.accepted == n1 + n2)
        time.sleep(0.1)
        st = reader.stats
    finally:
        reader.stop()
        proc.stdin.close()
        proc.wait(5)
    ax = [int(s.acc[0]) for s in got]
    assert ax == list(range(n1 + n2))  # every good sample, in order, none invented
    stamps = [s.stamp for s in got]
    assert np.all(np.diff(stamps) >= 0) and np.all(np.isfinite(stamps))
    d = st.decode
    assert d.partial == 3  # two mid-line joins, one tail cut by the unplug
    for name, per_session in EXPECTED_BAD.items():
        assert getattr(d, name) == 2 * per_session, name
    assert d.rejected == 3 + 2 * len(BAD)
    assert st.connected and st.connects == 2
    text = caplog.text
    assert "device lost" in text and "reconnected after" in text


def test_rate_and_latest_from_emulated_pico(tmp_path: Path) -> None:
    pico = EmulatedPico()
    n = int(1.5 * 208)
    gyro = np.tile([0.0, 0.0, 0.2], (n, 1))
    acc = np.tile([0.0, 0.0, 9.81], (n, 1))
    with PtyPico(tmp_path / "imu") as port:
        reader = SerialImuReader(SerialConfig(port=port.path, rate_window_s=1.0)).start()
        try:
            assert _wait(lambda: reader.stats.connected)
            stream(pico, port, zip(gyro, acc), realtime=True)
            rate = reader.stats.rate_hz
            assert _wait(lambda: reader.stats.decode.accepted >= n - 1, 3.0)
        finally:
            reader.stop()
    assert 120.0 < rate < 300.0  # about 208 Hz (loose: the test machine is shared)
    s = reader.latest
    assert s is not None
    np.testing.assert_allclose(s.gyro, [0, 0, 0.2])
    assert 2 * np.degrees(np.arctan2(s.quat[3], s.quat[0])) > 1.0  # the Pico integrated some yaw
    assert port.dropped_lines == 0


def test_missing_device_is_retried_then_found(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO, logger="slider_stack.hardware.imu.serial_reader")
    link = tmp_path / "later"
    got: list[ImuSample] = []
    reader = SerialImuReader(SerialConfig(port=str(link), reconnect_s=0.05), on_sample=got.append).start()
    try:
        time.sleep(0.2)
        assert not reader.stats.connected
        with PtyPico(link) as port:
            assert _wait(lambda: reader.stats.connected)
            port.write(b"\n" + EmulatedPico().step([0, 0, 0], [0, 0, 9.81]))
            assert _wait(lambda: len(got) == 1)
    finally:
        reader.stop()
    assert "cannot open" in caplog.text


def test_bootloader_baud_is_refused() -> None:
    with pytest.raises(ValueError, match="1200"):
        SerialConfig(port="/dev/ttyACM0", baud=1200)
    with pytest.raises(ValueError, match="1200"):
        SerialConfig.from_mapping({"port": "/dev/ttyACM0", "baud": 1200})
    cfg = SerialConfig()
    object.__setattr__(cfg, "baud", 1200)  # even a config forced past validation never reaches the port
    with pytest.raises(ValueError, match="bootloader"):
        SerialImuReader(cfg)


def test_config_errors_name_the_fix() -> None:
    with pytest.raises(ValueError, match="known"):
        SerialConfig.from_mapping({"port": "/dev/x", "bauds": 9600})
    with pytest.raises(ValueError, match="positive integer"):
        SerialConfig(baud=115200.0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="reconnect_s"):
        SerialConfig(reconnect_s=0)
    with pytest.raises(TypeError):
        SerialImuReader({"port": "/dev/x"})  # type: ignore[arg-type]


def test_reader_never_sets_1200_baud(tmp_path: Path) -> None:
    # watch every baud the reader asks pyserial for across connects and reconnects
    seen: list[int] = []
    real = serial.Serial.__init__

    def spy(self, *a, **k):  # noqa: ANN001, ANN002, ANN003, ANN202
        seen.append(a[1] if len(a) > 1 else k.get("baudrate"))
        real(self, *a, **k)

    serial.Serial.__init__ = spy
    try:
        with PtyPico(tmp_path / "p") as port:
            r = SerialImuReader(SerialConfig(port=port.path, reconnect_s=0.05)).start()
            assert _wait(lambda: r.stats.connected)
        assert _wait(lambda: r.stats.disconnects == 1)
        r.stop()
    finally:
        serial.Serial.__init__ = real
    assert seen and all(b == 115200 for b in seen)


def test_silent_device_is_reported_stale(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO, logger="slider_stack.hardware.imu.serial_reader")
    with PtyPico(tmp_path / "quiet") as port:
        reader = SerialImuReader(SerialConfig(port=port.path, stale_s=0.2)).start()
        try:
            assert _wait(lambda: reader.stats.stale, 5.0)
            assert reader.stats.connected and reader.stats.rate_hz == 0.0
            port.write(b"\n" + EmulatedPico().step([0, 0, 0], [0, 0, 9.81]))
            assert _wait(lambda: not reader.stats.stale, 5.0)
        finally:
            reader.stop()
    assert "no sample for" in caplog.text


def test_a_failing_consumer_does_not_stop_the_stream(tmp_path: Path) -> None:
    got: list[ImuSample] = []

    def consumer(s: ImuSample) -> None:
        got.append(s)
        if len(got) % 2:
            raise RuntimeError("consumer bug")

    with PtyPico(tmp_path / "p") as port:
        reader = SerialImuReader(SerialConfig(port=port.path), on_sample=consumer).start()
        try:
            assert _wait(lambda: reader.stats.connected)
            line = EmulatedPico().step([0, 0, 0], [0, 0, 9.81])
            port.write(b"\n" + line * 6)
            assert _wait(lambda: len(got) == 6)
            assert reader.stats.callback_errors == 3
        finally:
            reader.stop()

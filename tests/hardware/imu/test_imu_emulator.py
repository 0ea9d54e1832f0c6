"""The emulated Pico: its lines are the report's filter, rounded; its pty never stalls the simulation."""

import os

import numpy as np

from slider_stack.hardware.imu.emulator import EmulatedPico, PtyPico
from slider_stack.hardware.imu.filter import complementary_filter
from slider_stack.hardware.imu.protocol import LineDecoder, parse_line


def test_lines_are_the_report_filter_rounded() -> None:
    rng = np.random.default_rng(1)
    gyro = rng.normal(0, 0.3, (300, 3))
    acc = rng.normal(0, 0.5, (300, 3)) + [0, 0, 9.81]
    lines = list(EmulatedPico().lines(gyro, acc))
    assert len(lines) == 300 and all(line.endswith(b"\n") and line.count(b",") == 9 for line in lines)
    q = complementary_filter(gyro, acc, 1 / 208)
    samples = LineDecoder(synced=True).feed(b"".join(lines))
    got = np.array([s.quat for s in samples])
    assert np.max(np.abs(got - q)) < 1.5e-3
    np.testing.assert_allclose([s.gyro for s in samples], np.round(gyro, 3))


def test_pty_link_and_nonblocking_writes(tmp_path) -> None:  # noqa: ANN001
    link = tmp_path / "imu"
    with PtyPico(link) as port:
        assert os.readlink(link) == port.device and port.path == str(link)
        line = EmulatedPico().step([0, 0, 0], [0, 0, 9.81])
        fd = os.open(port.path, os.O_RDONLY | os.O_NONBLOCK)
        try:
            port.write(line)
            assert parse_line(os.read(fd, 100).rstrip(b"\n")) is not None
        finally:
            os.close(fd)
        for _ in range(5000):  # nobody reads: the writer must not block, it drops and counts
            port.write(line)
        assert port.dropped_lines > 0
    assert not link.exists() and not link.is_symlink()  # unplugged: the by-id style link goes too

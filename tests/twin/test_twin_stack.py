"""The real motor controller and IMU reader against the twin over its ptys, and the fault drills at that level.

The controller, the twin's physics and the pty adapters are real threads on the wall clock, so the controller and
drill tests are ``slow`` (real time). Their logic is covered in the default run without a wall clock: standing on
the deployed chain (codec replies, transmission, the twin graph's gains) by tests/twin/test_lockstep.py, the slcan
link to emulated motors by tests/twin/test_slcan.py, stale feedback naming the motor and the firmware watchdog by
tests/hardware/can/test_can_safety.py and test_can_emulator.py on simulated clocks, and the controller disabling
every motor on a fault by tests/hardware/can/test_can_controller.py.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator

import can
import numpy as np
import pytest

from slider_stack.hardware.can import safety as S
from slider_stack.hardware.can.controller import ControllerConfig, MotorController
from slider_stack.hardware.imu.serial_reader import SerialConfig, SerialImuReader
from slider_stack.kinematics.transmission import Transmission
from slider_stack.robot.description import default
from slider_stack.twin.plant import TwinConfig
from slider_stack.twin.runner import Twin


@pytest.fixture(autouse=True)
def short_switch_interval() -> Iterator[None]:
    """Twin, controller and readers share one process here: switch threads often, as the twin node does."""
    old = sys.getswitchinterval()
    sys.setswitchinterval(0.0005)
    yield
    sys.setswitchinterval(old)


def open_buses(twin: Twin) -> dict[str, can.BusABC]:
    """What the motor controller node opens: python-can's slcan interface on each pty, as on a USB adapter."""
    return {name: can.Bus(interface="slcan", channel=twin.paths()[name], bitrate=1_000_000, sleep_after_open=0)
            for name in twin.buses}


def wait_for(cond, timeout: float = 5.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.01)
    return False


@pytest.fixture
def stack(tmp_path) -> Iterator[tuple[Twin, MotorController]]:
    desc = default()
    # margins for a loaded host: a reader thread starved for 100 ms (the default 10 periods) is not the drill
    twin = Twin(desc, TwinConfig(release_after_s=0.3, firmware_watchdog_s=0.5), link_dir=tmp_path).start()
    buses = open_buses(twin)
    ctl = MotorController.from_description(
        desc, buses, ControllerConfig(safety=S.SafetyConfig(ramp_s=0.3, stale_periods=50)))
    try:
        ctl.start()
        yield twin, ctl
    finally:
        ctl.stop()
        for b in buses.values():
            b.shutdown()
        twin.close()


def nominal_motor_goal() -> np.ndarray:
    desc = default()
    return Transmission.from_description(desc).joint_to_motor(np.array(desc.nominal_pose)).pos


def hold_nominal(ctl: MotorController, seconds: float, until=lambda: False) -> None:
    """Send the nominal pose at about 50 Hz for ``seconds`` or until ``until()``."""
    goal = nominal_motor_goal()
    end = time.monotonic() + seconds
    while time.monotonic() < end and not until():
        try:
            ctl.set_position_goal(goal)
        except Exception:  # noqa: BLE001 - a latched controller refuses goals; the test checks its status
            pass
        time.sleep(0.02)


@pytest.mark.slow
def test_motor_controller_stands_the_twin_over_slcan(stack) -> None:
    twin, ctl = stack
    assert set(twin.paths()) == {"can0", "can1", "imu"}
    hold_nominal(ctl, 2.5)
    st = ctl.status()
    assert st.mode == S.Mode.RUN, st.reason
    assert not twin.plant.harnessed and twin.plant.falls == 0 and twin.truth().pos[2] > 0.6
    assert all(m.enabled for m in twin.plant.motors)
    np.testing.assert_allclose(st.position, [m.position() for m in twin.plant.motors], atol=0.05)
    for b in twin.buses.values():
        assert b.adapter.bitrate == 1_000_000 and b.adapter.stats.rx_frames > 100 and b.adapter.stats.bad_commands == 0


@pytest.mark.slow
def test_drill_motor_stops_replying_faults_and_disables(stack) -> None:
    twin, ctl = stack
    hold_nominal(ctl, 1.0)
    assert ctl.status().mode == S.Mode.RUN, ctl.status().reason
    twin.inject("motor_silent", "left_pitch")
    hold_nominal(ctl, 10.0, until=lambda: ctl.status().mode != S.Mode.RUN)  # a hang guard, not a deadline
    st = ctl.status()
    assert st.mode == S.Mode.ERROR and "left_pitch" in st.reason
    assert wait_for(lambda: not any(m.enabled for m in twin.plant.motors if m.name != "left_pitch"))


@pytest.mark.slow
def test_drill_bus_goes_silent_faults_and_disables(stack) -> None:
    twin, ctl = stack
    hold_nominal(ctl, 1.0)
    assert ctl.status().mode == S.Mode.RUN, ctl.status().reason
    twin.inject("bus_silent", "can1")
    hold_nominal(ctl, 10.0, until=lambda: ctl.status().mode != S.Mode.RUN)  # a hang guard, not a deadline
    st = ctl.status()
    assert st.mode == S.Mode.ERROR and "left" in st.reason
    left = [m for m in twin.plant.motors if m.name.startswith("left")]
    right = [m for m in twin.plant.motors if m.name.startswith("right")]
    assert wait_for(lambda: not any(m.enabled for m in right))  # the live bus is disabled by the controller
    # the cut bus carries nothing, not even the disable: the motors' own CAN timeout drops them to zero torque
    assert wait_for(lambda: all(m.watchdog_tripped and m.torque() == 0.0 for m in left))


def test_imu_unplugged_and_garbage_are_seen_by_the_serial_reader(tmp_path) -> None:
    with Twin(default(), TwinConfig(), link_dir=tmp_path) as twin:
        cfg = SerialConfig(port=twin.paths()["imu"], reconnect_s=0.1, stale_s=0.2)
        with SerialImuReader(cfg) as reader:
            assert wait_for(lambda: reader.stats.decode.accepted > 100)
            twin.inject("serial_garbage")
            assert wait_for(lambda: reader.stats.decode.rejected > 5)
            twin.inject("serial_garbage", on=False)
            accepted = reader.stats.decode.accepted
            assert wait_for(lambda: reader.stats.decode.accepted > accepted + 50)  # good lines still get through
            twin.inject("imu_unplugged")
            assert wait_for(lambda: not reader.stats.connected and reader.stats.disconnects >= 1)
            twin.inject("imu_unplugged", on=False)
            assert wait_for(lambda: reader.stats.connected and reader.stats.connects >= 2)


def _have_vcan(name: str = "vcan0") -> bool:
    try:
        can.Bus(interface="socketcan", channel=name).shutdown()
        return True
    except Exception:  # noqa: BLE001 - no socketcan/vcan on this kernel
        return False


@pytest.mark.skipif(not _have_vcan(), reason="no vcan0 (modprobe vcan; ip link add dev vcan0 type vcan)")
def test_socketcan_twin_where_the_kernel_has_vcan(tmp_path) -> None:
    desc = default()
    with Twin(desc, TwinConfig(), link_dir=tmp_path, socketcan={"can0": "vcan0"}) as twin:
        bus = can.Bus(interface="socketcan", channel="vcan0")
        try:
            from slider_stack.hardware.can import protocol as P

            bus.send(can.Message(arbitration_id=desc.motor("right_roll").can_id, data=P.ENABLE, is_extended_id=False))
            assert wait_for(lambda: twin.plant.banks["can0"].motor("right_roll").enabled)
        finally:
            bus.shutdown()

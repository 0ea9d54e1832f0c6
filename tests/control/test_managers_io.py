"""ManagersIO, the loop's buses: the latest reply of every motor lands in the preallocated feedback arrays."""

from __future__ import annotations

import math

import can
import numpy as np

from slider_stack.control.loop import ManagersIO
from slider_stack.hardware.can import safety as S
from slider_stack.hardware.can.manager import MotorManager, MotorState
from slider_stack.robot import description as D


def test_read_copies_every_motors_latest_state_in_motor_order():
    desc = D.default()
    buses = [can.Bus(interface="virtual", channel=f"mio-{b}", receive_own_messages=False) for b in ("can0", "can1")]
    try:
        io = ManagersIO([MotorManager.from_description(bus, desc, b) for bus, b in zip(buses, ("can0", "can1"))])
        assert io.names == tuple(desc.motor_names)
        motors = [m for mgr in io.managers for m in mgr.motors]
        for i, m in enumerate(motors):
            m.state = MotorState(0.1 * i, -0.2 * i, 0.3 * i, 30.0, None if i % 2 else i, 100.0 + i, 1)
        motors[3].state = MotorState()  # never replied: NaN position, -inf stamp
        n = len(motors)
        fb = S.Feedback(np.zeros(n), np.zeros(n), np.zeros(n), np.full(n, 7, np.int64))
        tau = np.zeros(n)
        io.read(fb, tau)
        for i in range(n):
            if i == 3:
                assert math.isnan(fb.position[i]) and fb.stamp[i] == -math.inf and fb.error[i] == 0
                continue
            assert (fb.position[i], fb.velocity[i], tau[i], fb.stamp[i]) == (0.1 * i, -0.2 * i, 0.3 * i, 100.0 + i)
            assert fb.error[i] == (0 if i % 2 else i)
    finally:
        for bus in buses:
            bus.shutdown()

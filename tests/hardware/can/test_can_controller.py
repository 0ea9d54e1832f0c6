"""The motor controller on python-can's virtual bus with ten emulated motors on two buses."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
import uuid
from collections.abc import Callable, Iterator
from typing import Any

import can
import numpy as np
import pytest

from slider_stack.hardware.can import protocol as P
from slider_stack.hardware.can.controller import ControllerConfig, MotorController, motor_limits
from slider_stack.hardware.can.emulator import EmulatorPeer, Faults, MotorBank
from slider_stack.hardware.can.errors import EStop, GoalRejected, StaleFeedback
from slider_stack.hardware.can.safety import Mode, SafetyConfig

START = {"right_roll": -0.2, "right_pitch": 0.3, "right_slide": 2.0, "left_pitch": -0.4, "left_foot_inner": 0.25}


class Rig:
    """Two virtual buses, a bank of emulated motors on each, and a controller on the host ends."""

    def __init__(self, desc, **safety: Any) -> None:
        self.desc = desc
        self.buses: list[can.BusABC] = []
        self.banks: dict[str, MotorBank] = {}
        self.peers = []
        host = {}
        self.channels = {}
        for b in ("can0", "can1"):
            ch = f"ctl-{b}-{uuid.uuid4().hex[:8]}"
            self.channels[b] = ch
            h, p = can.Bus(interface="virtual", channel=ch), can.Bus(interface="virtual", channel=ch)
            self.buses += [h, p]
            host[b] = h
            self.banks[b] = MotorBank.from_description(desc, b, positions=START)
            self.peers.append(EmulatorPeer(p, self.banks[b], realtime_priority=50).start())
        # 50 periods (0.5 s) without a reply: a starved emulator thread on a loaded host is not a silent motor
        cfg: dict[str, Any] = {"ramp_s": 0.1, "stale_periods": 50, **safety}
        loop = {k: cfg.pop(k) for k in ("zero_on_start", "send_on_goal", "rate_hz", "reply_wait_s") if k in cfg}
        self.ctl = MotorController.from_description(
            desc, host, ControllerConfig(safety=SafetyConfig(**cfg), realtime_priority=50, **loop))

    def motors(self) -> list:
        return [self.banks[m.bus].motor(m.name) for m in self.desc.motors]

    def close(self) -> None:
        self.ctl.stop()
        for p in self.peers:
            p.close()
        for b in self.buses:
            b.shutdown()


@pytest.fixture
def rig(desc) -> Iterator[Callable[..., Rig]]:
    made: list[Rig] = []

    def make(**safety: Any) -> Rig:
        r = Rig(desc, **safety)
        made.append(r)
        return r

    yield make
    for r in made:
        r.close()


def wait_for(cond, timeout: float = 10.0) -> bool:  # a hang guard, never the assertion
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.002)
    return cond()


def start_pose(desc) -> np.ndarray:
    return np.array([START.get(m.name, 0.0) for m in desc.motors])


def special_frames(motor) -> list[str]:
    """The enable/disable/zero frames a motor received, in order."""
    return [k for _, k in motor.history]


def is_start(kinds: list[str], first: tuple[str, ...] = ()) -> bool:
    """``first`` then one or more enables: start() asks a bus again when its replies went old during another
    bus's wait (a loaded host), so a repeated enable is not a fault; anything else is."""
    return (tuple(kinds[:len(first)]) == first and len(kinds) > len(first)
            and set(kinds[len(first):]) == {"enable"})


def test_startup_enables_and_holds_the_measured_pose(rig, desc) -> None:
    r = rig()
    r.ctl.start()
    assert r.ctl.status().mode == Mode.HOLD
    assert all(is_start(special_frames(m)) for m in r.motors()), [special_frames(m) for m in r.motors()]
    assert wait_for(lambda: all(m.command.kp > 0 for m in r.motors()))
    held = np.array([m.command.p for m in r.motors()])
    assert np.allclose(held, start_pose(desc), atol=2e-3)  # no jump: the hold pose is where the motors are
    assert np.allclose([m.command.kp for m in r.motors()], [m.kp for m in desc.motors], rtol=0.01, atol=0.15)


def test_zero_on_start(rig) -> None:
    r = rig(zero_on_start=True)
    r.ctl.start()
    assert all(is_start(special_frames(m), ("zero",)) for m in r.motors()), [special_frames(m) for m in r.motors()]
    assert np.allclose(r.ctl.status().position, 0.0, atol=2e-3)


def test_goals_are_followed_after_a_ramp_without_jump(rig, desc) -> None:
    # a 0.5 s ramp: the first commands are read a tick or two in, far from its half even on a loaded host; the
    # ramp's exact shape is in test_can_safety on a simulated clock
    r = rig(ramp_s=0.5)
    r.ctl.start()
    goal = start_pose(desc) + np.array([0.1, -0.2, 0.8, 0.1, -0.1, 0.15, 0.2, -0.5, 0.1, 0.1])
    r.ctl.set_position_goal(goal)
    assert wait_for(lambda: r.ctl.status().ticks >= 2)
    first = np.array([m.command.p for m in r.motors()])
    assert np.all(np.abs(first - start_pose(desc)) < 0.5 * np.abs(goal - start_pose(desc)) + 2e-3)
    end = time.monotonic() + 10.0  # a hang guard: follow until there
    while time.monotonic() < end and not np.allclose(r.ctl.status().position, goal, atol=0.03):
        r.ctl.set_position_goal(goal)
        time.sleep(0.01)
    r.ctl.set_position_goal(goal)
    st = r.ctl.status()
    assert st.mode == Mode.RUN and st.clip_counts == (0,) * 10
    assert np.allclose(st.position, goal, atol=0.03), np.array(st.position) - goal


def test_torque_goals(rig) -> None:
    r = rig()
    r.ctl.start()
    t = np.full(10, 0.5)
    for _ in range(25):
        r.ctl.set_torque_goal(t, kd=0.1)
        time.sleep(0.01)
    cmds = [m.command for m in r.motors()]
    assert all(abs(c.t - 0.5) < 0.05 and c.kp == 0.0 for c in cmds)


def test_watchdog_disables_the_motors_and_latches_until_reset(rig) -> None:
    r = rig(watchdog_s=0.05)
    r.ctl.start()
    r.ctl.set_position_goal(r.ctl.status().position)
    assert wait_for(lambda: r.ctl.status().mode == Mode.WATCHDOG)
    assert wait_for(lambda: not any(m.enabled for m in r.motors()))
    assert "watchdog" in r.ctl.status().reason
    with pytest.raises(EStop, match="watchdog"):
        r.ctl.set_position_goal(r.ctl.status().position)
    r.ctl.reset()
    assert r.ctl.status().mode == Mode.HOLD and all(m.enabled for m in r.motors())


@pytest.mark.slow  # a wall-clock bound: on a loaded host the threads wake late; the bound on a simulated clock is
# test_can_safety.py::test_watchdog_disables_within_one_period, the behaviour is the test above
def test_watchdog_disables_within_one_period_of_the_timeout(rig) -> None:
    timeout = 0.05
    r = rig(watchdog_s=timeout)
    r.ctl.start()
    r.ctl.set_position_goal(r.ctl.status().position)
    t_goal = time.monotonic()
    assert wait_for(lambda: r.ctl.status().mode == Mode.WATCHDOG, 1.0)
    assert wait_for(lambda: not any(m.enabled for m in r.motors()), 0.5)
    t_off = max(t for m in r.motors() for t, k in m.history if k == "disable")
    # one period (10 ms) plus thread wake-up slack on a shared machine (5 ms with SCHED_FIFO, 25 ms without it);
    # the exact one-period bound on a simulated clock is in test_safety
    slack = 0.005 if r.ctl.realtime else 0.025
    assert timeout < t_off - t_goal <= timeout + r.ctl.period + slack, t_off - t_goal
    assert "watchdog" in r.ctl.status().reason
    with pytest.raises(EStop, match="watchdog"):
        r.ctl.set_position_goal(r.ctl.status().position)
    r.ctl.reset()
    assert r.ctl.status().mode == Mode.HOLD and all(m.enabled for m in r.motors())


def test_watchdog_damping(rig) -> None:
    r = rig(watchdog_s=0.03, watchdog_action="damping", damping_kd=0.5)
    r.ctl.start()
    r.ctl.set_position_goal(r.ctl.status().position)
    assert wait_for(lambda: r.ctl.status().mode == Mode.WATCHDOG)
    assert wait_for(lambda: all(m.command.kp == 0.0 and abs(m.command.kd - 0.5) < 2e-3 for m in r.motors()))
    assert all(m.enabled for m in r.motors())


def assert_all_disabled(r: Rig) -> None:
    assert wait_for(lambda: not any(m.enabled for m in r.motors()))
    assert r.ctl.status().mode == Mode.ERROR


def test_discontinuity_is_refused(rig) -> None:
    r = rig()
    r.ctl.start()
    goal = np.array(r.ctl.status().position)
    goal[6] += 1.2  # left_pitch
    with pytest.raises(GoalRejected, match="discontinuity: motor left_pitch"):
        r.ctl.set_position_goal(goal)
    assert_all_disabled(r)
    assert "left_pitch" in r.ctl.status().reason
    with pytest.raises(EStop):
        r.ctl.set_position_goal(np.array(r.ctl.status().position))


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_goals_are_refused(rig, bad: float) -> None:
    r = rig()
    r.ctl.start()
    goal = np.array(r.ctl.status().position)
    goal[2] = bad
    with pytest.raises(GoalRejected, match="not finite.*right_slide"):
        r.ctl.set_position_goal(goal)
    assert_all_disabled(r)
    r2 = rig()
    r2.ctl.start()
    with pytest.raises(GoalRejected, match="kp not finite"):
        r2.ctl.set_position_goal(r2.ctl.status().position, kp=np.full(10, bad))
    assert_all_disabled(r2)


def test_goals_are_clipped_to_the_motor_limits_and_counted(rig, desc) -> None:
    r = rig()
    r.ctl.start()
    _, hi = motor_limits(desc)
    goal = start_pose(desc)
    goal[0] = hi[0] + 0.3  # right roll: upper limit 0.35, start -0.2 -> 0.85 is within the 1 rad threshold
    sent = r.ctl.set_position_goal(goal)
    r.ctl.set_position_goal(goal)
    assert sent[0] == hi[0]
    assert r.ctl.status().clip_counts == (2,) + (0,) * 9
    assert r.ctl.status().mode == Mode.RUN


def test_a_silent_motor_faults_the_controller(rig) -> None:
    r = rig()
    r.ctl.start()
    for _ in range(5):
        r.ctl.set_position_goal(r.ctl.status().position)
        time.sleep(0.01)
    assert r.ctl.status().mode == Mode.RUN, r.ctl.status().reason
    r.banks["can1"].set_faults("left_slide", Faults(silent=True))
    t0 = time.monotonic()
    while r.ctl.status().mode == Mode.RUN and time.monotonic() - t0 < 10.0:  # a hang guard
        r.ctl.set_position_goal(r.ctl.status().position)
        time.sleep(0.01)
    assert_all_disabled(r)
    assert "stale feedback: motor left_slide" in r.ctl.status().reason


def test_a_motor_fault_code_faults_the_controller(rig) -> None:
    r = rig()
    r.ctl.start()
    r.banks["can0"].set_faults("right_pitch", Faults(error_code=1))
    assert wait_for(lambda: r.ctl.status().mode == Mode.ERROR)
    assert_all_disabled(r)
    assert "right_pitch reports error code 1" in r.ctl.status().reason


def test_a_missing_motor_stops_the_start(rig) -> None:
    r = rig()
    r.banks["can0"].set_faults("right_foot_outer", Faults(silent=True))
    with pytest.raises(StaleFeedback, match="right_foot_outer"):
        r.ctl.start()
    assert wait_for(lambda: not any(m.enabled for m in r.motors()))


def test_malformed_and_unknown_frames_are_ignored_and_counted(rig, desc) -> None:
    r = rig()
    r.ctl.start()
    intruder = can.Bus(interface="virtual", channel=r.channels["can0"])
    r.buses.append(intruder)
    rng = desc.motors[0].model
    junk = [can.Message(arbitration_id=0, data=bytes([77, 1, 2, 3, 4, 5]), is_extended_id=False),  # unknown id 77
            can.Message(arbitration_id=0, data=bytes([1, 2, 3]), is_extended_id=False),  # too short
            can.Message(arbitration_id=0x7FF, data=bytes(0), is_extended_id=False),
            can.Message(arbitration_id=0x40, is_error_frame=True, data=bytes(8)),  # bus-off error frame
            can.Message(arbitration_id=1, is_remote_frame=True, dlc=8, is_extended_id=False)]
    for _ in range(3):
        for m in junk:
            intruder.send(m)
        r.ctl.set_position_goal(r.ctl.status().position)
        time.sleep(0.01)
    mgr = r.ctl.managers[0]
    assert wait_for(lambda: mgr.stats().ignored == 15)
    s = mgr.stats()
    assert (s.unknown_ids, s.malformed, s.error_frames, s.bus_off) == (3, 9, 3, 3)
    for _ in range(10):
        r.ctl.set_position_goal(r.ctl.status().position)
        time.sleep(0.01)
    st = r.ctl.status()
    assert st.mode == Mode.RUN and mgr.reader_alive and rng.name == "AK80-80"
    assert dict(st.buses)["can0"].bus_off == 3 and dict(st.buses)["can1"].ignored == 0
    assert st.temperature == (30.0,) * 10 and st.error == (0,) * 10


def test_wrong_length_replies_are_counted(rig) -> None:
    r = rig(stale_periods=50)
    r.ctl.start()
    r.banks["can1"].set_faults("left_roll", Faults(wrong_length=4))
    mgr = r.ctl.managers[1]
    assert wait_for(lambda: mgr.stats().malformed >= 5)
    assert mgr.reader_alive


SIGNAL_SCRIPT = textwrap.dedent("""
    import json, sys, time, uuid
    import can, numpy as np
    from slider_stack.robot import description as D
    from slider_stack.hardware.can.controller import MotorController, install_signal_handlers
    from slider_stack.hardware.can.emulator import EmulatorPeer, MotorBank
    desc = D.default()
    host, banks = {}, {}
    for b in ("can0", "can1"):
        ch = uuid.uuid4().hex
        host[b] = can.Bus(interface="virtual", channel=ch)
        banks[b] = MotorBank.from_description(desc, b)
        EmulatorPeer(can.Bus(interface="virtual", channel=ch), banks[b]).start()
    ctl = MotorController.from_description(desc, host).start()
    install_signal_handlers(ctl)
    try:
        print("ready", flush=True)
        while True:
            ctl.set_position_goal(ctl.status().position)
            time.sleep(0.01)
    finally:
        time.sleep(0.05)
        enabled = [m.enabled for bank in banks.values() for m in bank.motors.values()]
        print(json.dumps({"enabled": enabled, "mode": ctl.status().mode.value}), flush=True)
""")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signals_disable_the_motors_before_exit(sig: int) -> None:
    proc = subprocess.Popen([sys.executable, "-c", SIGNAL_SCRIPT], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    assert proc.stdout.readline().strip() == "ready"
    time.sleep(0.2)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=20)
    result = json.loads(out.strip().splitlines()[-1])
    assert result == {"enabled": [False] * 10, "mode": "stopped"}
    assert proc.returncode == (128 + signal.SIGTERM if sig == signal.SIGTERM else -signal.SIGINT), err


def test_controller_config_from_dict() -> None:
    cfg = ControllerConfig.from_dict({"rate_hz": 200, "safety": {"watchdog_s": 0.04, "watchdog_action": "damping"}})
    assert cfg.safety.watchdog_s == 0.04 and cfg.rate_hz == 200
    with pytest.raises(ValueError, match="unknown key"):
        ControllerConfig.from_dict({"rate": 100})
    with pytest.raises(ValueError, match="unknown key"):
        ControllerConfig.from_dict({"safety": {"timeout": 1}})


def test_motor_limits_from_the_description(desc) -> None:
    lo, hi = motor_limits(desc)
    names = [m.name for m in desc.motors]
    i = names.index("right_roll")
    assert (lo[i], hi[i]) == desc.joint("right_hip_roll").limits
    i = names.index("left_foot_inner")
    assert (lo[i], hi[i]) == desc.ankle.motor_limits
    i = names.index("right_slide")  # the stroke (-0.35..0.26 m / 0.0085) exceeds the protocol's +-12.5 rad
    assert (lo[i], hi[i]) == (-12.5, 12.5)
    assert P.ENABLE  # the codec the controller sends through


def test_motor_limits_follow_direction_and_offset_through_the_transmission(desc) -> None:
    import tomllib

    from slider_stack.robot import description as D

    with D.default_path().open("rb") as f:
        raw = tomllib.load(f)
    raw = D.merge_overlay(raw, {"motors": [{"name": "right_roll", "direction": -1, "zero_offset": 0.5},
                                           {"name": "left_slide", "zero_offset": 1.0}]})
    lo, hi = motor_limits(D.from_dict(raw))
    assert (lo[0], hi[0]) == pytest.approx((-0.35 + 0.5, 1.57 + 0.5))  # theta = q / direction + offset
    r = desc.slide_ratio
    assert (lo[7], hi[7]) == pytest.approx((-12.5, min(12.5, 0.26 / r + 1.0)))


def test_on_replies_runs_each_tick_with_that_ticks_replies(rig) -> None:
    # no wall-clock thresholds: one call per tick (counted), and each call sees replies newer than the last call's
    # (the tick's own, waited for: 5 Hz leaves 160 ms for the emulated motors' ~1 ms answers, a loaded host's too)
    r = rig(rate_hz=5.0, reply_wait_s=0.16, stale_periods=10)
    seen: list[tuple[int, float, float]] = []  # (ticks, call time, oldest reply stamp)

    def publish() -> None:
        stamps = [s.stamp for mgr in r.ctl.managers for s in mgr.states()]
        seen.append((r.ctl.status().ticks, time.monotonic(), min(stamps)))

    r.ctl.on_replies = publish
    r.ctl.start()
    assert wait_for(lambda: len(seen) >= 6)
    calls = list(seen)
    assert [c[0] for c in calls] == list(range(calls[0][0], calls[0][0] + len(calls)))  # one call per tick
    for before, after in zip(calls, calls[1:]):
        assert after[2] > before[1], "a call saw a reply older than the previous call"
    r.ctl.on_replies = lambda: 1 / 0  # a failing publisher is counted, the loop goes on
    ticks = r.ctl.status().ticks
    assert wait_for(lambda: r.ctl.reply_callback_errors >= 2 and r.ctl.status().ticks > ticks + 1)


@pytest.mark.parametrize("send_on_goal", [True, False])
def test_send_on_goal_commands_a_goal_as_it_arrives(rig, desc, send_on_goal: bool) -> None:
    # counted in ticks, not timed: at 4 Hz a goal set just after a tick has 250 ms before the next; with
    # send_on_goal it reaches the motor with no tick between, without it only the next tick sends it
    r = rig(send_on_goal=send_on_goal, rate_hz=4.0, ramp_s=0.0, watchdog_s=60.0)
    r.ctl.start()
    base = start_pose(desc)
    r.ctl.set_position_goal(base)
    for k in range(2):
        ticks = r.ctl.status().ticks
        assert wait_for(lambda: r.ctl.status().ticks > ticks)  # just after a tick
        ticks, sends = r.ctl.status().ticks, r.ctl.goal_sends
        goal = base.copy()
        goal[0] += 0.01 * (k + 1) * (-1) ** k
        r.ctl.set_position_goal(goal)
        assert wait_for(lambda: abs(r.motors()[0].command.p - goal[0]) < 2e-3)
        sent_at = r.ctl.status().ticks
        if send_on_goal:
            assert sent_at == ticks and r.ctl.goal_sends == sends + 1
        else:
            assert sent_at == ticks + 1 and r.ctl.goal_sends == 0


def test_a_late_bus_at_start_up_does_not_fault_the_first_tick(rig) -> None:
    # can1 answers the start-up frames 300 ms after can0: more than the 250 ms staleness limit (25 periods, a
    # margin for a loaded host). start() must hand the loop fresh replies from every bus (not can0's from before
    # can1's wait), or the first tick faults: "stale feedback: motor right_roll has not replied for 3xx ms"
    r = rig(stale_periods=25)
    for m in r.desc.motors:
        if m.bus == "can1":
            r.banks["can1"].set_faults(m.name, Faults(late_s=0.3))
    r.ctl.start()
    for m in r.desc.motors:
        if m.bus == "can1":
            r.banks["can1"].set_faults(m.name)  # on time from here on: only the start-up is under test
    assert wait_for(lambda: r.ctl.status().ticks >= 2)
    st = r.ctl.status()
    assert st.mode == Mode.HOLD, st.reason


def test_a_late_bus_asked_again_does_not_leave_the_other_stale(rig) -> None:
    # can1's motors answer 280-300 ms late, 20 ms apart: after the first wait both buses look older than a
    # period (as when a loaded host delays the starting thread), so both are asked again; can1's second answer
    # then takes 300 ms more and leaves can0's fresh replies 300 ms old at the first tick, past the 250 ms
    # limit, unless start() asks can0 once more
    r = rig(stale_periods=25)
    can1 = [m.name for m in r.desc.motors if m.bus == "can1"]
    for i, name in enumerate(can1):
        r.banks["can1"].set_faults(name, Faults(late_s=0.3 if i == 0 else 0.28))
    r.ctl.start()
    for name in can1:
        r.banks["can1"].set_faults(name)
    assert wait_for(lambda: r.ctl.status().ticks >= 2)
    st = r.ctl.status()
    assert st.mode == Mode.HOLD, st.reason


def test_gain_band_and_slew_on_the_bus(rig, desc) -> None:
    """Gains outside the band are clipped (counted), kp reaches the motors no faster than the slew, NaN gains
    are refused; the MIT frames the emulated motors decode carry them."""
    r = rig(kp_band=(0.5, 1.5), kd_band=(0.0, 1.0), kp_slew_per_s=2.0)
    t_start = time.monotonic()  # before the first command: every elapsed time below is an upper bound
    r.ctl.start()
    nominal = np.array([m.kp for m in desc.motors])
    pose = start_pose(desc)
    seen, elapsed = [], []
    for _ in range(30):
        r.ctl.set_position_goal(pose, kp=nominal * 3.0, kd=np.array([m.kd for m in desc.motors]) * 2)
        time.sleep(0.01)
        seen.append([m.command.kp for m in r.motors()])
        elapsed.append(time.monotonic() - t_start)
    seen, elapsed = np.array(seen), np.array(elapsed)
    assert r.ctl.gain_clip_counts == (30,) * 10
    assert np.all(seen <= 1.5 * nominal * 1.01 + 0.15)  # never above the band (protocol rounding)
    # at 2 nominal/s kp leaves the nominal (the first command's) no faster than 2 nominal x the time since the
    # start, however late a loaded host runs the ticks (the 0.5 nominal step to the band's edge takes 0.25 s)
    assert np.all(seen <= nominal * (1.0 + 2.0 * elapsed[:, None]) + 0.15)
    with pytest.raises(GoalRejected, match="kd not finite"):
        r.ctl.set_position_goal(pose, kd=np.full(10, np.nan))
    assert_all_disabled(r)

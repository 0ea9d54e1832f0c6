"""The composed loop in lockstep with an injected clock: nominal ticks and the fault drills.

The whole component runs (``ControlLoop.tick``: refresh write, reply wait, read, FK, estimator, policy, IK,
safety, write, handoff) against emulated AK motors through the real MIT codec and Pico lines through the real
decoder (``control.lockstep``); every time below is the injected clock's, none is the wall clock's.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from slider_stack.control.core import Inputs, LoopConfig, LoopCore, load_policy
from slider_stack.control.lockstep import FakeClock, LockstepImu, LockstepIO
from slider_stack.control.loop import SNAP, ControlLoop, Handoff
from slider_stack.control.watchdog import Heartbeat, read_beat, watchdog_step, WatchdogState
from slider_stack.robot import description as D

POLICY = Path(__file__).resolve().parents[2] / "policies" / "walk.onnx"
TWIN_SAFETY = {"discontinuity_rad": [1.0, 1.0, 24.0, 1.5, 1.5, 1.0, 1.0, 24.0, 1.5, 1.5]}
PERIOD = 0.01


@pytest.fixture(scope="module")
def policy():
    return load_policy(str(POLICY), D.default(), 1.0)


class Rig:
    """The loop on emulated motors and lines; ``run(seconds, on_tick)`` steps it at 100 Hz."""

    def __init__(self, policy, **cfg):
        self.desc = D.default()
        self.clock = FakeClock()
        self.core = LoopCore(self.desc, LoopConfig.from_dict({"action_scale": 1.0, "safety": TWIN_SAFETY, **cfg}),
                             policy)
        self.io = LockstepIO(self.desc, self.clock)
        self.imu = LockstepImu(self.clock)
        self.loop = ControlLoop(self.core, self.io, self.imu, handoff=Handoff(rows=4096), clock=self.clock)
        self.loop.start(thread=False)
        self.t0 = self.clock()
        self.log: list[tuple[float, str, list[bool], int]] = []  # time, mode, motors enabled, policy steps

    def run(self, seconds, enable_at=0.3, on_tick=None):
        for _ in range(round(seconds / PERIOD)):
            now = self.clock()
            t = now - self.t0
            if on_tick is not None:
                on_tick(t)
            self.loop.inputs = Inputs(enable=t >= enable_at, operator_t=now, v_ref=(0.5, 0.0))
            self.loop.tick(now)
            self.log.append((t, self.core.state.mode.value, self.io.enabled, self.core.counts.policy_steps))
            self.clock.t = now + PERIOD

    def all_off_at(self) -> float:
        return next((t for t, _, en, _ in self.log if not any(en)), math.inf)


def test_nominal_ticks_walk_the_policy_with_every_stage_timed(policy):
    rig = Rig(policy)
    rig.run(1.2)
    st = rig.loop.stats()
    assert st["mode"] == "run" and all(rig.io.enabled)
    assert st["policy_steps"] == 45  # 50 Hz from 0.3 s on: every 2nd tick
    assert st["skipped_stale"] == 0 and st["estimator_health"] == {"ok": 120}
    for stage in ("refresh", "refresh_write", "reply_wait", "read", "fk", "policy", "ik", "safety", "write",
                  "estimate", "handoff", "tick"):
        assert st["loop_stage_us"][stage]["n"] > 0, stage
    assert st["loop_stage_us"]["policy"]["n"] == 60  # the policy stage runs on every 2nd tick only
    assert st["loop_latency_us"]["n"] == st["policy_steps"]  # one latency per policy command
    # the ring carries every tick's joint state and the policy's goals to the DDS side
    row = np.zeros(rig.loop.handoff.buf.shape[1])
    rows = []
    while rig.loop.handoff.take(row):
        rows.append(row.copy())
    assert len(rows) == 120 and sum(r[SNAP["has_goal"]][0] for r in rows) == st["policy_steps"]
    assert np.all(np.isfinite(rows[-1][SNAP["q"]]))


def test_full_ring_drops_and_counts_never_blocks(policy):
    rig = Rig(policy)
    rig.loop.handoff = Handoff(rows=8)
    rig.run(0.5)
    assert rig.loop.handoff.pushed == 8 and rig.loop.handoff.dropped == 42


def test_drill_motor_silent_disables_every_motor(policy):
    rig = Rig(policy)
    rig.run(1.0, on_tick=lambda t: rig.io.silence("right_pitch") if abs(t - 0.6) < 1e-6 else None)
    off = rig.all_off_at()
    stale = rig.core.safety.stale_periods * PERIOD
    assert 0.6 + stale - PERIOD <= off <= 0.6 + stale + 2 * PERIOD
    assert rig.core.state.mode.value == "error" and "right_pitch" in rig.core.state.reason


def test_drill_bus_silent_disables_both_buses(policy):
    rig = Rig(policy)
    rig.run(1.0, on_tick=lambda t: rig.io.silence("can1") if abs(t - 0.6) < 1e-6 else None)
    assert rig.all_off_at() <= 0.6 + rig.core.safety.stale_periods * PERIOD + 2 * PERIOD
    assert not any(rig.io.enabled)  # the other bus too
    assert "stale feedback" in rig.core.state.reason


def test_drill_imu_unplugged_stops_the_policy_then_the_watchdog_disables(policy):
    rig = Rig(policy)

    def unplug(t):
        if abs(t - 1.0) < 1e-6:
            rig.imu.unplugged = True

    rig.run(2.5, on_tick=unplug)
    steps_at = {round(t, 2): s for t, _, _, s in rig.log}
    # the estimate goes degraded once the last line is older than max_imu_age_s: no policy step after that
    max_age = rig.core.est.config.max_imu_age_s
    assert steps_at[2.49] == steps_at[round(1.0 + max_age + 2 * PERIOD, 2)]
    assert rig.core.counts.skipped_stale > 0
    off = rig.all_off_at()
    wd = rig.core.safety.watchdog_s
    assert 1.0 + wd - PERIOD <= off <= 1.0 + max_age + wd + 3 * PERIOD
    assert rig.core.state.mode.value == "watchdog"


def test_drill_serial_garbage_is_rejected_and_the_walk_goes_on(policy):
    rig = Rig(policy)
    rig.run(1.2, on_tick=lambda t: setattr(rig.imu, "garbage", t >= 0.5))
    st = rig.loop.stats()
    assert st["mode"] == "run" and all(rig.io.enabled)
    assert st["skipped_stale"] == 0 and st["policy_steps"] == 45
    assert rig.imu.decoder.stats.rejected > 100  # every garbage line counted, none used


def test_drill_loop_killed_watchdog_disables_within_100ms(policy, tmp_path):
    """The loop's heartbeat stops mid-walk (its process killed): the watchdog's decision on the injected clock,
    its disable frames as slcan lines through the twin's adapter into the emulated motors."""
    from slider_stack.control.watchdog import _slcan_line
    from slider_stack.hardware.can import protocol as P
    from slider_stack.twin.slcan import SlcanAdapter

    rig = Rig(policy)
    hb = Heartbeat(tmp_path / "hb")
    rig.loop.heartbeat = hb
    hb.arm(int(rig.clock() * 1e9))
    ns = lambda: int(rig.clock() * 1e9)  # noqa: E731 - the heartbeat on the injected clock
    rig.run(0.6)  # the loop beats every tick
    killed = rig.clock()  # no tick, no beat from here on: the process is gone (its pid still answers here)
    assert all(rig.io.enabled)
    bank = rig.io.banks
    adapters = {b: SlcanAdapter(lambda m, b=b: [msg for _, msg in bank[b].handle(m, rig.clock())]) for b in bank}
    for a in adapters.values():
        a.feed(b"S8\rO\r")
    ids = {b: [m.can_id for m in bank[b].motors.values()] for b in bank}
    state, sent_at = WatchdogState(), math.inf
    while rig.clock() - killed < 0.2:
        beat = read_beat(hb.path)
        state, fire = watchdog_step(state, beat, ns(), alive=True, timeout_s=0.05)
        if fire:
            sent_at = min(sent_at, rig.clock())
            for b, a in adapters.items():
                a.feed(b"".join(_slcan_line(i, P.DISABLE) for i in ids[b]))
        rig.clock.advance(0.005)
    assert not any(rig.io.enabled)
    assert sent_at - killed <= 0.1
    assert "no heartbeat" in state.reason


def test_watchdog_waits_one_look_after_its_own_stall_but_not_for_a_dead_process(tmp_path):
    """A machine-wide stall stops the watchdog and the loop alike: the heartbeat looks old on the watchdog's
    first look after it, but the loop gets a poll period to beat again; a stale beat on the next look trips."""
    hb = Heartbeat(tmp_path / "hb")
    hb.arm(0)
    ms = 1_000_000
    s, fire = watchdog_step(WatchdogState(), read_beat(hb.path), 80 * ms, True, 0.05, gap_s=0.075)
    assert not fire  # the watchdog itself was away 75 ms: not judged on this look
    s, fire = watchdog_step(s, read_beat(hb.path), 85 * ms, True, 0.05, gap_s=0.005)
    assert fire and "no heartbeat for 85 ms" in s.reason  # still stale a normal poll later: the loop is stuck
    hb.arm(100 * ms)
    hb.beat(180 * ms)  # the loop was stalled with it and beat again right after
    s, fire = watchdog_step(WatchdogState(), read_beat(hb.path), 182 * ms, True, 0.05, gap_s=0.075)
    assert not fire
    s, fire = watchdog_step(WatchdogState(), read_beat(hb.path), 182 * ms, False, 0.05, gap_s=0.075)
    assert fire and "gone" in s.reason  # a dead process is judged at once, stall or not


def test_watchdog_stands_down_on_a_clean_stop_and_rearms_on_a_new_loop(tmp_path):
    hb = Heartbeat(tmp_path / "hb")
    hb.arm(0)
    hb.disarm(1_000)
    s, fire = watchdog_step(WatchdogState(), read_beat(hb.path), 10**10, alive=False, timeout_s=0.05)
    assert not fire  # disarmed: the loop disabled the motors itself
    hb.arm(2 * 10**10)
    s, fire = watchdog_step(s, read_beat(hb.path), 2 * 10**10 + 10**6, alive=False, timeout_s=0.05)
    assert fire and "gone" in s.reason and s.rounds_left == 2
    for _ in range(2):
        s, fire = watchdog_step(s, read_beat(hb.path), 3 * 10**10, alive=False, timeout_s=0.05)
        assert fire
    s, fire = watchdog_step(s, read_beat(hb.path), 3 * 10**10, alive=False, timeout_s=0.05)
    assert not fire  # three rounds, then quiet until a new armed beat


def test_estop_and_goal_jump_latch_and_disable(policy):
    rig = Rig(policy)
    rig.run(0.5)
    now = rig.clock()
    rig.loop.inputs = Inputs(enable=True, estop=True, operator_t=now)
    rig.loop.tick(now)
    assert rig.core.state.mode.value == "error" and "e-stop" in rig.core.state.reason
    assert not any(rig.io.enabled)


def test_bad_config_names_the_field():
    with pytest.raises(ValueError, match="bogus"):
        LoopConfig.from_dict({"bogus": 1})
    with pytest.raises(ValueError, match="watchdog_s"):
        LoopConfig.from_dict({"safety": {"watchdog_s": -1}})
    with pytest.raises(ValueError, match="kalman.bogus"):
        LoopConfig.from_dict({"estimator_config": {"kalman": {"bogus": 1}}})
    with pytest.raises(ValueError, match="estimator"):
        LoopConfig(estimator="magic")


def test_shared_memory_ring_and_block_cross_a_process_boundary(tmp_path):
    """The loop's side and the bridge's side of the shared memory, the bridge in another process."""
    import subprocess
    import sys

    from slider_stack.control.shm import ShmBlock, ShmRing

    ring = ShmRing.create(tmp_path / "ring", 4, 3)
    block = ShmBlock(tmp_path / "inputs", 2, create=True)
    for i in range(6):  # two more than fit: dropped and counted, never blocking
        row = ring.claim()
        if row is not None:
            row[:] = (i, i * 10, i * 100)
            ring.commit()
    assert ring.dropped == 2 and ring.pushed == 4
    code = ("import sys, numpy as np; from slider_stack.control.shm import ShmRing, ShmBlock\n"
            "r = ShmRing.attach(sys.argv[1]); out = np.zeros(3); got = []\n"
            "while r.take(out): got.append(int(out[1]))\n"
            "b = ShmBlock(sys.argv[2], 2, create=False); b.write(np.array([7.0, 8.0])); print(got)")
    done = subprocess.run([sys.executable, "-c", code, str(tmp_path / "ring"), str(tmp_path / "inputs")],
                          capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[0, 10, 20, 30]"
    assert ring.claim() is not None  # the consumer's reads freed the ring
    out = np.zeros(2)
    assert block.read_new(out) and list(out) == [7.0, 8.0]
    assert not block.read_new(out)  # unchanged since: nothing new
    with pytest.raises(FileNotFoundError):
        ShmRing.attach(tmp_path / "nope")


def test_watchdog_disable_sender_writes_slcan_lines_to_the_adapters_tty(tmp_path):
    """The watchdog's real sender on a pty: the twin's slcan adapter parses its lines into the emulated motors."""
    import os

    from slider_stack.control.watchdog import DisableSender
    from slider_stack.hardware.can.emulator import MotorBank
    from slider_stack.hardware.can import protocol as P
    from slider_stack.twin.slcan import SlcanAdapter

    desc = D.default()
    bank = MotorBank.from_description(desc, "can1")
    for m in bank.motors.values():
        m.receive(P.ENABLE, 0.0)
    adapter = SlcanAdapter(lambda msg: [r for _, r in bank.handle(msg, 1.0)])
    adapter.feed(b"S8\rO\r")
    master, slave = os.openpty()
    try:
        sender = DisableSender({"interface": "slcan_chunked", "channel": os.ttyname(slave)},
                               [m.can_id for m in bank.motors.values()])
        sender.send()
        adapter.feed(os.read(master, 4096))
        sender.close()
    finally:
        os.close(master)
        os.close(slave)
    assert sender.sent == 1 and sender.errors == 0
    assert not any(m.enabled for m in bank.motors.values())
    with pytest.raises(ValueError, match="ak_emulator"):
        DisableSender({"interface": "ak_emulator", "channel": "can0"}, [1])


def test_a_killed_process_is_gone_for_the_watchdog_before_it_is_reaped():
    import signal
    import subprocess
    import sys

    from slider_stack.control.watchdog import pid_alive

    p = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        assert pid_alive(p.pid)
        p.send_signal(signal.SIGKILL)
        for _ in range(200):  # the kernel's exit, not a wall-clock bound: poll until the state changes
            if not pid_alive(p.pid):
                break
            os_sleep = __import__("time").sleep
            os_sleep(0.01)
        assert not pid_alive(p.pid)  # a zombie: killed, not yet reaped
    finally:
        p.wait()


def test_the_loop_refuses_a_policy_trained_with_other_gains():
    import dataclasses

    desc = D.default()
    stiffer = dataclasses.replace(desc, motors=tuple(dataclasses.replace(m, kp=m.kp * 2) for m in desc.motors))
    with pytest.raises(ValueError, match="kp"):
        load_policy(str(POLICY), stiffer, 1.0)


def test_a_late_loop_learns_the_watchdog_disabled_its_motors_and_latches(policy, tmp_path):
    """A loop that was only late (not dead) must not go on commanding motors its watchdog disabled."""
    from slider_stack.control.watchdog import mark_tripped

    rig = Rig(policy)
    rig.loop.heartbeat = hb = Heartbeat(tmp_path / "hb")
    hb.arm(int(rig.clock() * 1e9))
    rig.run(0.3)
    rig.clock.advance(0.06)  # a 60 ms stall: no tick, no beat
    state, fire = watchdog_step(WatchdogState(), read_beat(hb.path), int(rig.clock() * 1e9), True, 0.05)
    assert fire
    rig.io.disable_all()  # what the watchdog's frames did
    mark_tripped(hb.path)
    rig.run(0.05)
    assert rig.core.state.mode.value == "error" and "watchdog" in rig.core.state.reason
    assert not any(rig.io.enabled)
    hb.arm(int(rig.clock() * 1e9))
    assert not hb.tripped()  # a new start clears it


def test_watchdog_disable_sender_on_a_shared_can_bus():
    """socketcan-like buses (python-can's virtual here): the watchdog's own socket on the loop's bus."""
    import can

    from slider_stack.control.watchdog import DisableSender
    from slider_stack.hardware.can import protocol as P

    peer = can.Bus(interface="virtual", channel="i19-watchdog")
    try:
        sender = DisableSender({"interface": "virtual", "channel": "i19-watchdog"}, [1, 2, 3])
        sender.send()
        got = [peer.recv(timeout=1.0) for _ in range(3)]
        sender.close()
    finally:
        peer.shutdown()
    assert [(m.arbitration_id, bytes(m.data)) for m in got] == [(i, P.DISABLE) for i in (1, 2, 3)]
    with pytest.raises(ValueError, match="bogus"):
        DisableSender({"interface": "virtual", "channel": "x", "bogus": 1}, [1])


def test_the_loops_processes_need_only_the_robots_base_install():
    """control/, the loop's node, its bridge and watchdog import no simulator-only or training package."""
    import subprocess
    import sys

    blocked = ("gymnasium", "matplotlib", "imageio", "scipy", "vqf", "torch", "stable_baselines3", "tqdm")
    code = ("import sys\n" + "".join(f"sys.modules[{m!r}] = None\n" for m in blocked) +
            "import slider_stack.nodes.control_loop, slider_stack.nodes.loop_bridge, slider_stack.nodes.loop_watchdog\n"
            "from slider_stack.control import core, loop, shm, watchdog\n"
            "from slider_stack.robot import description as D\n"
            f"core.load_policy({str(POLICY)!r}, D.default(), 0.75)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_drill_bridge_died_stale_operator_stops_the_policy_then_the_watchdog_disables(policy):
    """The DDS bridge (the operator's only way in) dies: its last inputs age, the policy stops, the motors go off."""
    rig = Rig(policy)
    frozen = {}

    def bridge(t):
        if t >= 0.6 and not frozen:
            frozen["inputs"] = rig.loop.inputs

    for _ in range(round(2.0 / PERIOD)):
        now = rig.clock()
        t = now - rig.t0
        bridge(t)
        rig.loop.inputs = frozen.get("inputs") or Inputs(enable=t >= 0.3, operator_t=now, v_ref=(0.5, 0.0))
        rig.loop.tick(now)
        rig.log.append((t, rig.core.state.mode.value, rig.io.enabled, rig.core.counts.policy_steps))
        rig.clock.t = now + PERIOD
    cfg = rig.core.cfg
    off = rig.all_off_at()
    assert 0.6 + cfg.max_operator_age_s + rig.core.safety.watchdog_s - 2 * PERIOD <= off \
        <= 0.6 + cfg.max_operator_age_s + rig.core.safety.watchdog_s + 3 * PERIOD
    assert rig.core.state.mode.value == "watchdog" and rig.core.counts.skipped_disabled > 0


@pytest.mark.parametrize("before", [True, False])
def test_the_policy_acts_on_the_previous_or_this_ticks_estimate(policy, before):
    """act_before_estimate: the policy sees the estimate of the tick before (the estimator runs after the write);
    off: this tick's joint state goes through the estimator first."""
    rig = Rig(policy, act_before_estimate=before)
    seen = []
    step = rig.core.policy.step

    def spy(inputs, state):
        seen.append(rig.core.joint_t - rig.core.estimate.t)
        return step(inputs, state)

    rig.core.policy.step = spy
    rig.run(0.6)
    assert rig.core.counts.policy_steps == 15 and len(seen) == 15
    assert all(abs(age - (PERIOD if before else 0.0)) < 1e-9 for age in seen), seen

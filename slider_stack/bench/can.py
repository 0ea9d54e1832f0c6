"""CAN stack: command/reply round trip of five emulated motors on one bus, and 100 Hz control-loop jitter.

Runs on python-can's virtual bus with the AK emulator as the peer (everything in one process, so the emulator's
own work is part of the round trip). Baselines in the same run: a bare python-can ping-pong of five frames, and a
bare sleep loop at the same rate (the OS's floor). Targets: roundtrip_us_p99 <= 1500, loop_jitter_us_p99 <= 1000.
"""

from __future__ import annotations

import argparse
import threading
import time
import uuid
from typing import Any

import can
import numpy as np

from slider_stack.hardware.can.controller import ControllerConfig, MotorController
from slider_stack.hardware.can.emulator import EmulatorPeer, MotorBank
from slider_stack.hardware.can.manager import MotorManager, set_realtime
from slider_stack.latency import percentiles
from slider_stack.robot import description as D
from slider_stack.service import ServiceThread


def add_arguments(p: argparse.ArgumentParser) -> None:
    """--cycles and --seconds."""
    p.add_argument("--cycles", type=int, default=2000, help="round trips to time (default 2000)")
    p.add_argument("--seconds", type=float, default=10.0, help="control loop run time, s (default 10)")
    p.add_argument("--realtime-priority", type=int, default=50,
                   help="SCHED_FIFO priority of the stack's threads for the headline numbers, as deployed on the "
                   "robot (default 50; 0 = normal priority only). Normal-priority numbers are always reported too")


def _pair(tag: str) -> tuple[can.BusABC, can.BusABC]:
    ch = f"bench-{tag}-{uuid.uuid4().hex[:8]}"
    return can.Bus(interface="virtual", channel=ch), can.Bus(interface="virtual", channel=ch)


def _percentiles_us(x: list[float]) -> tuple[float | None, ...]:
    return percentiles(x, scale=1e6)


def bare_pingpong(n: int) -> list[float]:
    """Round trips (s) of five frames echoed by a bare python-can thread: the transport's floor."""
    host, peer = _pair("bare")
    stop = threading.Event()

    def echo() -> None:
        while not stop.is_set():
            m = peer.recv(timeout=0.05)
            if m is not None:
                peer.send(can.Message(arbitration_id=0, data=bytes([m.arbitration_id, 0, 0, 0, 0, 0, 0, 0]),
                                      is_extended_id=False))

    echoer = ServiceThread(echo, "bench-echo", stop).start()
    out = []
    try:
        for _ in range(n):
            t0 = time.perf_counter()
            for i in range(1, 6):
                host.send(can.Message(arbitration_id=i, data=bytes(8), is_extended_id=False))
            got = 0
            while got < 5:
                if host.recv(timeout=0.05) is not None:
                    got += 1
                else:
                    break
            out.append(time.perf_counter() - t0)
    finally:
        echoer.stop()
        host.shutdown()
        peer.shutdown()
    return out


def manager_roundtrip(desc: D.RobotDescription, n: int, realtime_priority: int | None = None
                      ) -> tuple[list[float], int, bool]:
    """Round trips (s) of one MotorManager.cycle over the five motors of can0 with emulated motors; misses; RT."""
    host, peer_bus = _pair("rt")
    prio = realtime_priority
    peer = EmulatorPeer(peer_bus, MotorBank.from_description(desc, "can0"), realtime_priority=prio).start()
    mgr = MotorManager.from_description(host, desc, "can0")
    mgr.realtime_priority = prio
    mgr.start()
    out, misses = [], 0
    result: dict[str, Any] = {}

    def timed() -> None:  # the caller's thread, as the control thread would be
        result["rt"] = set_realtime(prio)
        _cycles(mgr, desc, n, out, result)

    try:
        run = ServiceThread(timed, "bench-roundtrip").start()
        run.join()  # the timed cycles end by themselves
        run.check()
        misses = result["misses"]
    finally:
        mgr.close()
        peer.close()
        host.shutdown()
        peer_bus.shutdown()
    return out, misses, bool(result.get("rt"))


def _cycles(mgr: MotorManager, desc: D.RobotDescription, n: int, out: list[float], result: dict[str, Any]) -> None:
    """Time ``n`` cycles (after 50 warm-up) holding the enabled motors in place; appends to ``out``."""
    misses = 0
    mgr.enable()
    mgr.wait_replies(0.0, 1.0)
    pos = np.array([s.position for s in mgr.states()])
    kp = np.array([m.kp for m in desc.motors if m.bus == "can0"])
    kd = np.array([m.kd for m in desc.motors if m.bus == "can0"])
    for i in range(n + 50):
        t0 = time.perf_counter()
        _, ok = mgr.cycle(pos, 0.0, kp, kd, 0.0, timeout=0.05)
        if i >= 50:
            out.append(time.perf_counter() - t0)
            misses += not ok
    mgr.disable()
    result["misses"] = misses


def bare_loop(rate_hz: float, seconds: float) -> list[float]:
    """Lateness (s) of a bare sleep loop at ``rate_hz`` doing nothing: the scheduler's floor."""
    period = 1.0 / rate_hz
    ev = threading.Event()
    late = []
    next_t = time.monotonic() + period
    end = next_t + seconds
    while next_t < end:
        d = next_t - time.monotonic()
        if d > 0:
            ev.wait(d)
        late.append(time.monotonic() - next_t)
        next_t += period
    return late


def controller_jitter(desc: D.RobotDescription, seconds: float,
                      realtime_priority: int | None = None) -> tuple[list[float], dict[str, Any]]:
    """Tick lateness (s) of the 100 Hz control thread driving ten emulated motors on two buses, goals at 50 Hz."""
    pairs = {b: _pair(b) for b in ("can0", "can1")}
    peers = [EmulatorPeer(p, MotorBank.from_description(desc, b)).start() for b, (_, p) in pairs.items()]
    ctl = MotorController.from_description(desc, {b: h for b, (h, _) in pairs.items()}, ControllerConfig(realtime_priority=realtime_priority))
    try:
        ctl.start()
        hold = np.array(ctl.status().position)
        t_end = time.monotonic() + seconds
        k = 0
        while time.monotonic() < t_end:
            ctl.set_position_goal(hold + 0.05 * np.sin(2 * np.pi * 0.5 * k / desc.policy_rate_hz))
            k += 1
            time.sleep(1.0 / desc.policy_rate_hz)
        st = ctl.status()
        info = {"mode": st.mode.value, "ticks": st.ticks, "overruns": st.overruns, "realtime": ctl.realtime}
        late = list(ctl.tick_lateness)[5:]
    finally:
        ctl.stop()
        for p in peers:
            p.close()
        for h, p in pairs.values():
            h.shutdown()
            p.shutdown()
    return late, info


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Run both measurements (real-time and normal priority) and their baselines; JSON-ready dict."""
    desc = D.default()
    n = getattr(args, "cycles", 2000)
    seconds = getattr(args, "seconds", 10.0)
    prio = getattr(args, "realtime_priority", 50) or None
    out: dict[str, Any] = {}
    variants = [("", prio), ("normal_", None)] if prio else [("", None)]
    for tag, pr in variants:
        rt, misses, got_rt = manager_roundtrip(desc, n, pr)
        late, info = controller_jitter(desc, seconds, pr)
        rt50, rt99 = _percentiles_us(rt)
        j50, j99 = _percentiles_us([abs(x) for x in late])
        out.update({
            f"{tag}roundtrip_us_p50": round(rt50, 1),
            f"{tag}roundtrip_us_p99": round(rt99, 1),
            f"{tag}roundtrip_misses": misses,
            f"{tag}loop_jitter_us_p50": round(j50, 1),
            f"{tag}loop_jitter_us_p99": round(j99, 1),
            f"{tag}loop_jitter_us_max": round(max(abs(x) for x in late) * 1e6, 1),
            f"{tag}loop_ticks": info["ticks"],
            f"{tag}loop_overruns": info["overruns"],
            f"{tag}loop_final_mode": info["mode"],
            f"{tag}realtime": bool(got_rt and info["realtime"]),
        })
    b50, b99 = _percentiles_us(bare_pingpong(n))
    _, bj99 = _percentiles_us([abs(x) for x in bare_loop(desc.motor_rate_hz, min(seconds, 3.0))])
    out.update({
        "baseline_pingpong_us_p50": round(b50, 1),
        "baseline_pingpong_us_p99": round(b99, 1),
        "roundtrip_vs_baseline_p50": round(out["roundtrip_us_p50"] / b50, 2),
        "baseline_sleep_jitter_us_p99": round(bj99, 1),
        "targets": {"roundtrip_us_p99": 1500, "loop_jitter_us_p99": 1000},
        "pass": bool(out["roundtrip_us_p99"] <= 1500 and out["loop_jitter_us_p99"] <= 1000),
        "realtime_priority": prio,
        "cycles": n,
        "seconds": seconds,
    })
    return out

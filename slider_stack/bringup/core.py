"""Bring-up's pure core: scan findings, the command guard, homing, offsets, rotor turns, judging a motion.

No I/O and no clock here: every function takes what the motors replied (motor frame, rad at the output), the
description and the settings, and returns a decision. The shells (``session.py``) feed it real or twin replies.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from slider_stack.bringup.config import BringupConfig, ModelLimits
from slider_stack.hardware.can import protocol as P
from slider_stack.kinematics.transmission import Transmission
from slider_stack.robot import description as D

# ------------------------------------------------------------------------------------------------ scan


@dataclass(frozen=True)
class ProbeReply:
    """What one probe got back: the bus, the id probed, byte 0 of the reply, its length, position (rad, decoded
    with the described motor's ranges where there is one), error code (None on 6/7-byte firmwares)."""

    bus: str
    probed_id: int
    reply_id: int
    length: int
    position: float = math.nan
    error: int | None = None


@dataclass(frozen=True)
class Finding:
    """One mismatch between the bus and the description: kind, the motor (or id) it concerns, what to do."""

    kind: str
    motor: str
    message: str

    def as_dict(self) -> dict[str, str]:
        """JSON-able."""
        return {"kind": self.kind, "motor": self.motor, "message": self.message}


def compare_scan(desc: D.RobotDescription, replies: Iterable[ProbeReply], cfg: BringupConfig) -> list[Finding]:
    """Every mismatch between what answered and the description: missing, on the wrong bus, extra, another
    reply length (firmware/model), a firmware fault, a position at its range's end."""
    got = {(r.bus, r.reply_id): r for r in replies}
    expected = {(m.bus, m.can_id): m for m in desc.motors}
    out: list[Finding] = []
    explained: set[tuple[str, int]] = set()
    for (bus, cid), m in expected.items():
        r = got.get((bus, cid))
        if r is None:
            other = [b for (b, i) in got if i == cid and b != bus and (b, i) not in expected]
            if other:
                explained.add((other[0], cid))
                out.append(Finding("wrong_bus", m.name, f"{m.name} (id {cid}) answers on {other[0]}, the "
                                   f"description puts it on {bus}: swap the leg's CAN cables or fix the file"))
            else:
                out.append(Finding("missing", m.name, f"{m.name} (id {cid} on {bus}) does not answer: check its "
                                   "power, CAN wiring and termination, and its id in the CubeMars tool"))
            continue
        want = cfg.expected_reply_length(m)
        if r.length != want:
            out.append(Finding("reply_length", m.name, f"{m.name} (id {cid} on {bus}) replies {r.length} bytes, "
                               f"the {m.model.name} firmware the description expects sends {want}: another "
                               "firmware or another model; check it in the CubeMars tool (its ranges may differ)"))
        if r.error:
            out.append(Finding("fault", m.name, f"{m.name} reports firmware error {r.error} "
                               f"({P.ERROR_CODES.get(r.error, 'unknown')})"))
        if math.isfinite(r.position) and abs(r.position) >= m.model.p_max * 0.999:
            out.append(Finding("saturated", m.name, f"{m.name} reads {r.position:+.3f} rad, the end of its "
                               f"+-{m.model.p_max} rad protocol range: its true angle is unknown (jig it near "
                               "its nominal pose, or zero it in the CubeMars tool)"))
    for key, r in got.items():
        if key not in expected and key not in explained:
            out.append(Finding("extra", f"id {key[1]}", f"id {key[1]} answers on {key[0]} ({r.length}-byte "
                               "replies) but the description has no motor there"))
    return out


# ------------------------------------------------------------------------------------------------ guard


def bound_command(cmd: P.Command, position: float, velocity: float, torque_limit: float, kp_max: float,
                  kd_max: float, speed_max: float) -> tuple[P.Command, bool]:
    """The command a bring-up motion may send: gains and speed clamped, and kp, kd and the feed-forward scaled
    down together so the MIT law's torque at the measured state stays within ``torque_limit``; (command, whether
    anything was bounded). A non-finite state sends no gains at all."""
    if not (math.isfinite(position) and math.isfinite(velocity)):
        return P.Command(p=0.0, v=0.0, kp=0.0, kd=0.0, t=0.0), True
    kp, kd = min(max(cmd.kp, 0.0), kp_max), min(max(cmd.kd, 0.0), kd_max)
    v = min(max(cmd.v, -speed_max), speed_max)
    t = min(max(cmd.t, -torque_limit), torque_limit)
    tau = kp * (cmd.p - position) + kd * (v - velocity) + t
    bounded = (kp, kd, v, t) != (cmd.kp, cmd.kd, cmd.v, cmd.t)
    if abs(tau) > torque_limit:
        s = torque_limit / abs(tau)
        kp, kd, t = kp * s, kd * s, t * s
        bounded = True
    return P.Command(p=cmd.p, v=v, kp=kp, kd=kd, t=t), bounded


def command_torque(cmd: P.Command, position: float, velocity: float) -> float:
    """The MIT law's torque of ``cmd`` at a state (Nm): what the motor applies until the next command."""
    return cmd.kp * (cmd.p - position) + cmd.kd * (cmd.v - velocity) + cmd.t


# ------------------------------------------------------------------------------------------------ homing


@dataclass(frozen=True)
class HomingParams:
    """One homing run (motor frame): ``sign`` +1/-1 toward the stop, speed (rad/s), kd, feed-forward cap (Nm),
    the velocity below which it is stalled, for how long (s), the most it may travel (rad), the time limit (s)."""

    sign: float
    speed: float
    kd: float
    torque_cap: float
    stall_speed: float
    stall_s: float
    max_travel: float
    timeout_s: float

    @classmethod
    def for_motor(cls, sign: float, lim: ModelLimits, expected_travel: float, cfg: BringupConfig) -> HomingParams:
        """Homing toward ``sign`` with ``lim``'s speed and torques; it may travel the expected distance plus the
        range margin (so the joint stays within its limit + margin even if the stop is missing or the motor is
        reversed)."""
        return cls(sign, lim.home_speed, lim.home_kd, lim.home_torque, 0.25 * lim.home_speed, cfg.stall_s,
                   expected_travel + cfg.range_margin, cfg.home_timeout_s)


@dataclass(frozen=True)
class HomingState:
    """Homing progress: phase, start time and position, the integrated feed-forward (Nm), since when it is
    stalled, the positions seen while stalled, the result (the stop's position, rad) or why it failed."""

    phase: Literal["move", "done", "failed"] = "move"
    t0: float = math.nan
    start: float = math.nan
    t_ff: float = 0.0
    stalled_since: float = math.nan
    stall_positions: tuple[float, ...] = ()
    stop: float = math.nan
    reason: str = ""


def homing_step(st: HomingState, position: float, velocity: float, now: float, dt: float,
                p: HomingParams) -> tuple[HomingState, P.Command]:
    """One tick of homing with kp = 0: command ``sign * speed`` with kd and a feed-forward integrated from the
    velocity error (capped), so the joint moves at the commanded speed against gravity; stalled (velocity below
    ``stall_speed`` for ``stall_s`` with the feed-forward at its cap) means the stop. Pure."""
    if st.phase != "move":
        return st, P.Command(p=position, v=0.0, kp=0.0, kd=p.kd, t=0.0)
    if math.isnan(st.t0):
        st = replace(st, t0=now, start=position)
    travel = p.sign * (position - st.start)
    v_cmd = p.sign * p.speed
    if travel > p.max_travel:
        return replace(st, phase="failed", reason=f"travelled {travel:.3f} rad without meeting a stop (at most "
                       f"{p.max_travel:.3f} expected): reversed motor, another joint on this id, or no stop"), \
            P.Command(p=position, v=0.0, kp=0.0, kd=p.kd, t=0.0)
    if travel < -p.max_travel:
        return replace(st, phase="failed", reason=f"moved {-travel:.3f} rad the wrong way: the load drives it"), \
            P.Command(p=position, v=0.0, kp=0.0, kd=p.kd, t=0.0)
    if now - st.t0 > p.timeout_s:
        return replace(st, phase="failed", reason=f"no stall within {p.timeout_s:.0f} s (travel {travel:.3f} rad)"), \
            P.Command(p=position, v=0.0, kp=0.0, kd=p.kd, t=0.0)
    ki = p.torque_cap / (0.5 * p.speed)  # the cap is reached half a second into a stall
    t_ff = min(max(st.t_ff + ki * (v_cmd - velocity) * dt, -p.torque_cap), p.torque_cap)
    pushing = p.sign * t_ff >= 0.9 * p.torque_cap
    if abs(velocity) < p.stall_speed and pushing:
        since = now if math.isnan(st.stalled_since) else st.stalled_since
        seen = st.stall_positions + (position,)
        if now - since >= p.stall_s:
            stop = float(np.median(seen))
            return replace(st, phase="done", stop=stop, t_ff=t_ff, stalled_since=since, stall_positions=seen), \
                P.Command(p=position, v=0.0, kp=0.0, kd=p.kd, t=0.0)
        st = replace(st, stalled_since=since, stall_positions=seen)
    else:
        st = replace(st, stalled_since=math.nan, stall_positions=())
    return replace(st, t_ff=t_ff), P.Command(p=position, v=v_cmd, kp=0.0, kd=p.kd, t=t_ff)


def approach_step(t_ff: float, position: float, velocity: float, target: float, dt: float,
                  p: HomingParams) -> tuple[float, P.Command, bool]:
    """One tick of the way back from a stop (kp = 0, as homing): toward ``target`` at up to twice the homing
    speed (gravity helps it down), slowing within the last 0.25 s of travel; (feed-forward, command, arrived)."""
    err = target - position
    v_cmd = max(-2.0 * p.speed, min(2.0 * p.speed, 4.0 * err))
    ki = p.torque_cap / (0.5 * p.speed)
    t_ff = min(max(t_ff + ki * (v_cmd - velocity) * dt, -p.torque_cap), p.torque_cap)
    done = abs(err) < 0.01 and abs(velocity) < p.stall_speed
    return t_ff, P.Command(p=position, v=v_cmd, kp=0.0, kd=p.kd, t=t_ff), done


# ------------------------------------------------------------------------------------------------ offsets


def reference_pose(desc: D.RobotDescription, cfg: BringupConfig) -> dict[str, tuple[str, float]]:
    """Per motor, its calibration reference: (method, joint value at the reference), the stop's description
    limit or the jig's pose (the nominal); ankle motors: ``jig`` with the nominal foot."""
    out: dict[str, tuple[str, float]] = {}
    for m in desc.motors:
        method = cfg.method(m)
        if m.role == "ankle":
            if method != "jig":
                raise ValueError(f"bring-up: ankle motor {m.name} can only be calibrated in a jig, not {method}")
            out[m.name] = ("jig", 0.0)
            continue
        j = desc.joint(m.joint)
        if method == "jig":
            out[m.name] = ("jig", j.nominal)
        elif m.role == "slide":
            raise ValueError(f"bring-up: slide motor {m.name} cannot home against a stop: its stops lie outside the "
                             "protocol's position range; use methods.slide = 'jig'")
        else:
            out[m.name] = (method, j.limits[0] if method == "stop_lower" else j.limits[1])
    return out


def described_angles(desc: D.RobotDescription, joint_values: Mapping[str, float]) -> dict[str, float]:
    """The motor angle (rad, motor frame, the description's offsets) of each motor with its joint(s) at the
    given values and every other joint at its nominal."""
    q = np.array(desc.nominal_pose, dtype=float)
    idx = {n: i for i, n in enumerate(desc.joint_names)}
    for name, val in joint_values.items():
        q[idx[name]] = val
    theta = Transmission.from_description(desc).joint_to_motor(q, check_motor_limits=False).pos
    return {m.name: float(th) for m, th in zip(desc.motors, theta)}


def motor_sign(motor: D.Motor, method: str) -> float:
    """The motor-frame direction of homing toward ``method``'s stop (+1 toward the joint's upper limit)."""
    toward = 1.0 if method == "stop_upper" else -1.0
    return toward * motor.direction


def calibrated_offsets(desc: D.RobotDescription, readings: Mapping[str, float],
                       references: Mapping[str, tuple[str, float]]) -> dict[str, float]:
    """Each motor's zero offset from its reading at its reference (the stop reached, the jig): the description's
    offset plus what the motor reads beyond the described angle there."""
    out = {}
    for m in desc.motors:
        if m.name not in readings:
            continue
        _, value = references[m.name]
        joint = m.joint if m.role != "ankle" else None
        desc_angle = described_angles(desc, {joint: value} if joint else {})[m.name]
        out[m.name] = m.zero_offset + (readings[m.name] - desc_angle)
    return out


# ------------------------------------------------------------------------------------------------ rotor turns


@dataclass(frozen=True)
class TurnCheck:
    """One motor's rotor-turn check: whole turns k it reads away from the calibration, the residual (rad),
    whether k is unique, and the message."""

    motor: str
    turns: int
    residual: float
    unique: bool
    message: str


def resolve_turns(motor: D.Motor, reading: float, expected: float, tol: float, max_turns: int = 3) -> TurnCheck:
    """Which whole rotor turn (2*pi/gear) explains ``reading`` against the calibration's ``expected`` reading of
    the same pose, within ``tol`` (motor rad): unique (one k within tol, the rest beyond 2 tol) or ambiguous."""
    turn = 2.0 * math.pi / motor.model.gear
    ks = range(-max_turns, max_turns + 1)
    res = {k: abs(reading - k * turn - expected) for k in ks}
    best = min(res, key=res.get)  # type: ignore[arg-type]
    others = sorted(v for k, v in res.items() if k != best)
    unique = res[best] <= tol and others[0] > 2 * tol
    if not unique:
        msg = (f"{motor.name}: reads {reading:+.4f} rad where the calibration read {expected:+.4f}; no whole rotor "
               f"turn ({turn:.4f} rad) explains it within {tol:.3f} rad: the pose is not the calibration's (re-hang "
               f"and refit the jig) or the turn is ambiguous; re-home it: slider bringup calibrate")
    elif best == 0:
        msg = f"{motor.name}: as calibrated ({res[0]:.4f} rad off)"
    else:
        msg = (f"{motor.name}: reads {best:+d} rotor turn(s) ({best * turn:+.4f} rad) away from its calibration: "
               "it was powered up away from its calibration pose")
    return TurnCheck(motor.name, best, res[best], unique, msg)


# ------------------------------------------------------------------------------------------------ motions


def judge_motion(name: str, commanded: float, moved: float) -> str | None:
    """None if the motor's own replies show it moved as commanded (rad, motor frame); else what is wrong."""
    if abs(moved) < 0.3 * abs(commanded):
        return (f"{name} did not move ({moved:+.4f} of {commanded:+.4f} rad commanded): blocked (jig? stop?), or "
                "the frames to its id drive a joint that cannot move")
    ratio = moved / commanded
    if ratio < 0 or not 0.5 <= ratio <= 1.5:
        return (f"{name} moved {moved:+.4f} rad for {commanded:+.4f} commanded: its position range is not the "
                "described model's (another model or firmware)")
    return None


def expected_joint_motion(desc: D.RobotDescription, motor: D.Motor, delta: float,
                          at: Sequence[float] | None = None) -> np.ndarray:
    """The joint displacement (joint order) the description predicts for ``motor`` moving by ``delta`` motor rad
    alone (the others held), from the joint pose ``at`` (default the nominal)."""
    tr = Transmission.from_description(desc)
    q0 = np.array(at if at is not None else desc.nominal_pose, dtype=float)
    th = np.array(tr.joint_to_motor(q0, check_motor_limits=False).pos, dtype=float)
    i = desc.motor_names.index(motor.name)
    th1 = th.copy()
    th1[i] += delta
    return np.asarray(tr.motor_to_joint(th1, guess=q0).pos, dtype=float) - q0


def describe_motion(desc: D.RobotDescription, dq: np.ndarray) -> str:
    """Words for a joint displacement, for the person watching (the biggest joint and the way it goes)."""
    i = int(np.argmax(np.abs(dq)))
    j = desc.joints[i]
    pos = dq[i] > 0
    ax = np.array(j.axis)
    if j.kind == "slide":
        way = "shortens (foot up)" if pos == (ax[2] > 0) else "lengthens (foot down)"
    elif j.group in ("hip_roll", "hip_pitch"):
        d = np.cross(ax * (1 if pos else -1), [0.0, 0.0, -0.5])  # where a point below the joint goes
        way = {0: "forward" if d[0] > 0 else "backward", 1: "to the robot's left" if d[1] > 0 else
               "to the robot's right"}[int(np.argmax(np.abs(d[:2])))]
        way = f"swings the leg {way}"
    elif j.group == "foot_pitch":
        d = np.cross(ax * (1 if pos else -1), [0.1, 0.0, 0.0])
        way = "tilts the toe up" if d[2] > 0 else "tilts the toe down"
    else:
        d = np.cross(ax * (1 if pos else -1), [0.0, 0.05, 0.0])
        way = "raises the foot's left edge" if d[2] > 0 else "raises the foot's right edge"
    others = [desc.joints[k].name for k in np.flatnonzero(np.abs(dq) > 0.3 * abs(dq[i])) if k != i]
    extra = f" (with {', '.join(others)})" if others else ""
    return f"{j.name} {way}{extra}"


def min_jerk(s: float) -> float:
    """The minimum-jerk ramp 0 -> 1 over s in [0, 1] (zero speed and acceleration at both ends)."""
    s = min(max(s, 0.0), 1.0)
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


def imu_problem(gyro: Sequence[float] | None, quat: Sequence[float] | None, still: tuple[float, float]) -> str | None:
    """None if the torso is upright and still (the robot hangs quietly); else what the IMU says."""
    if gyro is None or quat is None:
        return "no IMU sample: is the Pico connected (slider imu monitor)?"
    w = float(np.linalg.norm(gyro))
    if w > still[0]:
        return f"the torso turns at {w:.2f} rad/s (limit {still[0]}): the robot is not hanging still"
    qw, qx, qy, _ = (float(x) for x in quat)
    tilt = 2.0 * math.asin(min(1.0, math.sqrt(qx * qx + qy * qy)))
    if tilt > still[1]:
        return f"the torso is tilted {math.degrees(tilt):.0f} deg (limit {math.degrees(still[1]):.0f}): hang it level"
    return None

"""Bring-up's shell: the tick loop over a robot (``io.FrameIO``), its safety, and the four procedures.

Every tick (``BringupConfig.rate_hz``) every described motor gets a frame: an enabled one its bounded command
(the keep-alive its firmware's CAN timeout needs), every other one a disable frame (so nothing not in use can
be enabled, and every motor's position is read). A tick aborts the run (all motors disabled, ``BringupAbort``)
when an enabled motor stops answering, any motor turns faster than its model's bring-up speed, a calibrated
joint leaves its description limits by more than ``range_margin``, the hung torso moves, or a question goes
unanswered for ``operator_timeout_s``. Commands are bounded by ``core.bound_command`` (torque, gains, speed).

Procedures (``scan``, ``calibrate``, ``check``, ``stand``) return a report dict; the decisions are in ``core``.
Not ``MotorController``: it enables every motor at once and holds with the walking gains; bring-up enables one
motor at a time, homes with kp = 0, polls the others with disable frames and needs each reply's raw length. The
codec, the models' ranges and the transmission are the stack's own.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from slider_stack.bringup import core as C
from slider_stack.bringup.config import BringupConfig
from slider_stack.bringup.io import FrameIO
from slider_stack.bringup.log import BringupLog
from slider_stack.bringup.operator import Operator, Question
from slider_stack.hardware.can import protocol as P
from slider_stack.hardware.can.models import motor_ranges
from slider_stack.kinematics.transmission import Transmission
from slider_stack.robot import description as D


class BringupAbort(Exception):
    """The run stopped: every motor was disabled; ``reason`` says why."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


class Refused(Exception):
    """A procedure will not go on (nothing is enabled past this point); ``findings`` name every problem."""

    def __init__(self, reason: str, findings: Iterable[C.Finding] = ()) -> None:
        super().__init__(reason)
        self.reason = reason
        self.findings = list(findings)


@dataclass
class MotorLive:
    """What bring-up knows of one motor now (motor frame)."""

    position: float = math.nan
    velocity: float = math.nan
    torque: float = math.nan
    stamp: float = -math.inf
    length: int = 0
    error: int | None = None


class Session:
    """One bring-up run on ``io``: the description bring-up trusts (``desc``; calibrated once ``trusted``)."""

    def __init__(self, io: FrameIO, desc: D.RobotDescription, cfg: BringupConfig, operator: Operator,
                 log: BringupLog | None = None) -> None:
        self.io, self.desc, self.cfg, self.operator = io, desc, cfg, operator
        self.log = log or BringupLog()
        self.period = 1.0 / cfg.rate_hz
        self.ranges = {m.name: motor_ranges(m) for m in desc.motors}
        self.by_id = {(m.bus, m.can_id): m for m in desc.motors}
        self.live = {m.name: MotorLive() for m in desc.motors}
        self.enabled: set[str] = set()
        self.commands: dict[str, P.Command] = {}
        self.max_torque = {m.name: 0.0 for m in desc.motors}
        self.bounded = {m.name: 0 for m in desc.motors}
        self.max_enabled = 0
        self.trusted = False  # the description's offsets hold: joint positions (and their range check) are known
        self.hung = True  # the torso must stay still (the gantry) until the operator lowers it
        self.max_excursion = 0.0  # the farthest a calibrated joint got beyond its limits (joint units)
        self._last_q: np.ndarray | None = None
        self._tr: tuple[D.RobotDescription, Any] | None = None
        self._enabled_at: dict[str, float] = {}

    # ------------------------------------------------------------------------------------------ the tick
    def tick(self, commands: Mapping[str, P.Command] | None = None) -> None:
        """One cycle: frames out, one period, replies in, safety checks (BringupAbort on a violation)."""
        if commands:
            self.commands.update(commands)
        sent: dict[str, dict[str, float]] = {}
        for m in self.desc.motors:
            if m.name in self.enabled:
                lv, lim = self.live[m.name], self.cfg.model_limits(m)
                r = self.ranges[m.name]
                cmd, bounded = C.bound_command(self.commands[m.name], lv.position, lv.velocity, lim.torque_nm,
                                               r.kp_max, r.kd_max, lim.speed)
                self.bounded[m.name] += int(bounded)
                tau = abs(C.command_torque(cmd, lv.position, lv.velocity)) if math.isfinite(lv.position) else 0.0
                self.max_torque[m.name] = max(self.max_torque[m.name], tau)
                self._send(m, P.encode_command(cmd, r))
                sent[m.name] = {"p": cmd.p, "v": cmd.v, "kp": cmd.kp, "kd": cmd.kd, "t": cmd.t, "tau": tau}
            else:
                self._send(m, P.DISABLE)
        self.io.wait(self.period)
        self._read()
        now = self.io.now()
        self.log.tick(now, {"cmd": sent, "pos": {n: lv.position for n, lv in self.live.items()},
                            "vel": {n: lv.velocity for n, lv in self.live.items()}})
        self._safety(now)

    def _send(self, m: D.Motor, data: bytes) -> None:
        try:
            self.io.send(m.bus, m.can_id, data)
        except Exception as e:  # noqa: BLE001 - any bus failure ends the run with the motors off
            self.abort(f"bus {m.bus}: sending to {m.name} (id {m.can_id}) failed: {e}")

    def _read(self) -> None:
        for bus, data, t in self.io.receive():
            if len(data) not in P.REPLY_LENGTHS:
                continue
            m = self.by_id.get((bus, data[0]))
            if m is None:
                continue
            r = P.decode_reply(data, self.ranges[m.name])
            self.live[m.name] = MotorLive(r.position, r.velocity, r.torque, t, len(data), r.error)

    def _safety(self, now: float) -> None:
        for m in self.desc.motors:
            lv = self.live[m.name]
            if m.name in self.enabled and now - max(lv.stamp, self._enabled_at.get(m.name, now)) > \
                    self.cfg.stale_ticks * self.period:
                self.abort(f"{m.name} (id {m.can_id} on {m.bus}) stopped answering while enabled")
            if math.isfinite(lv.velocity) and abs(lv.velocity) > self.cfg.model_limits(m).speed:
                self.abort(f"{m.name} turns at {lv.velocity:+.2f} rad/s, faster than the bring-up's "
                           f"{self.cfg.model_limits(m).speed} rad/s")
            if m.name in self.enabled and lv.error:
                self.abort(f"{m.name} reports firmware error {lv.error} ({P.ERROR_CODES.get(lv.error, '?')})")
        if self.trusted:
            q = self.joint_positions()
            if q is not None:
                lo, hi = np.array(self.desc.joint_lower), np.array(self.desc.joint_upper)
                over = np.maximum(lo - q, q - hi)
                self.max_excursion = max(self.max_excursion, float(over.max()))
                i = int(np.argmax(over))
                if over[i] > self.cfg.range_margin:
                    self.abort(f"{self.desc.joints[i].name} at {q[i]:+.3f} is {over[i]:.3f} beyond its limits "
                               f"{list(self.desc.joints[i].limits)} (margin {self.cfg.range_margin})")
        if self.hung and self.enabled:
            s = self.io.imu()
            w = None if s is None else float(np.linalg.norm(s.gyro))
            if w is not None and w > self.cfg.imu_still[0]:
                self.abort(f"the torso turns at {w:.2f} rad/s while the robot should hang still: not on the gantry?")

    def joint_positions(self) -> np.ndarray | None:
        """Joint positions from the latest replies through the trusted description (None if one is missing)."""
        pos = [self.live[m.name].position for m in self.desc.motors]
        if not all(math.isfinite(p) for p in pos):
            return None
        if self._tr is None or self._tr[0] is not self.desc:
            self._tr = (self.desc, Transmission.from_description(self.desc))
        try:
            q = self._tr[1].motor_to_joint(pos, guess=self._last_q).pos
        except ValueError:
            return None
        self._last_q = np.asarray(q, dtype=float)
        return self._last_q

    def abort(self, reason: str) -> None:
        """Disable every motor (a few times, a frame can be lost) and raise BringupAbort."""
        self.disable_all()
        self.log.event(self.io.now(), "abort", reason)
        raise BringupAbort(reason)

    def disable_all(self) -> None:
        """Disable frames to every described motor (never raises: the signal handler calls this)."""
        self.enabled.clear()
        for _ in range(3):
            for m in self.desc.motors:
                try:
                    self.io.send(m.bus, m.can_id, P.DISABLE)
                except Exception:  # noqa: BLE001 - try every motor whatever one bus does
                    pass

    # ------------------------------------------------------------------------------------------ helpers
    def enable(self, names: Iterable[str]) -> None:
        """Enable motors (each holds where it is with zero gains until its first command)."""
        for n in names:
            if n in self.enabled:
                continue
            m = self.desc.motor(n)
            lv = self.live[n]
            if not math.isfinite(lv.position):
                self.abort(f"{n} has not answered: it cannot be enabled")
            self._send(m, P.ENABLE)
            self.enabled.add(n)
            self._enabled_at[n] = self.io.now()
            self.commands[n] = P.Command(p=lv.position, v=0.0, kp=0.0, kd=0.0, t=0.0)
        self.max_enabled = max(self.max_enabled, len(self.enabled))
        self.log.event(self.io.now(), "enable", ", ".join(sorted(names)), enabled=len(self.enabled))

    def disable(self, names: Iterable[str]) -> None:
        """Disable motors (the next ticks keep sending them disable frames)."""
        for n in list(names):
            self.enabled.discard(n)
            self._send(self.desc.motor(n), P.DISABLE)

    def hold(self, n: str, kp: float, kd: float, p: float | None = None) -> P.Command:
        """A hold command for motor ``n`` at ``p`` (default: where it is)."""
        lv = self.live[n]
        return P.Command(p=lv.position if p is None else p, v=0.0, kp=kp, kd=kd, t=0.0)

    def run(self, seconds: float, commands: Mapping[str, P.Command] | None = None) -> None:
        """Tick for ``seconds`` with the present commands."""
        for _ in range(max(1, round(seconds / self.period))):
            self.tick(commands)
            commands = None

    def ask(self, q: Question) -> str:
        """Ask the operator, holding the motors meanwhile; no answer in time disables them (BringupAbort)."""
        self.log.event(self.io.now(), "question", q.text, action=q.action)
        self.operator.begin(q)
        t0 = self.io.now()
        while True:
            a = self.operator.poll()
            if a is not None:
                self.log.event(self.io.now(), "answer", a)
                return a.strip()
            if self.io.now() - t0 > self.cfg.operator_timeout_s:
                self.abort(f"the operator did not answer within {self.cfg.operator_timeout_s:.0f} s: motors disabled")
            self.tick()

    def require(self, action: str, text: str) -> None:
        """An action the operator must do and confirm (``y``); anything else refuses."""
        if self.ask(Question("action", text, action=action)).lower() not in ("y", "yes"):
            raise Refused(f"the operator did not confirm: {text}")

    def read_positions(self, ticks: int = 5) -> dict[str, float]:
        """Each answering motor's median position over a few ticks (motor frame)."""
        seen: dict[str, list[float]] = {m.name: [] for m in self.desc.motors}
        for _ in range(ticks):
            self.tick()
            for n, lv in self.live.items():
                if math.isfinite(lv.position) and self.io.now() - lv.stamp < 2 * self.period:
                    seen[n].append(lv.position)
        return {n: float(np.median(v)) for n, v in seen.items() if v}

    def check_imu(self) -> None:
        """Refuse unless the IMU says the torso hangs upright and still."""
        self.run(0.1)
        s = self.io.imu()
        problem = C.imu_problem(None if s is None else s.gyro, None if s is None else s.quat, self.cfg.imu_still)
        if problem:
            raise Refused(f"IMU: {problem}")

    # ------------------------------------------------------------------------------------------ motions
    def move_alone(self, n: str, delta: float, seconds: float = 0.6) -> float:
        """Move motor ``n`` by ``delta`` (motor rad) with its low check gains while every other motor keeps
        what it does; returns what the replies say it moved. The motor is left holding at the new position."""
        m = self.desc.motor(n)
        lim = self.cfg.model_limits(m)
        was_enabled = n in self.enabled
        self.enable([n])
        if not was_enabled:
            self.run(0.1, {n: self.hold(n, lim.check_kp, lim.check_kd)})
        p0 = self.live[n].position
        start = self.commands[n].p if was_enabled else p0
        steps = max(1, round(seconds / self.period))
        for k in range(1, steps + 1):
            self.tick({n: P.Command(p=start + delta * C.min_jerk(k / steps), v=0.0, kp=lim.check_kp,
                                    kd=lim.check_kd, t=0.0)})
        self.run(0.2)
        return self.live[n].position - p0

    def direction_check(self, names: Iterable[str], at: np.ndarray | None = None) -> list[C.Finding]:
        """Each motor alone: a small move in its joint's positive direction, judged from its replies and by the
        operator (what moved, which way), then back. Returns the findings (empty: every motor as described)."""
        found: list[C.Finding] = []
        for n in names:
            m = self.desc.motor(n)
            amp = self.cfg.check_amp(m, self.desc)
            dq = C.expected_joint_motion(self.desc, m, amp, at)
            words = C.describe_motion(self.desc, dq)
            was_enabled = n in self.enabled
            self.operator.watch()
            moved = self.move_alone(n, amp)
            verdict = C.judge_motion(n, amp, moved)
            answer = self.ask(Question("motion", f"Motor {n} (id {m.can_id} on {m.bus}) moved {amp:+.3f} rad; "
                                       f"expected: {words}. Is that what moved?", action="motion",
                                       expected=tuple(float(x) for x in dq), joints=self.desc.joint_names))
            self.move_alone(n, -amp)
            if not was_enabled:
                self.disable([n])
            a = answer.lower()
            if verdict:
                found.append(C.Finding("no_motion" if "did not move" in verdict else "ranges", n, verdict))
            elif a in ("r", "reversed"):
                found.append(C.Finding("reversed", n, f"{n} (id {m.can_id}) moves its joint the other way: it is "
                                       "mounted reversed; flip its direction in the description (or rewire)"))
            elif a in ("x", "nothing"):
                found.append(C.Finding("no_motion", n, f"{n}: the replies show motion but the operator saw none"))
            elif a in self.desc.joint_names:
                found.append(C.Finding("mapping", n, f"{n} (id {m.can_id} on {m.bus}) moves {a}, not {m.joint}: "
                                       "its CAN id drives another motor (swapped ids or cables)"))
            elif a not in ("y", "yes"):
                found.append(C.Finding("unconfirmed", n, f"{n}: the operator answered {answer!r}"))
            self.log.event(self.io.now(), "direction", f"{n}: moved {moved:+.4f} of {amp:+.4f}; operator {answer!r}")
        return found


# ---------------------------------------------------------------------------------------------- procedures


def scan(s: Session) -> dict[str, Any]:
    """Probe every id on every bus with a disable frame (nothing is enabled); compare with the description.
    Replies are told apart by their byte 0 (the motor's id), not by timing: on a real bus they come late."""
    s.disable_all()
    frames: list[tuple[str, bytes]] = []
    for bus in s.io.buses:
        for cid in s.cfg.probe_ids:
            s.io.send(bus, cid, P.DISABLE)
            s.io.wait(0.001)
            frames += [(b, d) for b, d, _ in s.io.receive()]
    s.io.wait(0.1)
    frames += [(b, d) for b, d, _ in s.io.receive()]
    seen: dict[tuple[str, int], C.ProbeReply] = {}
    for b, data in frames:
        if not data or (b, data[0]) in seen:
            continue
        m = s.by_id.get((b, data[0]))
        pos, err = math.nan, None
        if m is not None and len(data) in P.REPLY_LENGTHS:
            rep = P.decode_reply(data, s.ranges[m.name])
            pos, err = rep.position, rep.error
        seen[(b, data[0])] = C.ProbeReply(b, data[0], data[0], len(data), pos, err)
    replies = list(seen.values())
    findings = C.compare_scan(s.desc, replies, s.cfg)
    for f in findings:
        s.log.event(s.io.now(), "finding", f.message, finding=f.kind, motor=f.motor)
    return {"ok": not findings, "answered": [{"bus": r.bus, "id": r.reply_id, "length": r.length}
                                             for r in replies], "findings": [f.as_dict() for f in findings]}


def _require_scan(s: Session) -> dict[str, Any]:
    out = scan(s)
    if not out["ok"]:
        raise Refused("the bus does not match the description; fix these first",
                      [C.Finding(**f) for f in out["findings"]])
    return out


def calibrate(s: Session) -> dict[str, Any]:
    """Zero offsets: scan, IMU still, the homed motors' (hip pitches') directions checked alone, each homed alone
    against its stop (kp = 0); hip rolls, slides and ankles read in the jig; the offsets and the record for the
    next start."""
    _require_scan(s)
    s.check_imu()
    s.require("hang", "Hang the robot on the gantry, feet clear of the ground, hip rolls, slides and feet in "
                      "the calibration jig. Ready?")
    refs = C.reference_pose(s.desc, s.cfg)
    hung = s.read_positions()
    homed = [m for m in s.desc.motors if refs[m.name][0] != "jig"]
    found = s.direction_check([m.name for m in homed])
    if found:
        raise Refused("direction check failed", found)
    stops: dict[str, float] = {}
    for m in homed:
        stops[m.name] = home(s, m, refs[m.name])
    s.run(1.0)  # the legs settle where they hang
    readings = {**{m.name: hung[m.name] for m in s.desc.motors if refs[m.name][0] == "jig"}, **stops}
    offsets = C.calibrated_offsets(s.desc, readings, refs)
    hung_end = s.read_positions()
    record = {"hung_readings": hung_end, "methods": {n: r[0] for n, r in refs.items()},
              "references": {n: r[1] for n, r in refs.items()}, "stops": stops,
              "description_offsets": {m.name: m.zero_offset for m in s.desc.motors}}
    s.log.event(s.io.now(), "calibrated", "offsets found", offsets=offsets)
    return {"ok": True, "offsets": offsets, "record": record}


def home(s: Session, m: D.Motor, ref: tuple[str, float]) -> float:
    """Home motor ``m`` alone against the stop ``ref`` names: kp = 0, kd times the speed plus a capped
    feed-forward; the stall (from velocity) is the stop. Returns the stop's reading (motor frame)."""
    method, q_stop = ref
    lim = s.cfg.model_limits(m)
    # where it starts, as far as the uncalibrated reading tells: up to half a rotor turn off either way
    start = m.direction * (s.live[m.name].position - m.zero_offset)
    expected = abs(q_stop - start) + math.pi / m.model.gear
    params = C.HomingParams.for_motor(C.motor_sign(m, method), lim, expected, s.cfg)
    s.enable([m.name])
    st = C.HomingState()
    s.log.event(s.io.now(), "homing", f"{m.name} toward its {method.split('_')[1]} stop")
    while st.phase == "move":
        lv = s.live[m.name]
        st, cmd = C.homing_step(st, lv.position, lv.velocity, s.io.now(), s.period, params)
        s.tick({m.name: cmd})
    # back to where it hung, as slowly and with the same bounded torque, then let go
    t_ff, t_end = st.t_ff, s.io.now() + params.timeout_s
    target = st.start if math.isfinite(st.start) else s.live[m.name].position
    while s.io.now() < t_end:
        lv = s.live[m.name]
        t_ff, cmd, done = C.approach_step(t_ff, lv.position, lv.velocity, target, s.period, params)
        s.tick({m.name: cmd})
        if done:
            break
    s.run(0.5, {m.name: P.Command(p=s.live[m.name].position, v=0.0, kp=0.0, kd=params.kd, t=0.0)})
    s.disable([m.name])
    if st.phase == "failed":
        raise Refused(f"homing {m.name} failed", [C.Finding("homing", m.name, f"{m.name}: {st.reason}")])
    s.log.event(s.io.now(), "stop", f"{m.name} stalled at {st.stop:+.5f} rad", stop=st.stop)
    return st.stop


def check(s: Session, record: Mapping[str, Any], keep: bool = False) -> dict[str, Any]:
    """Every start: scan, IMU, the rotor-turn check against the calibration (resolved with the operator's
    consent, or refused) before anything is enabled, the calibrated joints within their limits, then every motor
    held at low gains, the jig off, and each motor's direction checked alone. With ``keep`` the motors stay
    holding (for ``stand``); otherwise the jig goes back on and they are disabled."""
    _require_scan(s)
    s.check_imu()
    s.require("hang", "Hang the robot on the gantry, feet clear, hip rolls, slides and feet in the jig. Ready?")
    now = s.read_positions()
    corrections: dict[str, float] = {}
    turns = []
    problems: list[C.Finding] = []
    for m in s.desc.motors:
        expected = record["hung_readings"].get(m.name)
        if expected is None or m.name not in now:
            problems.append(C.Finding("turns", m.name, f"{m.name}: no reading to check its rotor turn"))
            continue
        jig = record["methods"].get(m.name) == "jig"
        tol = s.cfg.jig_tol if jig else s.cfg.hang_tol.get(s.desc.joint(m.joint).group, 0.05) / abs(
            m.direction)
        tc = C.resolve_turns(m, now[m.name], expected, tol)
        turns.append({"motor": m.name, "turns": tc.turns, "residual": tc.residual, "unique": tc.unique})
        if not tc.unique:
            problems.append(C.Finding("turns", m.name, tc.message))
        elif tc.turns != 0:
            s.log.event(s.io.now(), "rotor_turn", tc.message)
            a = s.ask(Question("accept", f"{tc.message}. Correct its zero offset by {tc.turns:+d} turn(s) "
                                         f"({tc.turns * 2 * math.pi / m.model.gear:+.4f} rad)?", action="accept"))
            if a.lower() not in ("y", "yes"):
                problems.append(C.Finding("turns", m.name, tc.message + "; not accepted: re-home it"))
            else:
                corrections[m.name] = tc.turns * 2.0 * math.pi / m.model.gear
    if problems:
        raise Refused("the rotor-turn check failed: nothing was enabled", problems)
    if corrections:
        s.desc = _with_offsets(s.desc, {n: s.desc.motor(n).zero_offset + d for n, d in corrections.items()})
    s.trusted = True
    q = s.joint_positions()
    if q is None:
        raise Refused("the joints' positions cannot be computed from the replies")
    lo, hi = np.array(s.desc.joint_lower), np.array(s.desc.joint_upper)
    over = np.maximum(lo - q, q - hi)
    if over.max() > s.cfg.range_margin:
        i = int(np.argmax(over))
        raise Refused(f"{s.desc.joints[i].name} reads {q[i]:+.3f}, outside its limits: calibration wrong?")
    names = list(s.desc.motor_names)
    s.enable(names)
    for k in range(1, 31):  # gains up from zero over 0.3 s
        a = k / 30
        s.tick({n: s.hold(n, a * s.cfg.model_limits(s.desc.motor(n)).check_kp,
                          a * s.cfg.model_limits(s.desc.motor(n)).check_kd, s.commands[n].p) for n in names})
    s.require("remove_jig", "Take the jig off (the motors hold the legs).")
    s.run(0.5)
    found = s.direction_check(names, at=s.joint_positions())
    out = {"ok": not found, "turns": turns, "corrections": corrections,
           "offsets": {m.name: m.zero_offset for m in s.desc.motors}, "findings": [f.as_dict() for f in found]}
    if found:
        try:  # the legs are held: jig them before they go limp
            s.require("fit_jig", "Fit the jig again: the check failed, the motors will go limp.")
        finally:
            s.disable_all()
        raise Refused("direction check failed: the robot is not enabled", found)
    if not keep:
        s.require("fit_jig", "Fit the jig again (the motors will go limp).")
        s.disable_all()
        s.run(0.1)
    return out


def stand(s: Session, record: Mapping[str, Any], release: bool = True, hold_s: float = 2.0) -> dict[str, Any]:
    """``check``, then with the operator's go-ahead the soft start from the measured pose to the nominal stance
    (minimum-jerk, gains ramped from the check's to the description's), the gantry lowered, released, standing
    judged from the IMU and the replies; the operator then takes the robot and the motors are disabled."""
    out = check(s, record, keep=True)
    s.require("go", f"Soft start to the nominal stance over {s.cfg.stand_s:.1f} s: go ahead?")
    names = list(s.desc.motor_names)
    tr = Transmission.from_description(s.desc)
    target = np.asarray(tr.joint_to_motor(np.array(s.desc.nominal_pose)).pos, dtype=float)
    start = np.array([s.commands[n].p for n in names])
    kp0 = np.array([s.cfg.model_limits(m).check_kp for m in s.desc.motors])
    kd0 = np.array([s.cfg.model_limits(m).check_kd for m in s.desc.motors])
    kp1 = np.array([m.kp for m in s.desc.motors])
    kd1 = np.array([m.kd for m in s.desc.motors])
    steps = max(1, round(s.cfg.stand_s / s.period))
    for k in range(1, steps + 1):
        a = C.min_jerk(k / steps)
        p = start + a * (target - start)
        s.tick({n: P.Command(p=float(p[i]), v=0.0, kp=float(kp0[i] + a * (kp1[i] - kp0[i])),
                             kd=float(kd0[i] + a * (kd1[i] - kd0[i])), t=0.0) for i, n in enumerate(names)})
    s.run(0.5)
    q = s.joint_positions()
    err = float(np.max(np.abs(q - np.array(s.desc.nominal_pose)))) if q is not None else math.inf
    if err > 0.05:
        s.disable_all()
        raise Refused(f"the soft start ended {err:.3f} from the nominal stance: the robot is not enabled further")
    s.require("lower", "Lower the gantry until the feet stand on the ground (the harness stays on).")
    s.hung = False
    s.run(1.0)
    standing: dict[str, Any] = {"soft_start_error": err}
    if release:
        s.require("release", "Release the harness: the robot stands on its own.")
        s.run(hold_s)
        im = s.io.imu()
        problem = C.imu_problem(np.zeros(3), None if im is None else im.quat, (math.inf, s.cfg.imu_still[1]))
        q = s.joint_positions()
        standing["stand_error"] = float(np.max(np.abs(q - np.array(s.desc.nominal_pose)))) if q is not None \
            else math.inf
        standing["imu"] = problem or "upright"
        if problem:
            s.disable_all()
            raise Refused(f"not standing: {problem}")
    s.require("catch", "Hold the robot or hook the harness on again: the motors go limp (then: slider walk).")
    s.disable_all()
    s.run(0.1)
    return {**out, **standing, "ok": True}


def _with_offsets(desc: D.RobotDescription, offsets: Mapping[str, float]) -> D.RobotDescription:
    motors = tuple(replace(m, zero_offset=offsets.get(m.name, m.zero_offset)) for m in desc.motors)
    return replace(desc, motors=motors)


def limits_summary(s: Session) -> dict[str, Any]:
    """What bounded the run: the largest commanded torque per motor against its limit, bounded commands, the
    most motors enabled at once, the farthest a calibrated joint went past its limits."""
    return {"max_command_torque_nm": {n: round(v, 4) for n, v in s.max_torque.items()},
            "torque_limit_nm": {m.name: s.cfg.model_limits(m).torque_nm for m in s.desc.motors},
            "bounded_commands": dict(s.bounded), "max_enabled_at_once": s.max_enabled,
            "max_limit_excursion": s.max_excursion}

"""Joystick node: the operator's reference velocity and enable / e-stop, from a gamepad, the keyboard or a script.

Publishes `cmd_vel` (geometry_msgs/TwistStamped: vx, vy m/s, yaw rate rad/s) and `operator`
(slider_msgs/OperatorCommand) at `rate_hz`, plus `joy` (sensor_msgs/Joy) from a gamepad. The e-stop latches: it
stays set until reset, and a reset leaves the robot disabled. Sources:
- "gamepad": evdev (Linux) or pygame, whichever is installed. Left stick: vx (up) and vy (left); right stick x:
  yaw; Start toggles enable, B (east) is the e-stop, Select resets it.
- "keyboard" (the terminal the launcher runs in): w/s vx, a/d vy, q/e yaw, space zero, Enter toggle enable,
  x e-stop, r reset.
- "script": steps [{t: s, vx, vy, yaw, enable, estop}], each held until the next (what `slider walk` uses).
"""

from __future__ import annotations

import os
import select
import sys
import termios
import tty
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

from slider_stack.graph import messages as M
from slider_stack.graph import topics as TOP
from slider_stack.graph.node import Node, Port, now_ns, stamp_header
from slider_stack.nodes.gamepad import open_gamepad


@dataclass(frozen=True)
class OperatorState:
    """What the operator asks for: reference velocity (m/s, m/s, rad/s), enable, latched e-stop."""

    vx: float = 0.0
    vy: float = 0.0
    yaw: float = 0.0
    enable: bool = False
    estop: bool = False


@dataclass(frozen=True)
class Limits:
    """Speed limits (m/s, m/s, rad/s) and the keyboard's step per key press."""

    vx: float = 0.5
    vy: float = 0.3
    yaw: float = 0.5
    step: float = 0.05


def _clip(v: float, lim: float) -> float:
    return max(-lim, min(lim, v))


def apply_key(s: OperatorState, key: str, lim: Limits) -> OperatorState:
    """The state after one key press (unknown keys change nothing)."""
    step = {"w": ("vx", 1), "s": ("vx", -1), "a": ("vy", 1), "d": ("vy", -1), "q": ("yaw", 1), "e": ("yaw", -1)}
    if key in step:
        axis, sign = step[key]
        return replace(s, **{axis: _clip(getattr(s, axis) + sign * lim.step, getattr(lim, axis))})
    if key == " ":
        return replace(s, vx=0.0, vy=0.0, yaw=0.0)
    if key in ("\r", "\n"):
        return replace(s, enable=not s.enable and not s.estop)
    if key == "x":
        return replace(s, estop=True, enable=False, vx=0.0, vy=0.0, yaw=0.0)
    if key == "r":
        return replace(s, estop=False, enable=False)
    return s


def from_gamepad(prev: OperatorState, axes: Sequence[float], pressed: set[str], lim: Limits) -> OperatorState:
    """The state from gamepad axes in [-1, 1] (lx, ly, rx; stick up is -ly) and newly pressed buttons."""
    lx, ly, rx = (list(axes) + [0.0, 0.0, 0.0])[:3]
    dead = (lambda v: 0.0 if abs(v) < 0.08 else v)  # sticks rest a little off centre
    s = replace(prev, vx=-dead(ly) * lim.vx, vy=-dead(lx) * lim.vy, yaw=-dead(rx) * lim.yaw)
    if "estop" in pressed:
        s = replace(s, estop=True, enable=False)
    if "reset" in pressed:
        s = replace(s, estop=False, enable=False)
    if "enable" in pressed:
        s = replace(s, enable=not s.enable and not s.estop)
    if s.estop:
        s = replace(s, vx=0.0, vy=0.0, yaw=0.0)
    return s


_STEP_KEYS = {"t", "vx", "vy", "yaw", "enable", "estop"}


def parse_script(steps: Sequence[Mapping[str, Any]]) -> tuple[tuple[float, OperatorState], ...]:
    """Validated script steps, each (start time s, state); times must increase; unknown keys raise."""
    out: list[tuple[float, OperatorState]] = []
    state = OperatorState()
    for i, st in enumerate(steps):
        if not isinstance(st, Mapping) or "t" not in st:
            raise ValueError(f"script[{i}] must be a mapping with t (s)")
        bad = set(st) - _STEP_KEYS
        if bad:
            raise ValueError(f"script[{i}]: unknown key(s) {sorted(bad)}; allowed {sorted(_STEP_KEYS)}")
        t = float(st["t"])
        if out and t <= out[-1][0]:
            raise ValueError(f"script[{i}]: t must increase ({t} after {out[-1][0]})")
        state = replace(state, **{k: (bool(v) if k in ("enable", "estop") else float(v)) for k, v in st.items()
                                  if k != "t"})
        if state.estop:
            state = replace(state, enable=False)
        out.append((t, state))
    return tuple(out)


def script_state(script: Sequence[tuple[float, OperatorState]], t: float) -> OperatorState:
    """The scripted state at time t (s) since start: the last step that has begun (disabled before the first)."""
    s = OperatorState()
    for start, st in script:
        if t >= start:
            s = st
    return s


def limit(s: OperatorState, lim: Limits) -> OperatorState:
    """Velocities clipped to the limits; zero when e-stopped."""
    if s.estop:
        return replace(s, vx=0.0, vy=0.0, yaw=0.0, enable=False)
    return replace(s, vx=_clip(s.vx, lim.vx), vy=_clip(s.vy, lim.vy), yaw=_clip(s.yaw, lim.yaw))


@dataclass(frozen=True)
class JoystickParams:
    """Joystick: source (gamepad|keyboard|script|auto), rate Hz, limits, script steps, what to do at its end."""

    source: str = "auto"
    rate_hz: float = 50.0
    max_vx: float = 0.5
    max_vy: float = 0.3
    max_yaw: float = 0.5
    key_step: float = 0.05
    script: tuple = ()
    script_end: str = "hold"  # hold the last step, or "exit" (stops the graph: a scripted run's end)
    device: str = ""  # evdev device path; '' = the first gamepad found
    cmd_vel: str = TOP.CMD_VEL
    operator: str = TOP.OPERATOR
    joy: str = TOP.JOY

    def __post_init__(self) -> None:
        if self.source not in ("auto", "gamepad", "keyboard", "script"):
            raise ValueError(f"source must be auto, gamepad, keyboard or script, got {self.source!r}")
        if self.script_end not in ("hold", "exit"):
            raise ValueError(f"script_end must be hold or exit, got {self.script_end!r}")
        if self.source == "script" and not self.script:
            raise ValueError("source script needs script: [{t: 0, enable: true, vx: 0.3}, ...]")
        parse_script(self.script)


class JoystickNode(Node):
    """Reads the chosen source each tick and publishes cmd_vel, operator (and joy)."""

    Params = JoystickParams
    kind = "joystick"

    @classmethod
    def outputs(cls, p: JoystickParams) -> dict[str, Port]:
        return {"cmd_vel": Port(p.cmd_vel, M.TwistStamped, "default"),
                "operator": Port(p.operator, M.OperatorCommand, "default"),
                "joy": Port(p.joy, M.Joy, "sensor_data")}

    def on_configure(self) -> None:
        p = self.params
        self.limits = Limits(p.max_vx, p.max_vy, p.max_yaw, p.key_step)
        self.op = OperatorState()
        self.script = parse_script(p.script)
        self.source = p.source
        self._pad: Any = None
        self._tty: Any = None
        if self.source == "auto":
            self.source = "script" if self.script else ("keyboard" if sys.stdin and sys.stdin.isatty()
                                                        else "gamepad")
        if self.source == "gamepad":
            self._pad = open_gamepad(p.device)  # raises a clear error if no library or no device
        if self.source == "keyboard":
            if not (sys.stdin and sys.stdin.isatty()):
                raise ValueError("keyboard source needs a terminal on stdin; use source: script or a gamepad")

            self._tty = termios.tcgetattr(sys.stdin.fileno())
            tty.setcbreak(sys.stdin.fileno())
            print(__doc__.split("- \"keyboard\"")[1].split("\n- ")[0], flush=True)
        self._t0 = 0
        self.create_timer(1.0 / p.rate_hz, self._tick)

    def on_activate(self) -> None:
        self._t0 = now_ns()

    def _tick(self) -> None:
        if self.source == "script":
            t = (now_ns() - self._t0) / 1e9
            self.op = script_state(self.script, t)
            if self.params.script_end == "exit" and self.script and t > self.script[-1][0]:
                self.request_stop("script finished")
        elif self.source == "keyboard":
            fd = sys.stdin.fileno()
            while select.select([fd], [], [], 0)[0]:
                ch = os.read(fd, 1).decode(errors="ignore")
                if not ch:
                    break
                self.op = apply_key(self.op, ch, self.limits)
        elif self._pad is not None:
            axes, buttons, pressed = self._pad.poll()
            self.op = from_gamepad(self.op, axes, pressed, self.limits)
            self.out["joy"].publish(M.Joy(header=stamp_header("joy"), axes=list(axes), buttons=list(buttons)))
        self.op = limit(self.op, self.limits)
        self.publish_state()

    def publish_state(self) -> None:
        """Send the current cmd_vel and operator messages."""
        s, header = self.op, stamp_header("base_link")
        self.out["cmd_vel"].publish(M.TwistStamped(header, M.Twist(M.Vector3(s.vx, s.vy, 0.0),
                                                                   M.Vector3(0.0, 0.0, s.yaw))))
        self.out["operator"].publish(M.OperatorCommand(header, enable=s.enable, estop=s.estop, source=self.source))

    def on_shutdown(self) -> None:
        if self._tty is not None:
            termios.tcsetattr(sys.stdin.fileno(), termios.TCSADRAIN, self._tty)
        if getattr(self, "out", None):  # last word: disabled, zero velocity
            self.op = replace(self.op, enable=False, vx=0.0, vy=0.0, yaw=0.0)
            self.publish_state()

"""The CAN stack's errors: one small hierarchy, every class says when it is raised.

    CanStackError
      FrameError      a frame the codec cannot read (wrong length, remote frame, id mismatch); also a ValueError
      BusError        the bus cannot be opened, a send fails, or the controller went bus-off
      MotorFault      a motor reported a firmware error code, or stopped answering (StaleFeedback)
        StaleFeedback a motor has not replied for longer than the configured number of periods
      GoalRejected    a goal is not finite, has the wrong shape, or jumps too far; also a ValueError
      EStop           the controller is latched in its safe state (watchdog or error): motors are disabled

Reader threads never raise any of these: they count the event and carry on (see ``BusStats``).
"""

from __future__ import annotations


class CanStackError(Exception):
    """Base of every error raised by ``slider_stack.hardware.can``."""


class FrameError(CanStackError, ValueError):
    """A CAN frame the codec cannot decode (wrong length, remote frame, wrong motor id)."""


class BusError(CanStackError):
    """The CAN bus failed: it could not be opened, a send failed, or the interface is bus-off."""


class MotorFault(CanStackError):
    """A motor reported a firmware fault (``code`` != 0) or stopped answering; ``motor`` names it."""

    def __init__(self, motor: str, code: int, message: str) -> None:
        super().__init__(f"motor {motor}: {message}")
        self.motor = motor
        self.code = code


class StaleFeedback(MotorFault):
    """A motor has not replied for longer than the configured number of control periods."""

    def __init__(self, motor: str, age_s: float) -> None:
        super().__init__(motor, -1, f"no reply for {age_s * 1e3:.1f} ms")
        self.age_s = age_s


class GoalRejected(CanStackError, ValueError):
    """A goal was refused (NaN/inf, wrong shape, or farther than the discontinuity threshold); nothing was sent."""


class EStop(CanStackError):
    """The controller is latched in its safe state (``reason`` says why); call ``reset()`` to start again."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason

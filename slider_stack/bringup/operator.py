"""The person at the robot: what bring-up asks, and three ways it gets answered.

A question is asked with ``begin`` and answered when ``poll`` returns a string; meanwhile bring-up keeps holding
the motors and counts the time (no answer within ``operator_timeout_s`` disables them). Answers:

- ``action`` questions (hang the robot, fit or remove the jig, lower the gantry, release, go ahead): ``y`` when
  done, anything else refuses;
- ``motion`` questions (did this joint move this way?): ``y``; ``r`` it moved the other way; ``x`` nothing
  moved; or the name of the joint that moved instead;
- ``accept`` questions (take a correction): ``y`` or ``n``.

``TtyOperator`` asks on the terminal; ``FixedOperator`` answers from a list (scripts, CI); ``TwinOperator`` is a
person watching the twin (what it sees is the plant's truth, as a person sees the real robot's joints).
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

import numpy as np

from slider_stack.service import ServiceThread

Kind = Literal["action", "motion", "accept"]


@dataclass(frozen=True)
class Question:
    """One question: kind, the text a person reads, the action asked for, the joint motion expected (joint
    order; motion questions) and the joint names (to answer with)."""

    kind: Kind
    text: str
    action: str = ""
    expected: tuple[float, ...] = ()
    joints: tuple[str, ...] = ()


class Operator(Protocol):
    """Someone who answers."""

    def watch(self) -> None:
        """A motion is about to start: look at the robot."""

    def begin(self, q: Question) -> None:
        """Ask ``q``."""

    def poll(self) -> str | None:
        """The answer, or None while there is none yet."""


class TtyOperator:
    """Asks on the terminal; the answer is read in a thread so the motors keep being commanded meanwhile."""

    def __init__(self, stream_in: Any = None, stream_out: Any = None) -> None:
        self._in = stream_in or sys.stdin
        self._out = stream_out or sys.stderr
        self._answer: str | None = None
        self._reader: ServiceThread | None = None

    def watch(self) -> None:
        print("  (watch the robot)", file=self._out, flush=True)

    def begin(self, q: Question) -> None:
        hint = {"action": "[y when done / n to stop]", "accept": "[y / n]",
                "motion": "[y / r = the other way / x = nothing moved / the joint that moved]"}[q.kind]
        print(f"\n>>> {q.text}\n    {hint}: ", end="", file=self._out, flush=True)
        self._answer = None

        def read() -> None:
            line = self._in.readline()
            self._answer = line.strip() if line else "n"  # end of input: no

        self._reader = ServiceThread(read, "operator-answer").start()  # one per question: readline cannot be stopped

    def poll(self) -> str | None:
        return self._answer


class FixedOperator:
    """Answers from ``answers`` in turn, then ``default`` (``y``: every action done, every motion as expected)."""

    def __init__(self, answers: Iterable[str] = (), default: str | None = "y") -> None:
        self._answers = list(answers)
        self._default = default
        self._pending: str | None = None
        self.asked: list[Question] = []

    def watch(self) -> None:
        pass

    def begin(self, q: Question) -> None:
        self.asked.append(q)
        self._pending = self._answers.pop(0) if self._answers else self._default

    def poll(self) -> str | None:
        return self._pending


@dataclass
class TwinOperator:
    """A person at the twin: does what an action asks to the plant (takes the jig off, lowers the gantry, ...),
    and answers motion questions from the joints they see move; ``accept`` answers correction questions;
    ``refuse`` lists actions the person will not do; ``lost_after`` questions later the person walks away."""

    plant: Any
    accept: bool = True
    refuse: tuple[str, ...] = ()
    lost_after: int | None = None
    asked: list[Question] = field(default_factory=list)
    _seen: np.ndarray | None = None
    _pending: str | None = None
    actions: Mapping[str, Callable[[Any], None]] = field(default_factory=lambda: {
        "remove_jig": lambda p: p.remove_jig(),
        "fit_jig": lambda p: setattr(p, "jig_on", True),
        "lower": lambda p: p.lower(),
        "release": lambda p: p.release(),
        "catch": lambda p: setattr(p, "harnessed", True),
    })

    def watch(self) -> None:
        self._seen = self.plant.joint_state()[0]

    def begin(self, q: Question) -> None:
        self.asked.append(q)
        if self.lost_after is not None and len(self.asked) > self.lost_after:
            self._pending = None
            return
        if q.kind == "accept":
            self._pending = "y" if self.accept else "n"
        elif q.kind == "action":
            if q.action in self.refuse:
                self._pending = "n"
                return
            if q.action in self.actions:
                self.actions[q.action](self.plant)
            self._pending = "y"
        else:
            self._pending = self._judge(np.array(q.expected), q.joints)

    def _judge(self, expected: np.ndarray, joints: tuple[str, ...]) -> str:
        # what a person sees is how far things move: a hip turn by its leg's length, a foot by its own size
        w = np.array([1.0 if j.kind == "slide" else 0.6 if j.group.startswith("hip") else 0.1
                      for j in self.plant.desc.joints])
        seen = (self.plant.joint_state()[0] - (self._seen if self._seen is not None else 0.0)) * w
        expected = expected * w
        if float(np.max(np.abs(seen))) < 0.2 * float(np.max(np.abs(expected))):
            return "x"
        cos = float(seen @ expected / (np.linalg.norm(seen) * np.linalg.norm(expected) + 1e-12))
        if cos > 0.8:
            return "y"
        if cos < -0.8:
            return "r"
        return joints[int(np.argmax(np.abs(seen)))]

    def poll(self) -> str | None:
        return self._pending

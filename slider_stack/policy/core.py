"""``PolicyCore``: one policy step for N robots, pure and batched, the one implementation every caller runs.

``step(inputs, state) -> (targets, state)``: gating, observation (state frame, history, command, clock), the ONNX
call, decode. The training env has no ONNX session (SB3 supplies the actions): it calls the same halves,
``frame`` / ``advance_history`` / ``observe`` before and ``decode`` after, on a ``PolicyCore`` built without one.

Gating per robot: ``enabled`` false (operator off, e-stop, node inactive) restarts the walk (history and clock) and
sends nothing; ``fresh`` false (stale or unusable state) sends nothing and keeps the walk; a non-finite observation
or action sends nothing and restarts. A row that sends nothing has NaN targets; ``state.status`` says why.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Callable, Sequence

import numpy as np

from slider_stack.policy import observation as O
from slider_stack.policy.spec import PolicySpec

ACTED, DISABLED, STALE, NONFINITE = 0, 1, 2, 3
STATUS_NAMES = ("acted", "disabled", "stale", "nonfinite")


@dataclass(frozen=True)
class PolicyInputs:
    """One step's inputs of N robots (leading dimension N; joints in the spec's order).

    ``stamp``: the measurement's time in any unit, ``stamp_per_s`` of it a second (1e9 for ns stamps); the clock
    is (stamp - the walk's first stamp) / stamp_per_s. ``linvel`` is world-frame, ``gyro`` torso-frame."""

    quat: np.ndarray  # (N, 4) w, x, y, z
    gyro: np.ndarray  # (N, 3) rad/s
    linvel: np.ndarray  # (N, 3) m/s
    height: np.ndarray  # (N,) m
    joint_pos: np.ndarray  # (N, 10)
    joint_vel: np.ndarray  # (N, 10)
    v_ref: np.ndarray  # (N, 2) m/s
    stamp: np.ndarray  # (N,) int or float
    enabled: np.ndarray | None = None  # (N,) bool; None: all
    fresh: np.ndarray | None = None  # (N,) bool; None: all
    stamp_per_s: float = 1.0


@dataclass(frozen=True)
class PolicyState:
    """What a walk carries from step to step: history (N, H, 31), the clock's first stamp, whether each robot's
    walk has started, the last step's status per robot, and the recurrent tensors (none today)."""

    hist: np.ndarray
    t0: np.ndarray
    started: np.ndarray
    status: np.ndarray
    recurrent: dict[str, np.ndarray] = field(default_factory=dict)


def advance_history(hist: np.ndarray, frame: np.ndarray, history: int, fresh: bool | np.ndarray) -> np.ndarray:
    """The history after ``frame``: filled with it where ``fresh`` (a walk's first step), pushed elsewhere."""
    if isinstance(fresh, (bool, np.bool_)):
        return O.initial_history(frame, history) if fresh else O.push_history(hist, frame)
    return np.where(np.asarray(fresh)[..., None, None], O.initial_history(frame, history), O.push_history(hist, frame))


class PolicyCore:
    """A spec's observation and decode, and with ``policy`` (observations (N, D) -> actions (N, A), e.g.
    ``learn.runtime.OnnxPolicy``) the whole step."""

    def __init__(self, spec: PolicySpec, policy: Callable[[np.ndarray], np.ndarray] | None = None,
                 action_scale: float = 1.0) -> None:
        if spec.extra_outputs or spec.recurrent_state:
            raise ValueError("policy spec extra_outputs/recurrent_state: this PolicyCore runs neither (a policy "
                             "for a newer slider-stack)")
        self.spec = spec
        self.policy = policy
        self.action_scale = float(action_scale)  # the deployment's factor on the trained scales (1.0: as trained)
        self.nominal = np.array(spec.nominal_pose, dtype=float)
        self.scales = np.array(spec.action_scale, dtype=float)
        self.lower, self.upper = np.array(spec.joint_lower), np.array(spec.joint_upper)
        self.slide_mask = spec.slide_mask
        self.history = spec.history
        self.period = spec.clock_period_s

    # ------------------------------------------------------------------------------- the halves (env too)
    def frame(self, quat: np.ndarray, gyro: np.ndarray, linvel: np.ndarray, height: np.ndarray,
              joint_pos: np.ndarray, joint_vel: np.ndarray) -> np.ndarray:
        """State frames (..., 31)."""
        return O.state_frame(quat, gyro, linvel, height, joint_pos, joint_vel, self.nominal)

    def advance(self, hist: np.ndarray | None, frame: np.ndarray, fresh: bool | np.ndarray) -> np.ndarray:
        """History (..., H, 31) after ``frame`` (``hist`` None: a fresh walk)."""
        return advance_history(hist, frame, self.history, True if hist is None else fresh)

    def observe(self, hist: np.ndarray, v_ref: np.ndarray, t_s: np.ndarray | float) -> np.ndarray:
        """Observations (..., D) float64 from history, command and the clock's time (s)."""
        return O.observation(hist, v_ref, t_s, self.period)

    def decode(self, actions: np.ndarray, offsets: Sequence[np.ndarray] = ()) -> np.ndarray:
        """Joint targets (..., 10) of raw actions (..., 10): clipped to [-1, 1], ``offsets`` added in order (the
        env's action offset and noise), slides only under ``lock_to_slides``, scaled about the nominal pose and
        clipped to the joint limits."""
        a = np.clip(np.asarray(actions, dtype=np.float64), -1.0, 1.0)
        for off in offsets:
            a = a + off
        if self.spec.lock_to_slides:
            a = np.where(self.slide_mask, a, 0.0)
        return np.clip(self.nominal + self.action_scale * self.scales * a, self.lower, self.upper)

    # ------------------------------------------------------------------------------------ the whole step
    def initial_state(self, n: int) -> PolicyState:
        """N robots that have not started walking."""
        # t0 is int64 so that ns stamps keep every nanosecond (float stamps turn it float)
        return PolicyState(hist=np.zeros((n, self.history, O.FRAME_SIZE)), t0=np.zeros(n, np.int64),
                           started=np.zeros(n, bool), status=np.full(n, DISABLED, np.int8))

    def step(self, inputs: PolicyInputs, state: PolicyState) -> tuple[np.ndarray, PolicyState]:
        """Targets (N, 10) (NaN rows: nothing to send) and the next state."""
        if self.policy is None:
            raise RuntimeError("PolicyCore.step needs a policy (this core was built for observe/decode only)")
        if state.started.shape == (1,) and inputs.enabled is None and inputs.fresh is None:
            return self._step_one(inputs, state)
        n = state.started.shape[0]
        enabled = np.ones(n, bool) if inputs.enabled is None else np.asarray(inputs.enabled, bool)
        fresh = np.ones(n, bool) if inputs.fresh is None else np.asarray(inputs.fresh, bool)
        act = enabled & fresh
        status = np.where(enabled, STALE, DISABLED).astype(np.int8)
        started = state.started & enabled
        hist, t0 = state.hist.copy(), state.t0.copy()
        targets = np.full((n, len(self.nominal)), np.nan)
        ids = np.flatnonzero(act)
        if ids.size:
            frame = self.frame(inputs.quat[ids], inputs.gyro[ids], inputs.linvel[ids], inputs.height[ids],
                               inputs.joint_pos[ids], inputs.joint_vel[ids])
            first = ~started[ids]
            h = advance_history(hist[ids], frame, self.history, first)
            stamp = np.asarray(inputs.stamp)[ids]
            t0 = t0.astype(np.result_type(t0, stamp))
            start = np.where(first, stamp, t0[ids])
            obs = self.observe(h, inputs.v_ref[ids], (stamp - start) / inputs.stamp_per_s)
            action = np.asarray(self.policy(obs))
            ok = np.isfinite(action).all(-1) & np.isfinite(obs).all(-1)
            targets[ids[ok]] = self.decode(action[ok])
            hist[ids], t0[ids] = h, start
            started[ids] = ok
            status[ids] = np.where(ok, ACTED, NONFINITE)
        return targets, replace(state, hist=hist, t0=t0, started=started, status=status)

    def _step_one(self, inputs: PolicyInputs, state: PolicyState) -> tuple[np.ndarray, PolicyState]:
        """``step`` for one robot, enabled and fresh (the robot's loop, the policy node, the lockstep): the same
        halves and numbers without the batch's gating and fancy indexing (most of a one-row step's time)."""
        first = not state.started[0]
        frame = self.frame(inputs.quat, inputs.gyro, inputs.linvel, inputs.height, inputs.joint_pos,
                           inputs.joint_vel)
        h = advance_history(state.hist, frame, self.history, first)
        stamp = np.asarray(inputs.stamp)
        start = stamp.astype(np.result_type(state.t0, stamp)) if first else \
            state.t0.astype(np.result_type(state.t0, stamp))
        obs = self.observe(h, inputs.v_ref, (stamp - start) / inputs.stamp_per_s)
        action = np.asarray(self.policy(obs))  # type: ignore[misc]
        ok = bool(np.isfinite(action).all() and np.isfinite(obs).all())
        targets = self.decode(action) if ok else np.full((1, len(self.nominal)), np.nan)
        return targets, replace(state, hist=h, t0=start, started=np.array([ok]),
                                status=np.array([ACTED if ok else NONFINITE], np.int8))

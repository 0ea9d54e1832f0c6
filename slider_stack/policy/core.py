"""``PolicyCore``: one policy step for N robots, pure and batched, the one implementation every caller runs.

``step(inputs, state) -> (targets, state)``: gating, observation (state frame, history, command, clock), the ONNX
call, decode. The joint-space gains of each step are in ``state.kp`` / ``state.kd`` (``step_gains`` returns them
beside the targets): the spec's trained gains, or for a policy with ``kp_factor`` outputs the gains it chose.
A policy with a ``step_frequency`` output has its clock phase and chosen frequency in the state too
(``state.phase``, ``state.frequency``); the phase integrates the frequency over the time between the walk's steps
(``observation.advance_phase``, the env's own clock). The training env has no ONNX session (SB3 supplies the
actions): it calls the same halves, ``frame`` / ``advance_history`` / ``observe`` before and ``decode`` (and
``frequency`` / ``kp_factors``) after, on a ``PolicyCore`` built without one.

Gating per robot: ``enabled`` false (operator off, e-stop, node inactive) restarts the walk (history and clock) and
sends nothing; ``fresh`` false (stale or unusable state) sends nothing and keeps the walk; a non-finite observation
or action sends nothing and restarts. A row that sends nothing has NaN targets; ``state.status`` says why.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Callable, Sequence

import numpy as np

from slider_stack.policy import observation as O
from slider_stack.policy.spec import KP_FACTOR, KP_GROUPS, STEP_FREQUENCY, PolicySpec

ACTED, DISABLED, STALE, NONFINITE = 0, 1, 2, 3
KNOWN_GROUPS = tuple(f"{side}_{g}" for side in ("right", "left") for g in KP_GROUPS)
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
    walk has started, the last step's status per robot, and the recurrent tensors (none today). With a chosen
    step frequency: the phase (rad) at the last acting step's stamp ``t_last`` and the frequency (Hz) chosen
    there. ``kp``, ``kd`` (N, 10): the last step's joint-space gains (NaN rows: nothing sent)."""

    hist: np.ndarray
    t0: np.ndarray
    started: np.ndarray
    status: np.ndarray
    recurrent: dict[str, np.ndarray] = field(default_factory=dict)
    phase: np.ndarray | None = None
    frequency: np.ndarray | None = None
    t_last: np.ndarray | None = None
    kp: np.ndarray | None = None
    kd: np.ndarray | None = None


def scaled_gains(kp: np.ndarray, kd: np.ndarray, factors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gains (kp, kd) at stiffness factors (the spec's ``KD_RULE``): kp x f, kd x sqrt(min(f, 1)) (a constant
    damping ratio when softer; never above the nominal kd, which at the hips is the motors' maximum)."""
    f = np.asarray(factors, dtype=np.float64)
    return np.asarray(kp) * f, np.asarray(kd) * np.sqrt(np.minimum(f, 1.0))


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
        if spec.recurrent_state:
            raise ValueError("policy spec recurrent_state: this PolicyCore runs no recurrent policy (a policy for a "
                             "newer slider-stack)")
        self.spec = spec
        self.policy = policy
        self.action_scale = float(action_scale)  # the deployment's factor on the trained scales (1.0: as trained)
        self.nominal = np.array(spec.nominal_pose, dtype=float)
        self.scales = np.array(spec.action_scale, dtype=float)
        self.lower, self.upper = np.array(spec.joint_lower), np.array(spec.joint_upper)
        self.slide_mask = spec.slide_mask
        self.history = spec.history
        self.period = spec.clock_period_s
        self.kp, self.kd = np.array(spec.kp, dtype=float), np.array(spec.kd, dtype=float)
        self.n_joints = len(self.nominal)
        self.frequency_out = None  # the step_frequency OutputEntry, if any
        self.factor_outputs: tuple = ()  # the kp_factor OutputEntries, in order
        self.factor_of_joint: np.ndarray | None = None  # (10,) index into factor_outputs per joint
        groups = {}
        for e in spec.extra_outputs:
            if e.stop - e.start != 1:
                raise ValueError(f"policy spec extra_outputs[{e.name}]: one value expected, got {e.stop - e.start}")
            if e.name == STEP_FREQUENCY and self.frequency_out is None and e.lower > 0:
                self.frequency_out = e
            elif e.name[len(KP_FACTOR):] in KNOWN_GROUPS and e.name.startswith(KP_FACTOR) and \
                    e.name[len(KP_FACTOR):] not in groups and e.lower > 0:
                groups[e.name[len(KP_FACTOR):]] = len(groups)
                self.factor_outputs += (e,)
            else:
                raise ValueError(f"policy spec extra_outputs[{e.name}]: this PolicyCore runs {STEP_FREQUENCY!r} "
                                 f"(lower > 0) and {KP_FACTOR}<side>_<group> (lower > 0, group one of "
                                 f"{KP_GROUPS}) once each (a policy for a newer slider-stack?)")
        if groups:
            idx = []
            for j in spec.joint_names:
                side, _, g = j.partition("_")
                g = "ankle" if g in ("foot_roll", "foot_pitch") else g
                if f"{side}_{g}" not in groups:
                    raise ValueError(f"policy spec extra_outputs: no {KP_FACTOR}{side}_{g} for joint {j} (every "
                                     f"joint group of both legs needs one)")
                idx.append(groups[f"{side}_{g}"])
            self.factor_of_joint = np.array(idx)

    # ------------------------------------------------------------------------------- the halves (env too)
    def frame(self, quat: np.ndarray, gyro: np.ndarray, linvel: np.ndarray, height: np.ndarray,
              joint_pos: np.ndarray, joint_vel: np.ndarray) -> np.ndarray:
        """State frames (..., 31)."""
        return O.state_frame(quat, gyro, linvel, height, joint_pos, joint_vel, self.nominal)

    def advance(self, hist: np.ndarray | None, frame: np.ndarray, fresh: bool | np.ndarray) -> np.ndarray:
        """History (..., H, 31) after ``frame`` (``hist`` None: a fresh walk)."""
        return advance_history(hist, frame, self.history, True if hist is None else fresh)

    def observe(self, hist: np.ndarray, v_ref: np.ndarray, t_s: np.ndarray | float,
                phase: np.ndarray | float | None = None) -> np.ndarray:
        """Observations (..., D) float64 from history, command and the clock: its time (s) for a fixed period,
        its phase (rad) for a chosen step frequency."""
        if self.frequency_out is not None:
            if phase is None:
                raise ValueError("PolicyCore.observe: this policy chooses its step frequency: give the phase")
            return O.observation_at_phase(hist, v_ref, phase)
        return O.observation(hist, v_ref, t_s, self.period)

    def _extra(self, actions: np.ndarray, e) -> np.ndarray:
        a = np.clip(np.asarray(actions, dtype=np.float64)[..., e.start], -1.0, 1.0)
        return np.clip(e.offset + e.scale * a, e.lower, e.upper)

    def frequency(self, actions: np.ndarray) -> np.ndarray | None:
        """The chosen step frequency (...) Hz of raw actions (..., A), or None for a fixed clock."""
        return None if self.frequency_out is None else self._extra(actions, self.frequency_out)

    def kp_factors(self, actions: np.ndarray) -> np.ndarray:
        """The stiffness factor per joint (..., 10) of raw actions (..., A) (ones for a policy at fixed gains)."""
        actions = np.asarray(actions)
        if self.factor_of_joint is None:
            return np.ones(actions.shape[:-1] + (self.n_joints,))
        per_group = np.stack([self._extra(actions, e) for e in self.factor_outputs], axis=-1)
        return per_group[..., self.factor_of_joint]

    def gains(self, factors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joint-space (kp, kd) (..., 10) of stiffness factors (..., 10) on the spec's gains."""
        return scaled_gains(self.kp, self.kd, factors)

    def decode(self, actions: np.ndarray, offsets: Sequence[np.ndarray] = ()) -> np.ndarray:
        """Joint targets (..., 10) of raw actions (..., A) (their joint part): clipped to [-1, 1], ``offsets``
        added in order (the env's action offset and noise), slides only under ``lock_to_slides``, scaled about the
        nominal pose and clipped to the joint limits."""
        a = np.clip(np.asarray(actions, dtype=np.float64)[..., :self.n_joints], -1.0, 1.0)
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
                           started=np.zeros(n, bool), status=np.full(n, DISABLED, np.int8),
                           phase=np.zeros(n), frequency=np.zeros(n), t_last=np.zeros(n, np.int64),
                           kp=np.full((n, self.n_joints), np.nan), kd=np.full((n, self.n_joints), np.nan))

    def step(self, inputs: PolicyInputs, state: PolicyState) -> tuple[np.ndarray, PolicyState]:
        """Targets (N, 10) (NaN rows: nothing to send) and the next state (its ``kp``, ``kd``: this step's
        gains)."""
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
        blank = self.initial_state(n)  # a state from before this contract's clock and gain fields
        phase = (blank.phase if state.phase is None else state.phase).copy()
        freq = (blank.frequency if state.frequency is None else state.frequency).copy()
        t_last = (blank.t_last if state.t_last is None else state.t_last).copy()
        targets = np.full((n, self.n_joints), np.nan)
        kp, kd = np.full((n, self.n_joints), np.nan), np.full((n, self.n_joints), np.nan)
        ids = np.flatnonzero(act)
        if ids.size:
            frame = self.frame(inputs.quat[ids], inputs.gyro[ids], inputs.linvel[ids], inputs.height[ids],
                               inputs.joint_pos[ids], inputs.joint_vel[ids])
            first = ~started[ids]
            h = advance_history(hist[ids], frame, self.history, first)
            stamp = np.asarray(inputs.stamp)[ids]
            t0 = t0.astype(np.result_type(t0, stamp))
            t_last = t_last.astype(np.result_type(t_last, stamp))
            start = np.where(first, stamp, t0[ids])
            ph = None
            if self.frequency_out is not None:
                since = (stamp - t_last[ids]) / inputs.stamp_per_s
                ph = np.where(first, 0.0, O.advance_phase(phase[ids], freq[ids], np.where(first, 0.0, since)))
            obs = self.observe(h, inputs.v_ref[ids], (stamp - start) / inputs.stamp_per_s, ph)
            action = np.asarray(self.policy(obs))
            ok = np.isfinite(action).all(-1) & np.isfinite(obs).all(-1)
            targets[ids[ok]] = self.decode(action[ok])
            kp[ids[ok]], kd[ids[ok]] = self.gains(self.kp_factors(action[ok]))
            if ph is not None:
                phase[ids[ok]], t_last[ids[ok]] = ph[ok], stamp[ok]
                freq[ids[ok]] = self.frequency(action[ok])
            hist[ids], t0[ids] = h, start
            started[ids] = ok
            status[ids] = np.where(ok, ACTED, NONFINITE)
        return targets, replace(state, hist=hist, t0=t0, started=started, status=status, phase=phase,
                                frequency=freq, t_last=t_last, kp=kp, kd=kd)

    def _step_one(self, inputs: PolicyInputs, state: PolicyState) -> tuple[np.ndarray, PolicyState]:
        """``step`` for one robot, enabled and fresh (the robot's loop, the policy node, the lockstep): the same
        halves and numbers (clock phase and gains included) without the batch's gating and fancy indexing (most
        of a one-row step's time)."""
        first = not state.started[0]
        frame = self.frame(inputs.quat, inputs.gyro, inputs.linvel, inputs.height, inputs.joint_pos,
                           inputs.joint_vel)
        h = advance_history(state.hist, frame, self.history, first)
        stamp = np.asarray(inputs.stamp)
        start = stamp.astype(np.result_type(state.t0, stamp)) if first else \
            state.t0.astype(np.result_type(state.t0, stamp))
        phase = np.zeros(1) if state.phase is None else state.phase
        freq = np.zeros(1) if state.frequency is None else state.frequency
        t_last = np.zeros(1, np.int64) if state.t_last is None else state.t_last
        t_last = t_last.astype(np.result_type(t_last, stamp))
        ph = None
        if self.frequency_out is not None:
            ph = np.zeros(1) if first else O.advance_phase(phase, freq, (stamp - t_last) / inputs.stamp_per_s)
        obs = self.observe(h, inputs.v_ref, (stamp - start) / inputs.stamp_per_s, ph)
        action = np.asarray(self.policy(obs))  # type: ignore[misc]
        ok = bool(np.isfinite(action).all() and np.isfinite(obs).all())
        if ok:
            targets = self.decode(action)
            if self.factor_of_joint is None:  # fixed gains: the spec's (what gains(ones) gives, bit for bit)
                kp, kd = np.array(self.kp[None]), np.array(self.kd[None])
            else:
                kp, kd = self.gains(self.kp_factors(action))
            if ph is not None:
                phase, freq, t_last = ph, self.frequency(action), stamp.astype(t_last.dtype)
        else:
            targets = np.full((1, self.n_joints), np.nan)
            kp, kd = np.full((1, self.n_joints), np.nan), np.full((1, self.n_joints), np.nan)
        return targets, replace(state, hist=h, t0=start, started=np.array([ok]),
                                status=np.array([ACTED if ok else NONFINITE], np.int8), phase=phase,
                                frequency=freq, t_last=t_last, kp=kp, kd=kd)

    def step_gains(self, inputs: PolicyInputs, state: PolicyState
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, PolicyState]:
        """``step`` with its gains: (targets, kp, kd) (N, 10) each, joint space, NaN rows where nothing is sent,
        and the next state."""
        targets, new = self.step(inputs, state)
        return targets, new.kp, new.kd, new

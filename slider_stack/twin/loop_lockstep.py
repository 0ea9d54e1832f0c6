"""The composed control loop on the twin's physics in lockstep: ``ControlLoop.tick`` with an injected clock.

The deployed component (``control.loop.ControlLoop`` around ``control.core.LoopCore``: the twin graph's ``loop:``
settings, the safety core, the estimator, the policy) against ``twin.plant.TwinPlant`` (MuJoCo, the emulated AK
motors, the Pico's lines), with no thread and no wall clock: each motor period the loop ticks once, then the
physics steps to the next period. What a real-time ``slider walk --loop`` adds is only time (scheduling,
transport); a walk that falls here falls for a reason in the loop's logic, not its timing.

The walk follows ``slider walk``'s phases: the harness holds the torso while an external goal ramps the joints to
the nominal pose (the stand-up routine), then the harness lets go, the operator enables, the policy walks at
``vx`` for ``seconds``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from slider_stack.control.core import Inputs, LoopConfig, LoopCore, load_policy
from slider_stack.control.lockstep import FakeClock, LockstepIO
from slider_stack.control.loop import ControlLoop
from slider_stack.hardware.imu.protocol import LineDecoder
from slider_stack.twin.lockstep import twin_policy_params
from slider_stack.twin.plant import FALL_HEIGHT_M, TwinConfig, TwinPlant


def plant_io(plant: TwinPlant, clock: FakeClock, reply_delay_s: float = 0.0008) -> LockstepIO:
    """The twin plant's emulated motors as the loop's buses (the ``ManagersIO`` interface), on the plant's clock,
    through the plant's own banks (so injected faults apply): a frame reaches its motor at once, its reply is
    stamped ``reply_delay_s`` later (waiting for it moves the clock on by that much)."""
    return LockstepIO(plant.desc, clock, reply_delay_s, banks=plant.banks)


class PlantImu:
    """The plant's Pico lines through the real decoder, stamped when the loop's clock passes them."""

    def __init__(self, clock: FakeClock) -> None:
        self.clock = clock
        self.decoder = LineDecoder(synced=True)
        self.latest: Any = None

    def feed(self, line: bytes) -> None:
        for s in self.decoder.feed(line, self.clock()):
            self.latest = s

    def __call__(self) -> Any:
        return self.latest


@dataclass(frozen=True)
class LoopWalkConfig:
    """A lockstep walk of the composed loop: duration and speed, the twin's physics (randomised, seed), the
    stand-up (s) and settle (s) before enabling, the replies' delay (s)."""

    seconds: float = 20.0
    vx: float = 0.5
    randomise: bool = False
    seed: int = 0
    stand_s: float = 2.0
    settle_s: float = 1.0
    reply_delay_s: float = 0.0008


def run(policy_path: str, cfg: LoopWalkConfig = LoopWalkConfig(), loop_params: dict[str, Any] | None = None
        ) -> dict[str, Any]:
    """One lockstep walk of the composed loop; falls, distance, why the loop stopped, its counts."""
    plant = TwinPlant(config=TwinConfig(randomise=cfg.randomise, seed=cfg.seed, imu_noise=True))
    desc = plant.desc
    params = dict(twin_policy_params() if loop_params is None else loop_params)
    params["policy"] = policy_path
    lcfg = LoopConfig.from_dict(params, "the twin graph's control_loop", "loop")
    clock = FakeClock(plant.t)
    io, imu = plant_io(plant, clock, cfg.reply_delay_s), PlantImu(clock)
    core = LoopCore(desc, lcfg, load_policy(lcfg.policy, desc, lcfg.action_scale), perf_ns=lambda: 0)
    loop = ControlLoop(core, io, imu, clock=clock)
    per_tick = round(core.period / plant.dt)
    nominal = np.array(desc.nominal_pose, dtype=float)

    def physics(ticks: int) -> None:
        for _ in range(ticks * per_tick):
            line = plant.step(clock())
            clock.t = plant.t
            if line is not None:
                imu.feed(line)

    physics(1)
    loop.start(thread=False)
    q0 = plant.data.qpos[plant.idx.qpos].copy()  # the stand-up routine starts from where the joints are
    ticks_stand = round(cfg.stand_s / core.period)
    def tick(inputs: Inputs) -> None:  # what reached the loop this period, its tick, the physics to the next
        loop.inputs = inputs
        loop.tick(clock())
        physics(1)

    for k in range(ticks_stand):  # the stand-up routine's external goal: measured pose -> nominal
        a = min(1.0, (k + 1) / ticks_stand)
        tick(Inputs(goal=(1 - a) * q0 + a * nominal, goal_t=clock()))
    plant.release()
    for _ in range(round(cfg.settle_s / core.period)):
        tick(Inputs(goal=nominal, goal_t=clock()))
    x0, t0 = float(plant.data.qpos[0]), clock()
    fell_at = math.nan
    for _ in range(round(cfg.seconds / core.period)):
        tick(Inputs(enable=True, operator_t=clock(), v_ref=(cfg.vx, 0.0)))
        if plant.data.qpos[2] < FALL_HEIGHT_M:
            fell_at = clock() - t0
            break
    st = loop.stats()
    distance = float(plant.data.qpos[0] - x0)
    return {"policy": policy_path, "seed": cfg.seed, "randomise": cfg.randomise,
            "falls": int(math.isfinite(fell_at)), "fell_after_s": None if math.isnan(fell_at) else round(fell_at, 2),
            "distance_m": distance, "commanded_distance_m": cfg.vx * cfg.seconds,
            "mode": st["mode"], "reason": st["reason"], "policy_steps": st["policy_steps"],
            "rejected_goals": st["rejected_goals"], "dropped_goals": st["dropped_goals"],
            "skipped_stale": st["skipped_stale"], "estimator_health": st["estimator_health"],
            "clip_counts": st["clip_counts"]}

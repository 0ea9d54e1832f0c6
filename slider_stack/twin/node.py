"""The twin as a graph node (kind ``slider_stack.twin.node:TwinNode``): ports on ptys, ground truth on DDS.

The stack sees only what it would see on the robot: CAN frames on the slcan ptys (``<link_dir>/can0``,
``<link_dir>/can1``) and Pico lines on ``<link_dir>/imu``. Ground truth (torso pose and twist) goes on its own
topic, ``twin/ground_truth`` (nav_msgs/Odometry, world frame), read only by evaluation (``slider walk``).
Fault drills run on a schedule: ``drills: ["motor_silent:right_pitch@5", "imu_unplugged@8"]`` (sim seconds after
the harness lets go; ``~`` ends one: ``"bus_silent:can1@5~7"``).
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from slider_stack.graph import messages as M
from slider_stack.graph.node import Node, Port, stamp_header
from slider_stack.robot import description as D
from slider_stack.twin.miswiring import Miswiring
from slider_stack.twin.plant import Truth, TwinConfig
from slider_stack.twin.runner import FAULTS, Twin

TRUTH_TOPIC = "twin/ground_truth"


@dataclass(frozen=True)
class Drill:
    """One scheduled fault: kind, target (motor or bus name, or ''), start and end (s after release; end inf)."""

    fault: str
    target: str
    start_s: float
    end_s: float = float("inf")


def parse_drill(text: str) -> Drill:
    """``fault[:target]@start[~end]`` -> Drill, e.g. ``motor_silent:right_pitch@5``; ValueError naming the fix."""
    head, at, when = text.partition("@")
    if not at:
        raise ValueError(f"drill {text!r}: write fault[:target]@seconds, e.g. motor_silent:right_pitch@5")
    fault, _, target = head.partition(":")
    if fault not in FAULTS:
        raise ValueError(f"drill {text!r}: unknown fault {fault!r}; choose from {FAULTS}")
    start, _, end = when.partition("~")
    try:
        return Drill(fault, target, float(start), float(end) if end else float("inf"))
    except ValueError:
        raise ValueError(f"drill {text!r}: the time after @ must be seconds, e.g. @5 or @5~7") from None


@dataclass(frozen=True)
class TwinParams:
    """Twin node: pty link folder, randomised physics and seed, IMU noise, harness release delay (s), real-time
    pacing, ground-truth rate (Hz), fault drills (see module doc), GIL switch interval (s; short keeps the buses
    answering while the physics thread runs)."""

    link_dir: str = "runs/twin"
    randomise: bool = False
    seed: int = 0
    imu_noise: bool = True
    release_after_s: float = 0.5
    realtime: bool = True
    truth_rate_hz: float = 100.0
    drills: tuple[str, ...] = ()
    switch_interval_s: float = 0.0005
    qpos_log_hz: float = 0.0  # > 0: keep the joint trajectory (for a video after the run)
    miswiring: dict[str, Any] = field(default_factory=dict)  # a miswired build (twin/miswiring.py), hidden

    def __post_init__(self) -> None:
        for d in self.drills:
            parse_drill(d)
        if not self.truth_rate_hz > 0:
            raise ValueError("truth_rate_hz must be > 0")


def truth_message(truth: Truth, ns: int | None = None) -> M.Odometry:
    """Ground truth as nav_msgs/Odometry: pose in "world", twist (world linear, torso angular) of "base_link"."""
    p, q, v, w = truth.pos, truth.quat, truth.linvel, truth.angvel
    return M.Odometry(
        header=stamp_header("world", ns), child_frame_id="base_link",
        pose=M.PoseWithCovariance(pose=M.Pose(M.Point(*map(float, p)), M.Quaternion(float(q[1]), float(q[2]),
                                                                                  float(q[3]), float(q[0])))),
        twist=M.TwistWithCovariance(twist=M.Twist(M.Vector3(*map(float, v)), M.Vector3(*map(float, w)))))


class TwinNode(Node):
    """Runs the Twin and publishes its ground truth; applies scheduled drills; fails if the physics dies."""

    Params = TwinParams
    kind = "twin"

    @classmethod
    def outputs(cls, p: TwinParams) -> dict[str, Port]:
        return {"truth": Port(TRUTH_TOPIC, M.Odometry, "sensor_data")}

    def on_configure(self) -> None:
        p = self.params
        sys.setswitchinterval(p.switch_interval_s)
        desc = D.load(self.robot_path) if self.robot_path else D.default()
        cfg = TwinConfig(randomise=p.randomise, seed=p.seed, imu_noise=p.imu_noise, release_after_s=p.release_after_s)

        self.twin = Twin(desc, cfg, link_dir=p.link_dir, realtime=p.realtime,
                         miswiring=Miswiring.from_dict(p.miswiring) if p.miswiring else None)
        self.drills = [parse_drill(d) for d in p.drills]
        self._active: set[int] = set()
        self._done: set[int] = set()
        self.drill_log: list[dict[str, Any]] = []
        self.qpos_log: list = []
        self.qpos_times: list[float] = []
        self._next_log_t = 0.0
        self.create_timer(1.0 / p.truth_rate_hz, self._tick)
        print(f"twin: can0={self.twin.paths()['can0']} can1={self.twin.paths()['can1']} imu={self.twin.paths()['imu']}",
              flush=True)

    def on_activate(self) -> None:
        self.twin.start()

    def _tick(self) -> None:
        if not self.twin.alive:
            self.fail(f"twin physics stopped: {self.twin.error or 'unknown'}")
            return
        truth = self.twin.truth()
        self.out["truth"].publish(truth_message(truth))
        if self.params.qpos_log_hz > 0 and truth.t >= self._next_log_t:
            self._next_log_t = truth.t + 1.0 / self.params.qpos_log_hz
            self.qpos_log.append(self.twin.qpos())
            self.qpos_times.append(time.monotonic())  # the host's clock: a walk's window cuts the trajectory
        released = self.twin.plant.stats.released_at
        if math.isnan(released):  # still on the harness
            return
        t = truth.t - released
        for i, d in enumerate(self.drills):
            if i not in self._active and i not in self._done and t >= d.start_s:
                self.twin.inject(d.fault, d.target or None, True)
                self._active.add(i)
                self.drill_log.append({"drill": i, "fault": d.fault, "target": d.target, "on_s": t})
                print(f"twin: drill {d.fault} {d.target} on at {t:.2f} s", flush=True)
            elif i in self._active and t >= d.end_s:
                self.twin.inject(d.fault, d.target or None, False)
                self._active.discard(i)
                self._done.add(i)
                self.drill_log.append({"drill": i, "fault": d.fault, "target": d.target, "off_s": t})

    def on_shutdown(self) -> None:
        twin = getattr(self, "twin", None)
        if twin is not None:
            twin.close()
            if self.qpos_log:
                np.save(f"{self.params.link_dir}/qpos.npy", np.array(self.qpos_log))
                np.save(f"{self.params.link_dir}/qpos_t.npy", np.array(self.qpos_times))

    def extra_stats(self) -> dict[str, Any]:
        twin = getattr(self, "twin", None)
        return {} if twin is None else {"twin": twin.stats(), "drills": self.drill_log}

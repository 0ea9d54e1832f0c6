"""Terrains built from parameters: flat ground, a slope "peak" (up then down at one angle), and stairs.

Each terrain is a frozen dataclass that writes static box geoms (contype 0, conaffinity 1: only the feet touch
them). The course starts ``start_x`` metres ahead of the robot's start along +x.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Literal

TerrainKind = Literal["flat", "slope", "stairs"]


@dataclass(frozen=True)
class Terrain:
    """A terrain. ``slope``: ``angle_deg`` and ``ramp_length`` (horizontal, each side); ``stairs``:
    ``step_height`` (m), ``n_steps`` up then the same down, ``step_depth`` (0.5 m as in the report)."""

    kind: TerrainKind = "flat"
    angle_deg: float = 10.0
    ramp_length: float = 2.0
    step_height: float = 0.03
    n_steps: int = 3
    step_depth: float = 0.5
    start_x: float = 1.0
    width: float = 4.0
    friction: float = 1.0

    def __post_init__(self) -> None:
        if self.kind not in ("flat", "slope", "stairs"):
            raise ValueError(f"terrain kind must be flat, slope or stairs, got {self.kind!r}")
        if not 0.0 <= self.angle_deg < 45.0:
            raise ValueError(f"slope angle_deg must be in [0, 45), got {self.angle_deg}")
        if not 0.0 <= self.step_height <= 0.3:
            raise ValueError(f"stairs step_height must be in [0, 0.3] m, got {self.step_height}")
        if self.n_steps < 1 or self.step_depth <= 0 or self.ramp_length <= 0:
            raise ValueError("n_steps must be >= 1 and step_depth, ramp_length > 0")

    @property
    def length(self) -> float:
        """Horizontal length of the obstacle (m), from ``start_x``."""
        if self.kind == "slope":
            return 2 * self.ramp_length
        if self.kind == "stairs":
            return len(self.step_levels) * self.step_depth
        return 0.0

    @property
    def end_x(self) -> float:
        """x where the obstacle ends and flat ground resumes."""
        return self.start_x + self.length

    def height_at(self, x: float) -> float:
        """Ground height (m) at forward position x (the course is uniform in y)."""
        u = x - self.start_x
        if self.kind == "slope" and 0 <= u <= 2 * self.ramp_length:
            t = math.tan(math.radians(self.angle_deg))
            return t * (u if u <= self.ramp_length else 2 * self.ramp_length - u)
        if self.kind == "stairs" and 0 <= u < self.length:
            return self.step_levels[int(u // self.step_depth)] * self.step_height
        return 0.0

    @property
    def step_levels(self) -> tuple[int, ...]:
        """Stair levels in steps of ``step_height``: up 1..n, a top two steps deep, down n-1..1."""
        n = self.n_steps
        return tuple(range(1, n + 1)) + tuple(range(n, 0, -1))

    @property
    def geom_slots(self) -> int:
        """Obstacle geoms every terrain of this ``n_steps`` writes (unused ones pad, out of reach), so flat, slopes
        and stairs give models of one layout (geoms, BVH nodes, name lengths): robots on different terrains
        share a batch, each on its own model (``Batch.set_models``)."""
        return 2 * self.n_steps

    def add_to(self, worldbody: ET.Element) -> None:
        """Append the floor plane to an MJCF worldbody (before the robot: it is geom 0)."""
        ET.SubElement(worldbody, "geom", name="floor", type="plane", size="0 0 0.05", **self._surface())

    def _surface(self) -> dict[str, str]:
        return {"contype": "0", "conaffinity": "1", "material": "ground", "friction": f"{self.friction} 0.02 0.001"}

    def boxes(self) -> list[tuple[tuple[float, float, float], tuple[float, float, float], float]]:
        """The obstacle's boxes as (half sizes, centre, pitch about y in rad)."""
        out = []
        if self.kind == "slope" and self.angle_deg > 0:
            a = math.radians(self.angle_deg)
            half_len = self.ramp_length / math.cos(a) / 2
            thick = 0.05
            rise = self.ramp_length * math.tan(a)
            for i, sign in enumerate((1, -1)):
                cx = self.start_x + self.ramp_length * (i + 0.5)
                cz = rise / 2 - thick / 2 / math.cos(a)  # tilted about y, top face on the ramp line
                out.append(((half_len + 0.01, self.width / 2, thick / 2), (cx, 0.0, cz), -sign * a))
        elif self.kind == "stairs" and self.step_height > 0:
            for i, level in enumerate(self.step_levels):
                h = level * self.step_height
                cx = self.start_x + (i + 0.5) * self.step_depth
                out.append(((self.step_depth / 2, self.width / 2, h / 2), (cx, 0.0, h / 2), 0.0))
        return out

    def add_obstacles_to(self, worldbody: ET.Element) -> None:
        """Append exactly ``geom_slots`` world geoms ``terrain_<k>``: the obstacle's boxes, then padding."""
        boxes = self.boxes()
        for k in range(self.geom_slots):
            if k < len(boxes):
                size, pos, pitch = boxes[k]
                ET.SubElement(worldbody, "geom", name=f"terrain_{k}", type="box", size=" ".join(map(str, size)),
                              pos=" ".join(map(str, pos)), euler=f"0 {pitch} 0", **self._surface())
            else:  # padding: a collidable box (so the BVH layout matches) 10 m under the floor, never reached
                ET.SubElement(worldbody, "geom", name=f"terrain_{k}", type="box", size="0.01 0.01 0.01",
                              pos=f"0 0 {-10.0 - k}", group="4", rgba="0 0 0 0", **self._surface())

"""The obstacles the robot knows, as boxes in the world frame (the robot's base plane is z = 0).

Only what the robot knows goes here: the table, the bin and the object hypotheses the
skills have formed (boxes grown by a safety margin), never the true objects. Tasks build
these from their scenario's workcell; `default_workcell` mirrors the default scenario
for tests and benchmarks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

TABLE_THICKNESS = 0.1


@dataclass(frozen=True)
class BoxObstacle:
    """A box: centre (m), full side lengths (m) and a rotation about the world z axis (rad)."""

    name: str
    center: tuple[float, float, float]
    size: tuple[float, float, float]
    yaw: float = 0.0

    def __post_init__(self) -> None:
        if len(self.center) != 3 or len(self.size) != 3:
            raise ValueError(f"obstacle {self.name!r}: center and size need three values")
        if not all(s > 0 for s in self.size):
            raise ValueError(f"obstacle {self.name!r}: sides must be positive, got {self.size}")

    def pose(self) -> np.ndarray:
        """The box's 4x4 pose in the world frame."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        pose = np.eye(4)
        pose[:2, :2] = ((c, -s), (s, c))
        pose[:3, 3] = self.center
        return pose


def table_obstacle(
    center_xy: tuple[float, float] = (0.45, 0.0),
    size_xy: tuple[float, float] = (1.2, 0.9),
    height: float = 0.0,
    name: str = "table",
) -> BoxObstacle:
    """The table top as a slab whose upper face is at z = height, `TABLE_THICKNESS` thick."""
    return BoxObstacle(
        name,
        (center_xy[0], center_xy[1], height - TABLE_THICKNESS / 2),
        (size_xy[0], size_xy[1], TABLE_THICKNESS),
    )


def standing_room(
    region_x: tuple[float, float],
    region_y: tuple[float, float],
    height: float,
    table_z: float = 0.0,
    margin: float = 0.07,
    name: str = "standing room",
) -> BoxObstacle:
    """Where objects not found yet may stand: the region their centres may be in, grown by
    margin (the widest footprint's half), from the table up to `height` (the tallest)."""
    (x0, x1), (y0, y1) = region_x, region_y
    return BoxObstacle(
        name,
        ((x0 + x1) / 2, (y0 + y1) / 2, table_z + height / 2),
        (x1 - x0 + 2 * margin, y1 - y0 + 2 * margin, height),
    )


def bin_obstacles(
    position_xy: tuple[float, float] = (-0.1, 0.8),
    size_xyz: tuple[float, float, float] = (0.4, 0.3, 0.15),
    wall: float = 0.01,
    floor_z: float = 0.0,
    name: str = "bin",
) -> list[BoxObstacle]:
    """An open bin standing at floor_z: its floor and four walls (outer size size_xyz)."""
    (x, y), (sx, sy, sz) = position_xy, size_xyz
    if 2 * wall >= min(sx, sy):
        raise ValueError(f"bin wall {wall} leaves no room inside a {sx} x {sy} bin")
    return [
        BoxObstacle(f"{name}_floor", (x, y, floor_z + wall / 2), (sx, sy, wall)),
        BoxObstacle(f"{name}_wall_x+", (x + sx / 2 - wall / 2, y, floor_z + sz / 2), (wall, sy, sz)),
        BoxObstacle(f"{name}_wall_x-", (x - sx / 2 + wall / 2, y, floor_z + sz / 2), (wall, sy, sz)),
        BoxObstacle(f"{name}_wall_y+", (x, y + sy / 2 - wall / 2, floor_z + sz / 2), (sx, wall, sz)),
        BoxObstacle(f"{name}_wall_y-", (x, y - sy / 2 + wall / 2, floor_z + sz / 2), (sx, wall, sz)),
    ]


def hypothesis_obstacle(
    name: str,
    center_xy: tuple[float, float],
    size_xy: tuple[float, float],
    yaw: float,
    height: float,
    margin: float = 0.02,
    floor_z: float = 0.0,
) -> BoxObstacle:
    """An object hypothesis standing on floor_z, grown by margin on every side and on top.

    The box starts at the floor (it never floats above the table) and reaches
    height + margin above it.
    """
    if margin < 0:
        raise ValueError(f"hypothesis {name!r}: margin must be >= 0, got {margin}")
    top = height + margin
    return BoxObstacle(
        name,
        (center_xy[0], center_xy[1], floor_z + top / 2),
        (size_xy[0] + 2 * margin, size_xy[1] + 2 * margin, top),
        yaw,
    )


def default_workcell(table_height: float = 0.0) -> list[BoxObstacle]:
    """The table and bin of the default scenario (table 1.2 x 0.9 at (0.45, 0), bin at (-0.1, 0.8))."""
    return [table_obstacle(height=table_height), *bin_obstacles(floor_z=table_height)]

"""What the robot knows about its workcell: the table, the bin, where objects may stand.

It is given, not sensed, as on the real system; it never includes the objects.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Workcell:
    table_center: tuple[float, float]
    table_size: tuple[float, float]
    table_height: float
    bin_position: tuple[float, float]
    bin_size: tuple[float, float, float]
    bin_wall: float
    region_x: tuple[float, float]
    region_y: tuple[float, float]
    max_object_height: float = 0.3  # the size class the robot is told (a scenario's region.max_height)

    @property
    def region_reach(self) -> float:
        """The region's farthest point from the base axis (the world's z axis): no object's
        centre stands further out."""
        return max(math.hypot(x, y) for x in self.region_x for y in self.region_y)

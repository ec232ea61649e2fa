"""What the robot knows about its workcell: the table, the bin, where objects may stand.

It is given, not sensed, as on the real system; it never includes the objects.
"""

from __future__ import annotations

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

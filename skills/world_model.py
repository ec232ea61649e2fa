"""What the planner checks against: the workcell the robot was told about, and what it has felt.

One `CollisionModel` per episode, handed to every behaviour's `setup(world_model=...)`:
the table and the bin from the start, object hypotheses as exploration adds them.
Never the true objects.
"""

from __future__ import annotations

from skills.motion.collision import CollisionModel
from skills.motion.obstacles import bin_obstacles, table_obstacle
from skills.workcell import Workcell

CLEARANCE_M = 0.01  # planned paths keep this far from everything known


def known_world(workcell: Workcell, base_z: float | None = None) -> CollisionModel:
    """A collision model holding the table and the bin of the workcell."""
    z0 = workcell.table_height
    obstacles = [
        table_obstacle(workcell.table_center, workcell.table_size, z0),
        *bin_obstacles(workcell.bin_position, workcell.bin_size, workcell.bin_wall, z0),
    ]
    return CollisionModel(obstacles, clearance=CLEARANCE_M, base_z=z0 if base_z is None else base_z)

"""An object the robot believes in: where, how big, which way it faces, how sure.

Hypotheses come from clustering contacts (`skills.clustering`) and are refined by
probing (`skills.localize`). They are the robot's own beliefs: the judge matches
them to the truth afterwards, nothing here ever reads it.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

from skills.motion.obstacles import BoxObstacle, hypothesis_obstacle

UNSURE_CONFIDENCE = 0.3
"""A localized hypothesis no more confident than this was pinned down by one side at most."""


@dataclass(frozen=True)
class Hypothesis:
    """One believed object, in the world frame.

    Attributes:
        name: "h0", "h1", ...
        position: centre (x, y) of the footprint (m).
        size: footprint extent along its own x and y (m); a cylinder has both equal.
        yaw: rotation of the footprint's x axis about world z (rad).
        height: top above the table (m), when something touched the top; else None.
        min_height: the object is at least this tall (a pad met its side this high), or None.
        confidence: 0-1, from how many contacts and probes agree.
        n_contacts: contacts that support it.
        uncertainty: how far the centre may be off along (axis, across) (m, two sigma).
        axis: unit (x, y) of the direction the centre is least sure along.
        shape: "unknown" from the sweep; "box" or "cylinder" after probing.
        localized: probing refined it.
        probes: probe touches that refined it.
    """

    name: str
    position: tuple[float, float]
    size: tuple[float, float]
    yaw: float
    height: float | None = None
    min_height: float | None = None
    confidence: float = 0.5
    n_contacts: int = 0
    uncertainty: tuple[float, float] = (0.05, 0.05)
    axis: tuple[float, float] = (1.0, 0.0)
    shape: str = "unknown"
    localized: bool = False
    probes: int = 0

    def with_(self, **changes: object) -> Hypothesis:
        return replace(self, **changes)

    @property
    def explains(self) -> bool:
        """Whether it accounts for the contacts near its outline: localized, by two sides or more.

        Probed but pinned by one side at most (a top felt, or the near side only), it stays
        for planning and the report, but contacts near it are clustered again: seed 143's
        guess, 10 cm off the can, explained the can's later contact away.
        """
        return self.localized and self.confidence > UNSURE_CONFIDENCE

    def obstacle(self, margin: float, default_height: float, table_z: float = 0.0) -> BoxObstacle:
        """The hypothesis as a box the planner keeps clear of, grown by margin (and by its uncertainty)."""
        grow = 0.0 if self.localized else 0.5 * max(self.uncertainty)
        height = self.height if self.height is not None else default_height
        return hypothesis_obstacle(
            self.name,
            self.position,
            (self.size[0] + 2 * grow, self.size[1] + 2 * grow),
            self.yaw,
            height,
            margin=margin,
            floor_z=table_z,
        )

    def as_dict(self) -> dict:
        out = asdict(self)
        for key in ("position", "size", "uncertainty", "axis"):
            out[key] = [round(v, 4) for v in out[key]]
        out["yaw_deg"] = round(math.degrees(self.yaw), 2)
        del out["yaw"]
        for key in ("height", "min_height", "confidence"):
            if out[key] is not None:
                out[key] = round(out[key], 4)
        return out

"""Sweep planning: the arm configurations and arcs of a cane-like table sweep.

A sweep rotates the base with the arm stretched low over the table, so the
pads of the forearm and upper arm meet standing objects side-on. An arc is a
base rotation at one arm shape: the elbow down near the table, the upper arm
sloping down to it from the shoulder (its pads meet objects 0.3-0.6 m from the
base), the forearm reaching out level (0.6-1.2 m), the tool pointing up out of
the way. The sweep speed is set from the pad's
outermost point: the STACK_NOTES measurement puts the largest gentle contact
speed at 0.10 m/s for 25 Hz pad sampling.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from pydantic import BaseModel, ConfigDict, Field
from scipy.optimize import least_squares

from robots.frames import link_poses, pad_poses
from skills.workcell import Workcell

WRIST_2 = -math.pi / 2


class SweepParams(BaseModel):
    """Sweep settings (scenario: `skills: {sweep: {...}}`)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    speed_m_s: float = Field(0.10, gt=0.0, le=0.5)  # at the pad's outermost point
    # (elbow height, wrist height) above the table per arc; arcs alternate direction.
    arcs: tuple[tuple[float, float], ...] = ((0.09, 0.085),)
    lower_speed_m_s: float = Field(0.15, gt=0.0, le=0.5)  # lowering onto something only presses it down
    lift_rad: float = Field(0.62, gt=0.0)  # shoulder raise that lifts the arm over objects
    backoff_deg: float = Field(3.0, ge=0.0)
    min_gap_deg: float = Field(10.0, gt=0.0)  # an unfelt stretch narrower than this hides no object
    margin_deg: float = Field(4.0, ge=0.0)  # the arcs start and end this far outside the region
    move_speed_scale: float = Field(0.6, gt=0.0, le=1.0)  # for the unguarded repositioning moves


@dataclass(frozen=True)
class Arc:
    """One base rotation from `pan_from` to `pan_to` at an arm shape (elbow, wrist heights, world z)."""

    elbow_z: float
    wrist_z: float
    pan_from: float
    pan_to: float

    @property
    def direction(self) -> float:
        return math.copysign(1.0, self.pan_to - self.pan_from)


def heading(pan: float) -> float:
    """The world direction the arm points in for a base angle (the UR arm extends along -x at 0)."""
    return pan - math.pi


def pan_for(heading_rad: float) -> float:
    return heading_rad + math.pi


@lru_cache(maxsize=256)
def _shape(elbow_z: float, wrist_z: float, base_z: float) -> tuple[float, float, float]:
    """Shoulder, elbow, wrist-1 angles of the cane shape: elbow down at elbow_z, wrist at wrist_z, tool up."""

    def residual(x: np.ndarray) -> list[float]:
        q = np.array([math.pi, x[0], x[1], x[2], WRIST_2, 0.0])
        links = link_poses(q)
        return [
            links["forearm_link"][2, 3] + base_z - elbow_z,
            links["wrist_1_link"][2, 3] + base_z - wrist_z,
            links["flange"][2, 2] - 1.0,  # the tool's axis points up
        ]

    sol = least_squares(residual, (0.15, -0.15, 1.57), xtol=1e-12, ftol=1e-12)
    if sol.cost > 1e-10 or sol.x[1] > 0:
        raise ValueError(
            f"no elbow-down arm shape has the elbow at z={elbow_z} m and the wrist at z={wrist_z} m"
        )
    return tuple(float(v) for v in sol.x)


def arm_pose(pan: float, elbow_z: float, wrist_z: float, base_z: float = 0.0) -> np.ndarray:
    """The joint configuration of the sweep shape at base angle `pan` (heights in world z)."""
    shoulder, elbow, wrist = _shape(round(elbow_z, 6), round(wrist_z, 6), round(base_z, 6))
    return np.array([pan, shoulder, elbow, wrist, WRIST_2, 0.0])


def lifted_pose(q: np.ndarray, params: SweepParams) -> np.ndarray:
    """The sweep shape raised by the shoulder so that every pad clears standing objects."""
    lifted = np.array(q, dtype=float)
    lifted[1] -= params.lift_rad
    return lifted


def outer_radius(q: np.ndarray) -> float:
    """Distance from the base axis of the farthest pad centre: it moves fastest in a base rotation."""
    return max(math.hypot(T[0, 3], T[1, 3]) for T in pad_poses(q)[:10]) + 0.06


def pad_headings(q: np.ndarray, min_radius: float = 0.25) -> list[float]:
    """How far each pad that reaches the table region sits to the side of the arm's heading (rad).

    The UR's upper arm is offset along the shoulder axis, so at a given base angle the upper-arm
    pads feel objects some 20 degrees to the side of where the forearm pads do.
    """
    arm = heading(float(q[0]))
    offsets = []
    for T in pad_poses(q)[:10]:
        x, y = T[0, 3], T[1, 3]
        if math.hypot(x, y) >= min_radius:
            offsets.append(math.remainder(math.atan2(y, x) - arm, math.tau))
    return offsets


def plan_arcs(workcell: Workcell, params: SweepParams) -> list[Arc]:
    """Arcs whose every pad starts and ends outside the region, alternating direction."""
    xs, ys = workcell.region_x, workcell.region_y
    headings = [math.atan2(y, x) for x in xs for y in ys]
    margin = math.radians(params.margin_deg)
    arcs = []
    z0 = workcell.table_height
    for k, (elbow, wrist) in enumerate(params.arcs):
        offsets = pad_headings(arm_pose(math.pi, z0 + elbow, z0 + wrist, z0))
        lo = min(headings) - max(offsets) - margin
        hi = max(headings) - min(offsets) + margin
        a, b = (lo, hi) if k % 2 == 0 else (hi, lo)
        arcs.append(Arc(z0 + elbow, z0 + wrist, pan_for(a), pan_for(b)))
    return arcs

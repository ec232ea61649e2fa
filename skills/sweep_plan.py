"""Sweep planning: the arm shapes of a blind table sweep, their footprints and the first arc.

A sweep rotates the base with part of the arm held low over the table, so that
pads meet standing objects side-on. Two shape families:

- the **cane**: elbow down near the table, the upper arm sloping down to it from
  the shoulder (its pads meet objects 0.3-0.6 m from the base), the forearm
  reaching out level (0.6-1.2 m), the tool pointing up out of the way. One arc
  covers every reach at once, but the whole arm stops at the first object it
  meets, so an object behind another along the arm can stay unfelt (shadowed).
- the **cane tip**: elbow up, the forearm dropping steeply to a wrist held low,
  the tool pointing up. Only the wrist pads (8, 9) and the end of the forearm are
  low, a band about 0.3 m deep around the wrist's reach: inner objects pass under
  the raised arm, so a tip arc at a chosen reach looks behind them.

Every shape has a hover twin that clears the tallest object the robot is told to
expect, for hops and transits. The sweep speed is set from the outermost pad:
STACK_NOTES measured 0.10 m/s as the largest gentle contact speed with 25 Hz pads in a
model of one pad; this arm sweeps at 0.12 m/s (`SweepParams.speed_m_s` says what that
costs).
Heights here are above the table; the robot's base stands at table height.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field
from scipy.optimize import least_squares

from robots import model as rm
from robots.frames import link_poses, pad_poses
from skills.workcell import Workcell

WRIST_2 = -math.pi / 2
SHOULDER_Z = rm.DH_D[0]
HOVER_TOLERANCE_M = 1e-4  # a hover shape rises at most this much more than it must (each try: a pose solve)


class SweepParams(BaseModel):
    """Sweep settings (scenario: `skills: {sweep: {...}}`).

    `mode`: "whole_body" sweeps the cane first and then cane tips where the cane was
    blocked; "ee_only" is the end-effector baseline: the gripper alone sweeps straight
    tool lines over the region (`skills.sweep_ee`), its wrist F/T and finger taxels the
    only touch sensors. The `ee_` settings are that baseline's.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    mode: Literal["whole_body", "ee_only"] = "whole_body"
    # At the pad's outermost point that can meet an object. STACK_NOTES' 0.10 m/s is the largest
    # it measured safe at 25 Hz in a model of one pad. At 0.12, three_objects seeds 7-56: 4.6 s
    # less per episode (haptic), and one object toppled by a sweep in 100 episodes: blind seed
    # 29's 0.1 kg can, tilted 6 deg by the touch that stopped the arm, wobbled on its rim for 7 s
    # and fell. At 0.13 (haptic) that can toppled in 4 of 50 episodes, at 0.14 in 1 of 20.
    speed_m_s: float = Field(0.12, gt=0.0, le=0.5)
    # Where the sweeps showed the ground under every low pad free (a later look's arc between the
    # gaps it is for), as briskly as a landing there: only what moved there since can be met.
    # 0.5 m/s (this setting's bound, half the TCP's 1 m/s) and 0.35: fragile seeds 21-32 broke
    # no glass either way (peaks 6.2-8.9 N against 6.8-8.7 N, with the localization's and the
    # place's speeds raised with it).
    free_speed_m_s: float = Field(0.5, gt=0.0, le=0.5)
    # (elbow height, wrist height) above the table per cane arc; arcs alternate direction.
    arcs: tuple[tuple[float, float], ...] = ((0.105, 0.095),)
    # The wrist radius of the tip shapes (m). The 0.50 m tip's low pads reach the region's inner
    # edge (0.45 m): there, in a shadow, the next tip's raised forearm would meet an object high up.
    tip_reaches: tuple[float, ...] = (0.50, 0.62, 0.74, 0.86, 0.98, 1.10)
    tip_wrist_z: float = Field(0.085, gt=0.05)  # wrist joint height of the tip shapes (m)
    min_object_height: float = Field(0.10, gt=0.0)  # the size class: shortest object to meet (m)
    object_min_half_width: float = Field(0.02, ge=0.0)  # an object this narrow is still felt (m)
    object_hop_m: float = Field(0.08, gt=0.0)  # assumed object depth when hopping past a touch (m)
    mid_clearance_depth_m: float = Field(0.04, ge=0.0)  # tip forearms keep off felt objects this deep
    landing_clearance_m: float = Field(0.02, ge=0.0)  # keep landing pads this far from felt objects (m)
    hover_clearance_m: float = Field(0.03, ge=0.0)  # hover poses clear the tallest object by this
    lower_speed_m_s: float = Field(0.08, gt=0.0, le=0.5)  # onto a top: the soft pads give before they tell
    free_lower_speed_m_s: float = Field(0.5, gt=0.0, le=0.5)  # ... onto ground shown free
    backoff_m: float = Field(0.03, ge=0.0)  # back-off along the arc at the touching pad
    hop_retry_deg: float = Field(5.0, gt=0.0)  # further along after landing on something
    margin_deg: float = Field(4.0, ge=0.0)  # the cane arcs start and end this far outside the region
    move_speed_scale: float = Field(0.6, gt=0.0, le=1.0)  # for the repositioning moves at hover height
    cell_m: float = Field(0.01, gt=0.0)  # coverage grid resolution (m)
    min_unexplored_cells: int = Field(6, ge=1)  # a smaller unexplored patch cannot hide an object
    # A tip pass must reach this many unexplored cells (possible centres) to be worth its landing
    # and rise. At 30, explore seed 149's bottle stood unfelt in a 21-cell sliver beside a box; at
    # 12, clear_table seed 11's final look spends 23 s more on two slivers where nothing stood.
    min_pass_cells: int = Field(12, ge=1)
    explained_m: float = Field(0.05, ge=0.0)  # cells this close to a felt point belong to its object
    max_tip_passes: int = Field(12, ge=0)
    # The end-effector baseline (`skills.sweep_ee`): straight guarded tool lines, the gripper alone.
    ee_speed_m_s: float = Field(0.1, gt=0.0, le=0.5)  # the tool along a line: the skin sweeps' gentle speed
    ee_tip_height_m: float = Field(0.015, gt=0.0)  # the fingers' lowest point above the table (m)
    ee_tilt_deg: float = Field(28.0, ge=0.0, le=45.0)  # fingertips ahead of the body (its pad's bottom)
    # Rolled, the body hangs over the side already swept, but the wrist drops into tall objects'
    # reach, where no sensor of this mode feels them (at 20 degrees, to 0.24 m): upright.
    ee_roll_deg: float = Field(0.0, ge=0.0, le=40.0)
    ee_width_m: float = Field(0.035, ge=0.0)  # finger opening: narrower than the narrowest object
    ee_push_n: float = Field(0.3, gt=0.0)  # a push this strong at the fingertips stops the line
    ee_force_n: float = Field(3.0, gt=0.0)  # and any wrist force change this large
    ee_overlap_m: float = Field(0.005, ge=0.0)  # neighbouring lines' reach overlaps by this
    ee_backoff_m: float = Field(0.06, ge=0.0)  # back along the line after a touch, clear of a rocking top
    ee_object_depth_m: float = Field(0.12, gt=0.0)  # an object felt may reach this far beyond (m)
    ee_body_clearance_m: float = Field(0.02, ge=0.0)  # the body keeps this far from felt objects
    ee_lower_speed_m_s: float = Field(0.1, gt=0.0)  # down onto ground not known free
    ee_free_lower_speed_m_s: float = Field(0.3, gt=0.0)  # down onto ground known free
    ee_move_speed_m_s: float = Field(0.5, gt=0.0)  # above everything expected


LANDING_REACH_M = 0.085  # an object of the size class (12 cm across) reaches this far from its centre
# A footprint keeps the pads whose bottom is 1 cm below the height it is asked for; asked for the
# tallest top plus this, it keeps every pad that may brush the tallest object's rim.
TOP_BRUSH_M = 0.02


def object_reach(workcell: Workcell) -> float:
    """How far from the base axis an object may reach: its centre in the region, its footprint up
    to a size-class box corner beyond (1.14 m in three_objects). The arcs' pace is set there."""
    return workcell.region_reach + LANDING_REACH_M


def heading(pan: float) -> float:
    """The world direction the arm points in for a base angle (the UR arm extends along -x at 0)."""
    return pan - math.pi


def pan_for(heading_rad: float) -> float:
    return heading_rad + math.pi


def _solve(residual, guess: tuple[float, float, float]) -> tuple[np.ndarray, float]:
    sol = least_squares(residual, guess, xtol=1e-12, ftol=1e-12)
    return sol.x, float(sol.cost)


@lru_cache(maxsize=256)
def _shape(elbow_z: float, wrist_z: float, base_z: float) -> tuple[float, float, float]:
    """Shoulder, elbow, wrist-1 angles of the cane shape: elbow at elbow_z, wrist at wrist_z, tool up."""

    def residual(x: np.ndarray) -> list[float]:
        q = np.array([math.pi, x[0], x[1], x[2], WRIST_2, 0.0])
        links = link_poses(q)
        return [
            links["forearm_link"][2, 3] + base_z - elbow_z,
            links["wrist_1_link"][2, 3] + base_z - wrist_z,
            links["flange"][2, 2] - 1.0,  # the tool's axis points up
        ]

    # The planar guess (shoulder, elbow, wrist-1 in one vertical plane) is nearly exact.
    drop_upper = (SHOULDER_Z + base_z - elbow_z) / -rm.DH_A[1]
    drop_fore = (elbow_z - wrist_z) / -rm.DH_A[2]
    if abs(drop_upper) >= 1 or abs(drop_fore) >= 1:
        raise ValueError(f"the arm cannot put the elbow at z={elbow_z} m and the wrist at z={wrist_z} m")
    shoulder = math.asin(drop_upper)
    elbow = math.asin(drop_fore) - shoulder
    x, cost = _solve(residual, (shoulder, elbow, math.pi / 2 - shoulder - elbow))
    if cost > 1e-10:
        raise ValueError(f"no cane shape has the elbow at z={elbow_z} m and the wrist at z={wrist_z} m")
    return tuple(float(v) for v in x)


@lru_cache(maxsize=256)
def _tip(reach: float, wrist_z: float) -> tuple[float, float, float]:
    """Shoulder, elbow, wrist-1 angles of the cane tip: elbow up, wrist joint at (reach, wrist_z), tool up.

    In closed form: the wrist joint's place depends on the shoulder and elbow alone (a planar
    two-link arm of the upper arm and forearm), and the tool points up when the three angles
    sum to 90 degrees. (A least-squares solve cost 2.4 ms; hover searches make hundreds.)
    """
    a2, a3 = rm.DH_A[1], rm.DH_A[2]
    x, y = -reach, wrist_z - SHOULDER_Z
    c = (x * x + y * y - a2 * a2 - a3 * a3) / (2 * a2 * a3)
    if abs(c) > 1.0:
        raise ValueError(f"no tip shape has the wrist at reach {reach} m, height {wrist_z} m")
    elbow = math.acos(c)  # the elbow-up branch
    shoulder = math.remainder(
        math.atan2(y, x) - math.atan2(a3 * math.sin(elbow), a2 + a3 * math.cos(elbow)), math.tau
    )
    wrist = math.pi / 2 - shoulder - elbow
    joint = link_poses(np.array([math.pi, shoulder, elbow, wrist, WRIST_2, 0.0]))["forearm_link"][:3, 3]
    line = SHOULDER_Z + (wrist_z - SHOULDER_Z) * joint[0] / reach  # shoulder-to-wrist line under the elbow
    if joint[2] < line + 0.02:
        raise ValueError(f"no elbow-up tip shape has the wrist at reach {reach} m, height {wrist_z} m")
    return shoulder, elbow, wrist


@dataclass(frozen=True)
class ArmShape:
    """A sweep shape, posed at any base angle by `pose(pan)`.

    kind "cane": `a` is the elbow height, `b` the wrist height (above the table);
    kind "tip": `a` is the wrist joint's reach from the base axis, `b` its height.
    """

    kind: Literal["cane", "tip"]
    a: float
    b: float

    @property
    def name(self) -> str:
        return f"cane {self.a:.2f}/{self.b:.2f}" if self.kind == "cane" else f"tip {self.a:.2f}"

    def joints(self) -> tuple[float, float, float]:
        if self.kind == "cane":
            return _shape(round(self.a, 6), round(self.b, 6), 0.0)
        return _tip(round(self.a, 6), round(self.b, 6))

    def pose(self, pan: float) -> np.ndarray:
        shoulder, elbow, wrist = self.joints()
        return np.array([pan, shoulder, elbow, wrist, WRIST_2, 0.0])


def arm_pose(pan: float, elbow_z: float, wrist_z: float, base_z: float = 0.0) -> np.ndarray:
    """The joint configuration of the cane shape at base angle `pan` (heights in world z)."""
    shoulder, elbow, wrist = _shape(round(elbow_z, 6), round(wrist_z, 6), round(base_z, 6))
    return np.array([pan, shoulder, elbow, wrist, WRIST_2, 0.0])


def outer_radius(q: np.ndarray) -> float:
    """Distance from the base axis of the farthest pad centre: it moves fastest in a base rotation."""
    return max(math.hypot(T[0, 3], T[1, 3]) for T in pad_poses(q)[:10]) + 0.06


def pad_samples(
    q: np.ndarray, step: float = 0.01, inset: bool = False
) -> list[tuple[int, np.ndarray, np.ndarray, float]]:
    """Points along every pad (base frame): (pad, centre points (n, 3), bottom heights (n,), half-width).

    A disc of the half-width around each point covers the pad's top view, and a little more
    at its flat ends; `inset` pulls the end points in so that the discs stay inside it.
    """
    out = []
    for pad, T in zip(rm.MODEL.pads, pad_poses(q), strict=True):
        shape = pad.shape
        if shape.kind == "cylinder":
            radius, length = shape.size
            axis = T[:3, 2]
            end = length / 2
            if inset:
                end -= min(radius, length / 2) * math.sqrt(max(0.0, 1.0 - axis[2] ** 2))
            n = max(2, math.ceil(2 * end / step) + 1)
            points = T[:3, 3] + np.outer(np.linspace(-end, end, n), axis)
            bottom = points[:, 2] - radius * math.sqrt(max(0.0, 1.0 - axis[2] ** 2))
            out.append((pad.index, points, bottom, radius))
        else:
            half = np.asarray(shape.size) / 2
            corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
            world = corners @ T[:3, :3].T + T[:3, 3]
            grid = np.array([[u, v, 0.0] for u in (-1, 0, 1) for v in (-1, 0, 1)]) * half
            points = grid @ T[:3, :3].T + T[:3, 3]
            bottom = np.full(len(points), world[:, 2].min())
            out.append((pad.index, points, bottom, float(np.max(half[:2]) / 2)))
    return out


def clearance(q: np.ndarray, min_radius: float) -> float:
    """The lowest pad bottom above the table over everything at least min_radius from the base axis."""
    lowest = math.inf
    for _, points, bottom, radius in pad_samples(q):
        reach = np.hypot(points[:, 0], points[:, 1]) + radius
        far = reach >= min_radius
        if far.any():
            lowest = min(lowest, float(bottom[far].min()))
    return lowest


@dataclass(frozen=True)
class Footprint:
    """Where a shape at heading 0 would meet an object of the size class: discs on the table.

    A disc k at polar (rho[k], phi[k]) with radius width[k] (the pad's half-width grown by the
    narrowest object's half-width): an object whose centre lies in a disc is touched.
    """

    rho: np.ndarray
    phi: np.ndarray
    width: np.ndarray
    pads: np.ndarray
    bottom: np.ndarray  # each disc's pad bottom above the table (m)


@lru_cache(maxsize=64)
def footprint(
    shape: ArmShape,
    min_object_height: float,
    grow: float,
    pads: tuple[int, ...],
    inset: bool = True,
    above: float | None = None,
) -> Footprint:
    """The low discs of `shape` (pads in `pads` whose bottom is below the shortest object's top).

    `inset` keeps the discs inside the pads' top view (what a pass surely covered); without
    it they reach a little past the pads' flat ends (what a pass may touch). `above` keeps
    only the discs whose bottom is at least that high (a tip's raised forearm).
    """
    return pose_footprint(shape.pose(math.pi), min_object_height, grow, pads, inset, above)


def pose_footprint(
    q: np.ndarray,
    min_object_height: float,
    grow: float,
    pads: tuple[int, ...],
    inset: bool = True,
    above: float | None = None,
) -> Footprint:
    """`footprint` of any arm pose, its base turned to heading 0 (pose it with `heading(q[0])`)."""
    q = np.array([math.pi, *q[1:]], dtype=float)
    rho, phi, width, which, lows = [], [], [], [], []
    for pad, points, bottom, radius in pad_samples(q, inset=inset):
        if pad not in pads:
            continue
        low = (bottom < min_object_height - 0.01) & (bottom > -0.005)
        if above is not None:
            low &= bottom >= above - 0.01
        for p, b in zip(points[low], bottom[low], strict=True):
            rho.append(math.hypot(p[0], p[1]))
            phi.append(math.atan2(p[1], p[0]))
            width.append(radius + grow)
            which.append(pad)
            lows.append(float(b))
    return Footprint(
        np.array(rho), np.array(phi), np.array(width), np.array(which, dtype=int), np.array(lows)
    )


def hover_shape(shape: ArmShape, height: float, min_radius: float) -> ArmShape:
    """The shape's twin whose every pad beyond min_radius clears `height` above the table.

    A cane is raised with its forearm kept level; a tip keeps its reach and lifts the
    wrist, pulling the wrist in where the stretched arm cannot lift the upper arm enough.
    """
    reaches = [shape.a] if shape.kind == "cane" else [shape.a - 0.05 * k for k in range(6)]
    for reach in reaches:

        def raised(z: float, reach: float = reach) -> ArmShape:
            if shape.kind == "cane":
                return ArmShape("cane", z, max(shape.b, z - (shape.a - shape.b)))
            return ArmShape("tip", reach, z)

        def clear(z: float, raised=raised) -> float | None:
            try:
                return clearance(raised(z).pose(math.pi), min_radius)
            except ValueError:
                return None  # out of reach: raised too far

        lo, hi = (shape.a, 0.7) if shape.kind == "cane" else (shape.b, 0.7)
        while clear(hi) is None and hi > lo + 0.01:
            hi -= 0.02
        if (clear(hi) or -1.0) < height:
            continue
        while hi - lo > HOVER_TOLERANCE_M:  # bisection on how high the shape is raised
            mid = 0.5 * (lo + hi)
            c = clear(mid)
            lo, hi = (lo, mid) if c is not None and c >= height else (mid, hi)
        return raised(hi)
    raise ValueError(f"{shape.name}: no hover shape clears {height:.2f} m beyond {min_radius:.2f} m")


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


@dataclass(frozen=True)
class Arc:
    """One base rotation from `pan_from` to `pan_to` at one arm shape."""

    shape: ArmShape
    pan_from: float
    pan_to: float

    @property
    def direction(self) -> float:
        return math.copysign(1.0, self.pan_to - self.pan_from)


def region_headings(workcell: Workcell) -> tuple[float, float]:
    xs, ys = workcell.region_x, workcell.region_y
    headings = [math.atan2(y, x) for x in xs for y in ys]
    return min(headings), max(headings)


def plan_arcs(workcell: Workcell, params: SweepParams) -> list[Arc]:
    """The cane arcs: every pad starts and ends outside the region, alternating direction."""
    lo_h, hi_h = region_headings(workcell)
    margin = math.radians(params.margin_deg)
    arcs = []
    for k, (elbow, wrist) in enumerate(params.arcs):
        shape = ArmShape("cane", elbow, wrist)
        offsets = pad_headings(shape.pose(math.pi))
        lo = lo_h - max(offsets) - margin
        hi = hi_h - min(offsets) + margin
        a, b = (lo, hi) if k % 2 == 0 else (hi, lo)
        arcs.append(Arc(shape, pan_for(a), pan_for(b)))
    return arcs


def tip_shapes(params: SweepParams) -> list[ArmShape]:
    return [ArmShape("tip", r, params.tip_wrist_z) for r in params.tip_reaches]

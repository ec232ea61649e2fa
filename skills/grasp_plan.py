"""Grasp planning from what the robot believes about an object: a footprint, a yaw and a height.

A grasp is a top-down pinch: the tool's z axis points down, the fingers close along
the tool's y axis at the angle ``closing_yaw`` in the table plane. From an estimate
(centre, footprint, yaw, height) this module chooses the closing direction (across
the box's narrower side, or for a cylinder any direction), the opening (the width
across plus a margin per side for the estimate's error), the grasp height (the pads
on the object, the gripper body above its top, the fingertips above the table), a
pre-grasp pose above, and the straight descent between them; both are checked for
collisions against the table, the bin and the *other* hypotheses.

Only what the robot knows enters here: the workcell and its hypotheses, never the
true objects.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Protocol, runtime_checkable

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from robots import model as rm
from robots.kinematics import ik, tool_pose, tool_y_yaw
from skills.motion.cartesian import straight_line
from skills.motion.collision import CollisionModel
from skills.motion.obstacles import BoxObstacle, bin_obstacles, hypothesis_obstacle, table_obstacle
from skills.motion.poses import down_pose
from skills.workcell import Workcell

PAD_HALF_LENGTH = rm.FINGERTIP_PAD_SIZE[2] / 2
# The gripper body's underside sits this far above the TCP (the fingers below it carry the pads).
BODY_ABOVE_TCP = rm.FINGER_LENGTH - PAD_HALF_LENGTH
# The fingertips reach this far below the TCP.
TIPS_BELOW_TCP = PAD_HALF_LENGTH
FINGER_THICKNESS = rm.FINGER_THICKNESS
MAX_OPENING = 2 * rm.MAX_HALF_STROKE
# The fingers stand around an object (`fingers_around`): this near its centre and its grasp
# height, the footprint this far inside each open finger.
AROUND_OFF_M = 0.015
AROUND_HEIGHT_M = 0.01
AROUND_ROOM_M = 0.005
STAY_MARGIN_M = 0.015  # a box grasped across its wider side without turning: this much room per side
WRIST_ROOM_RAD = 0.5  # joint 6 stays this far inside its limits after the carry to the bin
SEARCH_STEP_M = 0.08  # how far the next look for an object not found goes along its uncertain direction


@runtime_checkable
class GraspTarget(Protocol):
    """What a grasp needs to know about an object: a standing box (cylinders: a square footprint).

    Attributes:
        center_xy: the footprint's centre in the world (m).
        size_xy: the footprint's full extent along its own x and y (m).
        yaw: the footprint's rotation about the world z axis (rad).
        height: how tall it stands above the table (m).
    """

    @property
    def center_xy(self) -> tuple[float, float]: ...

    @property
    def size_xy(self) -> tuple[float, float]: ...

    @property
    def yaw(self) -> float: ...

    @property
    def height(self) -> float: ...


@dataclass(frozen=True)
class ObjectEstimate:
    """A plain `GraspTarget`: what the robot believes about one object.

    ``round`` marks a footprint that looks round (any closing direction will do).
    ``uncertain_yaw`` is the direction in the table plane along which the position is
    least known, and ``uncertainty_m`` how far off it may be along it: a round object
    is then grasped closing along that direction, with the opening widened to match,
    so that the closing itself finds the object (the first finger to touch re-centres).
    ``height_known`` False: no top was felt, ``height`` is the size class's and the
    haptic grasp looks for the object from there down.
    """

    name: str
    center_xy: tuple[float, float]
    size_xy: tuple[float, float]
    yaw: float
    height: float
    round: bool = False
    confidence: float = 1.0
    uncertainty_m: float = 0.0
    uncertain_yaw: float | None = None
    height_known: bool = True

    def moved_to(self, center_xy: tuple[float, float]) -> ObjectEstimate:
        """The estimate at a position the fingers found: that position is known now."""
        return replace(self, center_xy=center_xy, uncertainty_m=0.0)

    searched: int = 0

    def searched_across(self, closing_yaw: float) -> ObjectEstimate:
        """After closing on nothing along closing_yaw: where to look next time.

        An estimate uncertain along one direction is looked for along it, a step of the
        open gripper's reach to either side in turn; otherwise the next closing is across.
        """
        if self.uncertain_yaw is not None and self.uncertainty_m >= 0.03 and self.searched < 2:
            step = SEARCH_STEP_M * (1 if self.searched == 0 else -2)
            axis = np.array([math.cos(self.uncertain_yaw), math.sin(self.uncertain_yaw)])
            x, y = np.asarray(self.center_xy) + step * axis
            return replace(self, center_xy=(float(x), float(y)), searched=self.searched + 1)
        return replace(self, uncertain_yaw=closing_yaw + math.pi / 2, searched=self.searched + 1)


def as_estimate(target: object, name: str = "object", default_height: float = 0.3) -> ObjectEstimate:
    """Any hypothesis-like object as an `ObjectEstimate`.

    Accepts a `GraspTarget`, or exploration's `skills.hypothesis.Hypothesis` (``position``,
    ``size``, ``yaw``, ``height`` or None when no top was felt, ``uncertainty`` (along,
    across; two sigma) along ``axis``, ``shape``), so the grasp does not depend on how
    exploration stores them. A height never felt becomes `default_height` (the size class).
    """
    if isinstance(target, ObjectEstimate):
        return target

    def first(*names: str, default: object = None) -> object:
        for n in names:
            if hasattr(target, n):
                value = getattr(target, n)
                return value() if callable(value) else value
        return default

    center = first("center_xy", "position", "center")
    size = first("size_xy", "footprint", "size", "extent", default=(0.07, 0.07))
    if center is None:
        raise AttributeError(f"{type(target).__name__} has no position")
    yaw = float(first("yaw", default=0.0))  # type: ignore[arg-type]
    raw_height = first("height")
    height_known = raw_height is not None
    height = float(raw_height) if height_known else default_height  # type: ignore[arg-type]
    shape = str(first("shape", default="") or "")
    label = str(first("name", "label", "id", default=name))
    confidence = float(first("confidence", default=1.0))  # type: ignore[arg-type]
    cx, cy = (float(v) for v in list(center)[:2])  # type: ignore[call-overload]
    sx, sy = (float(v) for v in list(size)[:2])  # type: ignore[call-overload]
    is_round = shape == "cylinder" or (shape in ("", "unknown") and abs(sx - sy) < 0.1 * max(sx, sy, 1e-6))
    uncertainty = first("uncertainty")
    along = float(next(iter(uncertainty))) if uncertainty is not None else 0.0  # type: ignore[call-overload]
    axis = first("axis")
    uncertain_yaw = None
    if axis is not None and along > 0:
        ax, ay = (float(v) for v in list(axis)[:2])  # type: ignore[call-overload]
        uncertain_yaw = math.atan2(ay, ax)
    localized = bool(first("localized", default=False))
    return ObjectEstimate(
        label,
        (cx, cy),
        (sx, sy),
        yaw,
        height,
        is_round,
        confidence,
        uncertainty_m=0.0 if localized else min(0.05, along),
        uncertain_yaw=uncertain_yaw,
        height_known=height_known,
    )


class GraspParams(BaseModel):
    """The grasp skill's parameters (a scenario's ``skills: grasp:`` overrides them)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    haptic_feedback: bool = True
    """True: the taxels drive closing, re-centring and force; False: close at `force_n` and lift."""
    opening_margin_m: float = Field(0.025, ge=0.0, le=0.06)
    """Opening beyond the estimated width, per side: the error the estimate may have."""
    depth_below_top_m: float = Field(0.045, gt=0.0)
    """TCP (pad centre) below the object's top: pads on the object, the body above it."""
    body_clearance_m: float = Field(0.012, ge=0.0)
    """Least gap between the gripper body and the object's top."""
    tip_clearance_m: float = Field(0.012, ge=0.0)
    """Least gap between the fingertips and the table."""
    pregrasp_clearance_m: float = Field(0.05, gt=0.0)
    """Fingertips this far above the object's top before the descent."""
    hypothesis_margin_m: float = Field(0.02, ge=0.0)
    """Other hypotheses are grown by this much for collision checks."""
    approach_speed: float = Field(0.7, gt=0.0, le=1.0)
    """Speed scale of the free-space move to the pre-grasp pose."""
    descent_speed_m_s: float = Field(0.08, gt=0.0)
    force_n: float = Field(40.0, ge=rm.GRIP_FORCE_RANGE[0], le=rm.GRIP_FORCE_RANGE[1])
    """Blind grasp: the force the gripper closes at."""
    close_lead_m: float = Field(0.0005, gt=0.0)
    """Haptic grasp: how far the commanded width leads the fingers once near the object."""
    touch_n: float = Field(0.5, gt=0.0)
    """Force on a finger pad (above its rest reading) that counts as a touch."""
    hold_force_n: tuple[float, float] = (3.0, 6.0)
    """The safe band of the weaker finger's force (N)."""
    excessive_force_n: float = Field(9.0, gt=0.0)
    """Above this on either finger the grasp is excessive (below any fragile object's break force)."""
    width_step_m: float = Field(0.00005, gt=0.0)
    """Force regulation: the commanded width moves by this much per control period."""
    settle_periods: int = Field(10, ge=1)
    """Consecutive safe periods before the grasp counts as settled (seed 003: ten)."""
    max_recentre: int = Field(3, ge=0)
    recentre_min_m: float = Field(0.004, ge=0.0)
    """A one-sided touch re-centres the tool only if the other finger is further off than this."""
    lift_check_m: float = Field(0.03, gt=0.0)
    min_weight_n: float = Field(0.5, gt=0.0)
    """Weight on the wrist that says the object came up with the fingers."""
    slip_rows: float = Field(1.5, gt=0.0)
    """Drift of the contact centroid along the pads (taxel rows) that counts as slip."""
    max_regrip: int = Field(2, ge=0)
    planning_time_s: float = Field(1.0, gt=0.0)


@dataclass(frozen=True)
class GraspPlan:
    """A planned grasp of one estimate.

    Attributes:
        target: the estimate it was planned for.
        closing_yaw: the fingers close along (cos, sin) of this angle (rad).
        width_across: the estimate's width between the fingers (m).
        opening: the gripper opening for the descent (m).
        grasp_z: TCP height at the grasp (m, world).
        pregrasp: 4x4 tool pose above the object.
        grasp: 4x4 tool pose at the grasp.
        q_pregrasp: joints at the pre-grasp pose.
        descent: (n, 6) joint path of the straight descent, from q_pregrasp.
        table_z: the table top it stands on (m).
    """

    target: ObjectEstimate
    closing_yaw: float
    width_across: float
    opening: float
    grasp_z: float
    pregrasp: np.ndarray
    grasp: np.ndarray
    q_pregrasp: np.ndarray
    descent: np.ndarray
    table_z: float = 0.0

    @property
    def closing_axis(self) -> np.ndarray:
        """Unit vector (world) from the right finger to the left one."""
        return np.array([math.cos(self.closing_yaw), math.sin(self.closing_yaw), 0.0])

    @property
    def hang_below_tcp(self) -> float:
        """How far the object's bottom hangs below the TCP once lifted without slip (m)."""
        return self.grasp_z - self.table_z


class GraspPlanError(RuntimeError):
    """No grasp of this estimate is reachable and free: the message says why."""


def reference_q(xy: tuple[float, float]) -> np.ndarray:
    """The home posture turned towards a point: elbow up, tool down (the IK branch to prefer)."""
    q = np.array(rm.HOME, dtype=float)
    q[0] = math.pi + math.atan2(xy[1], xy[0])
    return q


def known_obstacles(
    workcell: Workcell, hypotheses: list[ObjectEstimate], margin: float, exclude: str | None = None
) -> list[BoxObstacle]:
    """The table, the bin and every hypothesis except ``exclude``, as collision boxes."""
    z0 = workcell.table_height
    obstacles = [table_obstacle(workcell.table_center, workcell.table_size, z0)]
    obstacles += bin_obstacles(workcell.bin_position, workcell.bin_size, workcell.bin_wall, z0)
    seen = set()
    for h in hypotheses:
        if h.name != exclude and h.name not in seen:
            seen.add(h.name)
            obstacles.append(
                hypothesis_obstacle(
                    f"hypothesis {h.name}", h.center_xy, h.size_xy, h.yaw, h.height, margin, z0
                )
            )
    return obstacles


def collision_model(
    workcell: Workcell,
    hypotheses: list[ObjectEstimate],
    margin: float,
    exclude: str | None = None,
    base_z: float | None = None,
) -> CollisionModel:
    """A collision model of what the robot knows (its base stands at table height by default)."""
    z = workcell.table_height if base_z is None else base_z
    return CollisionModel(known_obstacles(workcell, hypotheses, margin, exclude), base_z=z)


def closing_candidates(
    target: ObjectEstimate, wrist_yaw: float, stay: bool = False
) -> list[tuple[float, float]]:
    """(closing yaw, width across) to try, best first.

    A box closes across its narrower side first; a round footprint in any direction,
    starting from the one the wrist already has (least turning of joint 6). `stay`: the
    fingers stand around the object already, probed from several sides: the direction they
    have first (a box's side nearest it, if the gripper opens wide enough across it).
    """
    sx, sy = target.size_xy
    if target.round:
        width = max(sx, sy)
        first = wrist_yaw if target.uncertain_yaw is None or stay else target.uncertain_yaw
        yaws = [first + k * math.pi / 6 * s for k in range(4) for s in ((1,) if k == 0 else (1, -1))]
        return [(y, width) for y in yaws]
    options = [(target.yaw, sx), (target.yaw + math.pi / 2, sy)]
    options.sort(key=lambda o: o[1])
    if stay:
        fits = [o for o in options if o[1] + 2 * STAY_MARGIN_M <= MAX_OPENING]
        fits.sort(key=lambda o: abs(math.remainder(o[0] - wrist_yaw, math.pi)))
        options = fits + [o for o in options if o not in fits]
    return options


def wound_for_carry(q6: float, carry_turn: float) -> float:
    """Joint 6 at q6 or half turns from it (the gripper is symmetric), nearest first, such that
    it stays inside its limits when the carry, keeping the tool's yaw in the world, turns it
    on with the base by carry_turn.

    Every carry winds joint 6 on by the same sense of turn, and a grasp keeps what it has:
    at seed 7's third carry it stood at 5.4 rad and needed 6.9, and the only pose above the
    bin was a wrist flip, a 7 s carry instead of 4.
    """
    limit = rm.UPPER_LIMIT[5] - WRIST_ROOM_RAD
    for k in sorted(range(-4, 5), key=lambda k: (abs(k), abs(q6 + k * math.pi))):
        q = q6 + k * math.pi
        if abs(q) <= limit and abs(q + carry_turn) <= limit:
            return q
    return q6


def _nearest_half_turn(angle: float, reference: float) -> float:
    """The angle + k*pi nearest the reference (a parallel gripper is symmetric)."""
    return angle + math.pi * round((reference - angle) / math.pi)


def grasp_height(target: ObjectEstimate, params: GraspParams, table_z: float) -> float:
    """TCP height of the grasp: pads on the object, body above its top, tips above the table."""
    top = table_z + target.height
    z = top - params.depth_below_top_m
    z = max(z, top - BODY_ABOVE_TCP + params.body_clearance_m)  # the body must stay above the top
    z = min(z, top - PAD_HALF_LENGTH * 0.4)  # most of the pad on the object
    return max(z, table_z + TIPS_BELOW_TCP + params.tip_clearance_m)


def half_extent_along(target: ObjectEstimate, yaw: float) -> float:
    """How far the footprint reaches from its centre along the direction `yaw` (m)."""
    sx, sy = target.size_xy
    if target.round:
        return max(sx, sy) / 2
    a = yaw - target.yaw
    return abs(sx / 2 * math.cos(a)) + abs(sy / 2 * math.sin(a))


def fingers_around(
    tool: np.ndarray, width: float, target: ObjectEstimate, params: GraspParams, table_z: float
) -> bool:
    """Whether the open fingers already stand around the target at its grasp height.

    Where the last straddle of a localization leaves the gripper: pointing down, over the
    centre, pads at the grasp height and the footprint between them with room to spare. A
    grasp from there needs no approach from above and no descent.
    """
    if tool[2, 2] > -0.99:
        return False
    off = float(np.hypot(*(tool[:2, 3] - np.asarray(target.center_xy))))
    if off > AROUND_OFF_M or abs(tool[2, 3] - grasp_height(target, params, table_z)) > AROUND_HEIGHT_M:
        return False
    closing = math.atan2(tool[1, 1], tool[0, 1])
    return half_extent_along(target, closing) + off + AROUND_ROOM_M < width / 2


def arm_around(
    q: np.ndarray, width: float, target: ObjectEstimate, params: GraspParams, table_z: float
) -> bool:
    """`fingers_around` for the arm at joints q (its base stands at table height)."""
    base = np.eye(4)
    base[2, 3] = table_z
    return fingers_around(tool_pose(q, base), width, target, params, table_z)


def plan_grasp(
    target: ObjectEstimate,
    hypotheses: list[ObjectEstimate],
    workcell: Workcell,
    params: GraspParams,
    model: CollisionModel | None = None,
    wrist_yaw: float | None = None,
    q_now: Sequence[float] | None = None,
) -> GraspPlan:
    """The first reachable, collision-free top-down grasp of the target.

    `wrist_yaw`: the closing direction the tool has now, where it stays to grasp (the fingers
    around the object already): the closing yaw nearest it, and a round footprint along it.
    `q_now`: the arm's configuration now; the grasp then turns joint 6 as little as it can
    (a quarter turn at most: the gripper is symmetric), or half a turn more where the carry
    to the bin would take it past its limit (`wound_for_carry`). Without it, joint 6 goes
    near its home angle: seed 7's approach from the bin unwound it by 6.8 rad, 2 s of robot time.

    Raises:
        GraspPlanError: the object is too wide for the gripper, or no candidate is
            reachable and free (the reason of the last one is given).
    """
    table_z = workcell.table_height
    model = model or collision_model(workcell, hypotheses, params.hypothesis_margin_m, exclude=target.name)
    base = model.base_pose
    q_ref = reference_q(target.center_xy)
    if q_now is not None:
        carry_turn = reference_q(workcell.bin_position)[0] - q_ref[0]
        q_ref[5] = wound_for_carry(float(q_now[5]), carry_turn)
    z = grasp_height(target, params, table_z)
    top = table_z + target.height
    pre_z = top + params.pregrasp_clearance_m + TIPS_BELOW_TCP
    reason = "no candidate"
    if wrist_yaw is not None:
        home_yaw = wrist_yaw
    elif q_now is not None:
        home_yaw = tool_y_yaw(q_ref)
    else:
        home_yaw = _nearest_half_turn(tool_y_yaw(q_ref), 0.0)
    for yaw, width in closing_candidates(target, home_yaw, stay=wrist_yaw is not None):
        if width + 0.004 > MAX_OPENING:
            reason = f"{width * 100:.1f} cm across is wider than the gripper opens"
            continue
        yaw = _nearest_half_turn(yaw, home_yaw)
        margin = max(params.opening_margin_m, target.uncertainty_m)
        opening = min(MAX_OPENING, width + 2 * margin)
        cx, cy = target.center_xy
        grasp = down_pose((cx, cy, z), yaw)
        pre = down_pose((cx, cy, pre_z), yaw)
        branches = ik(pre, q_ref, base=base)
        if len(branches) == 0:
            reason = "pre-grasp pose out of reach"
            continue
        q_pre = branches[0]
        if (pair := model.first_collision(q_pre, opening)) is not None:
            reason = f"pre-grasp in collision: {pair}"
            continue
        line = straight_line(model, q_pre, grasp, step_m=0.01, gripper_width=opening)
        if not line.ok:
            reason = f"descent: {line.reason}"
            continue
        return GraspPlan(target, yaw, width, opening, z, pre, grasp, q_pre, line.path, table_z)
    raise GraspPlanError(reason)

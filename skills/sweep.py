"""The Sweep Table behaviour: blind passes that stop on touch, hop past objects and fill shadows.

A *pass* turns the base from one heading to another with the arm in one sweep
shape (`skills.sweep_plan`), guarded by the pads. On a touch the controller
stops the arm within one control period; the behaviour records the contact,
backs off, rises to the shape's hover twin, hops past the object (its assumed
depth plus the pad's own extent), lowers again (guarded: landing on something
is felt from above, and the landing moves further on), sweeps back to feel the
object's far side, and goes on. So every object a pass meets is felt from both
sides.

Without hops (`hop=False`, for a task that looks again once the objects met are
gone), a pass sweeps from one end until it meets something, then from its other
end back until it meets something: no slow lowering onto ground no sweep has
shown free, where a top might be. What lies between is left unexplored for the
next look, and a later look that met something leaves its other gaps to the next
one too (they are the shadows of what it met).

Whole-body mode sweeps the cane over the whole region first; what the cane could
not feel (the shadows behind the objects that stopped it, see
`skills.coverage`) is then swept with cane-tip passes, the largest unexplored
stretch first, until nothing big enough to hide an object is left. The
end-effector baseline (`mode: ee_only`) does the tip passes only.

`update()` only polls; every motion is the robot controller's. The plan is a
generator, so what happens next depends on what was felt.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from functools import lru_cache
from typing import Literal

import numpy as np
import py_trees
from py_trees.common import Access, Status

from robots import model as rm
from robots.frames import pad_poses
from robots.robot import Robot
from robots.snapshot import MotionState
from skills.contact import Contact, estimate_contact, pad_motion
from skills.coverage import FREE_MARGIN_M, MIN_FREE_STRETCH_RAD, CoverageMap
from skills.guards import GuardSpec, make_guard
from skills.motion.obstacles import standing_room
from skills.motion.planner import plan
from skills.motion.timing import JointTrajectory, time_path
from skills.move import motion_kind, still_moving
from skills.sweep_plan import (
    LANDING_REACH_M,
    TOP_BRUSH_M,
    ArmShape,
    SweepParams,
    clearance,
    heading,
    hover_shape,
    object_reach,
    pan_for,
    plan_arcs,
    tip_shapes,
)
from skills.workcell import Workcell
from skills.world_model import known_world

PLANS_PER_PASS = 4  # a safety net: tip plans tried per pass swept
MAX_STEPS = 600  # a safety net: no sweep needs this many motions
RAMP_SCALE = 0.5  # slow moves still accelerate at half the arm's limits
STRAIGHT_UP = (-math.pi / 2, 0.0)  # shoulder, elbow of the arm pointing straight up
BACK_OFF_RAD = math.radians(40.0)  # a pass may back away this far from its stretch to land
FREE_SEEK_RAD = math.radians(12.0)  # a pass may start this much further out to land quickly

Step = tuple[str, np.ndarray, float, bool]  # (what, joint target or path from here, speed scale, guarded)


def _explained_by(h, contact: Contact, margin: float = 0.03) -> bool:
    """Whether a localized hypothesis accounts for a contact: a candidate point on its outline."""
    pts = contact.candidate_points()[:, :2] - np.asarray(h.position)
    c, s = math.cos(h.yaw), math.sin(h.yaw)
    local = np.abs(pts @ np.array([[c, -s], [s, c]]))
    outside = np.linalg.norm(np.maximum(local - np.asarray(h.size) / 2, 0.0), axis=1)
    return bool(outside.min() <= margin)


def _base(robot: Robot) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = robot.base_position
    return T


def _pad_points(q: np.ndarray) -> np.ndarray:
    """Pad centres and axis ends (k, 3), base frame: what moves fastest in a motion."""
    points = []
    for pad, T in zip(rm.MODEL.pads, pad_poses(q), strict=True):
        points.append(T[:3, 3])
        if pad.shape.kind == "cylinder":
            half = pad.shape.size[1] / 2 * T[:3, 2]
            points += [T[:3, 3] + half, T[:3, 3] - half]
    return np.array(points)


def timed(path: np.ndarray, scale: float | np.ndarray) -> JointTrajectory:
    """A joint path timed at `scale` of the joints' top speeds, accelerating briskly.

    `time_path`'s speed_scale slows the acceleration and jerk with the speed, so a slow move
    spends most of its time ramping up and down; a guarded move stops with the robot's own
    ramp whatever its profile, so only the cruising speed needs to be low. `scale` may be
    one per path segment, each segment's own.
    """
    scale = np.clip(np.asarray(scale, dtype=float), 1e-3, 1.0)
    brisk = np.maximum(scale, RAMP_SCALE)
    if scale.ndim:  # per segment: rows of limits
        scale, brisk = scale[:, None], brisk[:, None]
    return time_path(
        path,
        max_velocity=np.array(rm.MAX_VELOCITY) * scale,
        max_acceleration=np.array(rm.MAX_ACCELERATION) * brisk,
        max_jerk=np.array(rm.MAX_JERK) * brisk,
    )


def speed_scale(
    q_from: np.ndarray, q_to: np.ndarray, speed_m_s: float, reach_m: float | None = None
) -> float:
    """The time_path speed scale that keeps every pad below speed_m_s on the joint segment.

    `reach_m`: no object stands further than this from the base axis. Where only the base
    turns, a pad's point moves at its radius times the turn's rate, so a touch, wherever it
    happens, is no faster than speed_m_s when the radius reach_m is (the cane's wrist end,
    1.26 m out with its pads, swings beyond three_objects' objects, 1.14 m at most).
    """
    q_from, q_to = np.asarray(q_from, float), np.asarray(q_to, float)
    dq = q_to - q_from
    if not np.any(dq):
        return 1.0
    travel = 0.0
    end, b = math.nan, None
    for s in np.linspace(0.0, 1.0, 6)[:-1]:
        # A fifth's start is mostly the last one's end, to the bit: its pads are known then.
        a = b if s == end else _pad_points(q_from + s * dq)
        end = s + 0.2
        b = _pad_points(q_from + end * dq)
        travel = max(travel, float(np.max(np.linalg.norm(b - a, axis=1))) * 5.0)
    travel += 0.06 * float(np.max(np.abs(dq)))  # the pads' own radius turning
    if reach_m is not None and float(np.max(np.abs(dq[1:]))) < 1e-6:
        travel = min(travel, reach_m * abs(float(dq[0])))
    limiting = float(np.max(np.abs(dq) / np.array(rm.MAX_VELOCITY)))
    # At scale s the limiting joint cruises at s * its limit; the pads move in proportion.
    return float(min(1.0, speed_m_s * limiting / max(travel, 1e-9)))


@lru_cache(maxsize=64)
def _hover(shape: ArmShape, height: float, min_radius: float) -> ArmShape:
    return hover_shape(shape, height, min_radius)


def _extent_along(pad: int, q: np.ndarray, direction: np.ndarray) -> float:
    """How long the pad is along a direction of travel (m)."""
    shape = rm.MODEL.pads[pad].shape
    T = pad_poses(q)[pad]
    d = direction / max(np.linalg.norm(direction), 1e-12)
    if shape.kind == "cylinder":
        radius, length = shape.size
        c = abs(float(T[:3, 2] @ d))
        return c * length + 2 * radius * math.sqrt(max(0.0, 1 - c * c)) + 2 * radius * c
    return float(np.abs(T[:3, :3].T @ d) @ np.asarray(shape.size))


def search_client(
    behaviour: py_trees.behaviour.Behaviour,
    contacts_key: str,
    coverage_key: str | None,
    hypotheses_key: str | None,
) -> py_trees.blackboard.Client:
    """A search's blackboard client: it writes the contacts (and the coverage map, if kept) and
    reads the hypotheses known so far (if any: later looks pass over them)."""
    bb = behaviour.attach_blackboard_client(behaviour.name)
    bb.register_key("contacts", Access.WRITE, remap_to=contacts_key)
    if coverage_key is not None:
        bb.register_key("coverage", Access.WRITE, remap_to=coverage_key)
    if hypotheses_key is not None:
        bb.register_key("hypotheses", Access.READ, remap_to=hypotheses_key)
    return bb


class SweepTable(py_trees.behaviour.Behaviour):
    """Sweep the region and write every contact felt to `contacts_key`.

    Reads: the skin calibration at `calibration_key`.
    Writes: `contacts_key` (list[Contact], appended as they come) and, when given,
    `coverage_key` (the CoverageMap, updated as the passes go). `hop` False: passes from
    both ends, no hops (see the module's docstring).
    SUCCESS when the plan is done; FAILURE on a protective stop.
    """

    def __init__(
        self,
        name: str,
        workcell: Workcell,
        params: SweepParams | None = None,
        contacts_key: str = "/explore/contacts",
        calibration_key: str = "/skin/calibration",
        pads: tuple[int, ...] = tuple(range(11)),
        coverage_key: str | None = None,
        phase: Literal["all", "cane", "tips", "gaps"] = "all",
        hypotheses_key: str | None = None,
        hop: bool = True,
    ) -> None:
        super().__init__(name)
        self.workcell = workcell
        self.hop = hop
        self.params = params or SweepParams()
        self.phase = phase
        self.guard_spec = GuardSpec(pads=pads)
        self.bb = search_client(self, contacts_key, coverage_key, hypotheses_key)
        self.bb.register_key("calibration", Access.READ, remap_to=calibration_key)
        self._coverage_key = coverage_key
        self._hypotheses_key = hypotheses_key
        self._robot: Robot | None = None
        self._steps: Iterator[Step] | None = None
        self._current: Step | None = None
        self._motion_id = -1
        self.motion_kind: str | None = None  # what the robot time goes to (`tasks.time_ledger`)
        self._touched: list[Contact] = []
        self._shape: ArmShape | None = None  # the shape the arm is in (low or hovering)
        self._low = False
        self._label = ""
        self._n_steps = 0
        self.coverage: CoverageMap | None = None
        # The region's nearest point to the base axis, less the widest object's half-width.
        xs, ys = workcell.region_x, workcell.region_y
        inner = math.hypot(min(max(0.0, xs[0]), xs[1]), min(max(0.0, ys[0]), ys[1]))
        self._hover_radius = max(0.3, inner - 0.1)
        self._hover_height = workcell.max_object_height + self.params.hover_clearance_m
        self._reach = object_reach(workcell)  # the arcs swing at the speed a touch there would have
        self._tallest = workcell.max_object_height + TOP_BRUSH_M  # pads below this may meet a top

    def setup(self, **kwargs) -> None:
        self._robot = kwargs["robot"]

    def initialise(self) -> None:
        assert self._robot is not None, "setup(robot=...) first"
        resume = self.phase in ("tips", "gaps")  # the shadows of an earlier cane phase: go on from it
        if not resume or not self.bb.exists("contacts") or self.bb.get("contacts") is None:
            self.bb.contacts = []
        known = (
            self.bb.get("coverage") if self._coverage_key is not None and self.bb.exists("coverage") else None
        )
        self.coverage = known if resume and known is not None else CoverageMap(self.workcell, self.params)
        if self._coverage_key is not None:
            self.bb.coverage = self.coverage
        for h in self._known():  # a localized object's own cells need no more exploring
            self.coverage.explain_footprint(h.position, h.size, h.yaw, 0.01)
        if resume:  # what was unsafe to try then may be safe now that objects are known
            self.coverage.tried = {}
        self._touched = []
        self._shape, self._low, self._n_steps = None, False, 0
        self._steps = self._plan()
        self._start_next()

    # -- the plan --------------------------------------------------------------------------------
    def _plan(self) -> Iterator[Step]:
        p = self.params
        passes = []
        if p.mode == "whole_body" and self.phase not in ("tips", "gaps"):
            passes = [(arc.shape, arc.pan_from, arc.pan_to) for arc in plan_arcs(self.workcell, p)]
        for k, (shape, a, b) in enumerate(passes):
            self._label = f"cane {k}"
            yield from self._pass(shape, a, b, outside_ends=True)
        tips = tip_shapes(p)
        # Nothing found stands on the table any more: the cane itself sweeps the gaps it left,
        # every reach in one pass, and the tips take only what it cannot. Tips first by their
        # rate took one pass per reach: three_objects seed 34's shadows took 4 passes and 44 s,
        # the cane's one pass over them all 21 s.
        canes = [arc.shape for arc in plan_arcs(self.workcell, p)] if self.phase == "gaps" else []
        assert self.coverage is not None
        # A plan whose every stretch is too short or unsafe costs nothing: only the passes swept count.
        swept = 0
        for k in range(PLANS_PER_PASS * p.max_tip_passes if self.phase != "cane" else 0):
            if swept >= p.max_tip_passes or (not self.hop and self._felt()):
                break
            here = heading(float(self._robot_q()[0]))
            by_rate = self.phase == "gaps"
            plan = self.coverage.next_pass(canes, here, by_rate, self._tallest) if canes else None
            plan = plan or self.coverage.next_pass(tips, here, by_rate, self._tallest)
            if plan is None:
                break
            self.coverage.mark_tried(plan)
            self._label = f"{plan.shape.name} (pass {k})"
            keep_off = self._occupied(p.mid_clearance_depth_m)
            clear = (keep_off, p.landing_clearance_m, self._tallest)
            for a, b in self.coverage.safe_intervals(plan.shape, plan.heading_from, plan.heading_to, *clear):
                # A pass costs a landing and a rise: not worth it for a sliver of the shadow.
                if plan.cells_within(a, b, math.radians(1.0)) < p.min_pass_cells:
                    continue
                # Backing away from either end to land must keep the raised pads off what was felt
                # too (clear_table seed 13: backed 30 deg from a safe start, a tip's forearm swept
                # through a can felt a moment before, at 23 cm up, and tipped it over unfelt).
                d = math.copysign(1.0, b - a)
                before_a = self.coverage.room_beyond(plan.shape, a, -d, *clear, BACK_OFF_RAD)
                after_b = self.coverage.room_beyond(plan.shape, b, d, *clear, BACK_OFF_RAD)
                room = (pan_for(before_a), pan_for(after_b))
                yield from self._pass(plan.shape, pan_for(a), pan_for(b), room=room)
                swept += 1
        if self._shape is not None:
            self._label = "done"
            yield from self._rise()

    def _pass(
        self,
        shape: ArmShape,
        a: float,
        b: float,
        outside_ends: bool = False,
        room: tuple[float, float] | None = None,
    ) -> Iterator[Step]:
        """Sweep the stretch from pan a to pan b: hopping past what it meets, or from both ends."""
        if room is None:
            room = (a - math.copysign(BACK_OFF_RAD, b - a), b + math.copysign(BACK_OFF_RAD, b - a))
        if self.hop:
            yield from self._hopping_pass(shape, a, b, outside_ends, room)
        else:
            yield from self._pass_from_both_ends(shape, a, b, outside_ends, room)

    def _pass_from_both_ends(
        self, shape: ArmShape, a: float, b: float, outside_ends: bool, room: tuple[float, float]
    ) -> Iterator[Step]:
        """Sweep from a until a touch, then from b back until a touch: what lies between is left
        to a later look, once the objects met are gone (no hop over them, no slow landing on
        ground no sweep has shown free)."""
        met = a  # from b the sweep goes back as far as the one from a got
        for k, (first, limit) in enumerate(((a, room[0]), (b, room[1]))):
            last = b if k == 0 else met
            direction = math.copysign(1.0, last - first)
            landed = yield from self._land(
                shape, first, -direction, limit, check=not outside_ends, seek_free=FREE_SEEK_RAD
            )
            if landed is None:
                continue
            touch = yield from self._sweep_until_touch(shape, last)
            if touch is None:
                return  # swept through to the other end
            met = touch[0]

    def _hopping_pass(
        self, shape: ArmShape, a: float, b: float, outside_ends: bool, room: tuple[float, float]
    ) -> Iterator[Step]:
        """Sweep the stretch from pan a to pan b, hopping past every object met and feeling its far side.

        A stack of stretches still to sweep: (from, to, whether the arm is already low at from).
        A touch at t leaves (t, to) unswept: the arm lands beyond the object and sweeps back to
        feel its far side, then goes on to `to`; if the back sweep stops on something else
        first, the stretch between is split at its middle and swept both ways. Where no landing
        beyond is free, the arm lands at `to` and sweeps back instead. `outside_ends`: a and b lie
        outside the region (a cane arc), so landing there needs no check against what was felt.
        `room`: how far the arm may back away beyond a and beyond b to land (pans); else 40 deg.
        """
        min_stretch = math.radians(2.0)
        # Start on free ground: back away from the stretch if known objects lie under the start;
        # where they lie under every start before it, from its other end (seed 149's bottle hid
        # in a sliver whose near end lay behind a box).
        for first, last, limit in ((a, b, room[0]), (b, a, room[1])):
            direction = math.copysign(1.0, last - first)
            landed = yield from self._land(
                shape,
                first,
                -direction,
                limit,
                check=not outside_ends,
                # An arc's own ends land where they are (explore_table's measured landings).
                seek_free=0.0 if outside_ends else FREE_SEEK_RAD,
            )
            if landed is not None or outside_ends:
                break
        if landed is None:
            return
        todo: list[tuple[float, float, bool]] = [(landed, last, True)]
        ends = {round(a, 6), round(b, 6)} if outside_ends else set()
        while todo:
            start, end, low = todo.pop()
            d = math.copysign(1.0, end - start)
            if (end - start) * d < min_stretch:
                continue
            if not low:
                start = yield from self._land(shape, start, d, end, check=round(start, 6) not in ends)
                if start is None:
                    continue
            touch = yield from self._sweep_until_touch(shape, end)
            if touch is None:
                continue
            t, hop = touch
            beyond = None
            if (end - hop) * d > 0:
                beyond = yield from self._land(shape, hop, d, end)
            if beyond is None:  # no room beyond the object: feel its far side from the end
                todo.append((end, t, False))
                continue
            back = yield from self._sweep_until_touch(shape, t)
            if back is not None and (back[0] - t) * d > (hop - t) * d:
                # Stopped on something else before the first object's far side: look between.
                middle = 0.5 * (t + back[0])
                todo += [(middle, t, False), (middle, back[0], False)]
            todo.append((float(self._robot_q()[0]), end, True))  # on from here, the arm is low

    def _land(
        self,
        shape: ArmShape,
        pan: float,
        direction: float,
        limit: float,
        check: bool = True,
        seek_free: float = 0.0,
    ) -> Iterator[Step]:
        """Hover over `pan` and lower into the shape, guarded; returns the pan landed at, or None.

        Where the lowering lands on something, the landing moves on in `direction` far enough
        to carry the touching pads past it, up to `limit`. `seek_free`: up to this far on in
        `direction`, a landing on ground the sweeps showed free (quick) is preferred to one
        where an object might stand (slow: a few degrees more sweep cost less than that).
        """
        p = self.params
        assert self.coverage is not None
        step = math.radians(2.0)
        occupied = self._occupied()
        tallest = self._tallest
        if seek_free > 0.0:
            for k in range(int(min(seek_free, abs(limit - pan)) / step) + 1):
                candidate = pan + direction * k * step
                if self.coverage.landing_free(shape, candidate, tallest, LANDING_REACH_M):
                    pan = candidate
                    break
        while (limit - pan) * direction > -1e-9:
            if check and not self.coverage.landing_clear(
                shape, pan, occupied, p.landing_clearance_m, tallest
            ):
                pan += direction * step  # felt objects would be under the arm here: further on
                continue
            if not (yield from self._hover_over(shape, pan)):
                return None
            low = shape.pose(pan)
            here = self._robot_q()
            # Where the sweeps passed freely, or outside the region beyond an object's reach,
            # nothing can stand under the arm: briskly. An arc's end is only 4 deg outside the
            # region: explore seed 101's box, centred in the region's corner, reached under the
            # forearm landing there briskly (a protective stop, 289 N).
            free = self.coverage.landing_free(shape, pan, tallest, LANDING_REACH_M)
            if not free:
                # Gently only from where a pad low enough to meet a top comes over ground the
                # sweeps have not shown free: above that the lowering is as safe as the hover.
                # A tenth or less is not worth the stop between. (Localization's cane-tip
                # landings, beside the objects, had 6-20 % free in seed 7: left as they were.)
                part = self.coverage.free_descent(here, low, tallest, LANDING_REACH_M)
                if part > 0.1:
                    mid = here + part * (low - here)
                    yield f"{self._label}: lower", mid, speed_scale(here, mid, p.free_lower_speed_m_s), True
                    here = self._robot_q()
            if not self._touched:
                speed = p.free_lower_speed_m_s if free else p.lower_speed_m_s
                yield f"{self._label}: lower", low, speed_scale(here, low, speed), True
            self._low = True
            if not self._touched:
                assert self.coverage is not None
                self.coverage.mark_sweep(shape, pan, pan)
                return pan
            felt_now, self._touched = self._touched, []
            occupied = self._occupied()
            pan += direction * max(step, self._hop_angle(felt_now, self._robot_q()))
        return None

    def _hop_angle(self, contacts: list[Contact], q: np.ndarray) -> float:
        """How far the base must turn to carry the touching pads past the objects they felt (rad)."""
        hop = 0.0
        for c in contacts:
            r = max(math.hypot(c.point[0], c.point[1]), 0.2)
            tangent = np.array([-c.point[1], c.point[0], 0.0]) / r
            travel = self.params.object_hop_m + _extent_along(c.pad, q, tangent) + 0.02
            hop = max(hop, travel / r)
        return hop

    def _hover_over(self, shape: ArmShape, pan: float) -> Iterator[Step]:
        """Rise (if low) into the current shape's hover twin, then move over `pan` in the new shape's."""
        p = self.params
        here = self._robot_q()
        if self._shape is None:
            # Planned from where the arm starts, around the room where objects not found yet may
            # stand, the arm goes over in one move. A later look starts above the bin, where the
            # last place left the gripper pointing down (three_objects seed 7's final look: 2.9 s,
            # against 4.0 s up through the arm pointing up and over; straight over, the gripper's
            # flip would swing it through the forearm); the first, at the start pose (seed 8:
            # 2.3 s against 4.3 s).
            path = self._planned_over(here, self._hover_of(shape).pose(pan))
            if path is not None:
                yield f"{self._label}: over", path, p.move_speed_scale, True
                if not self._touched:
                    self._shape = shape
                    return True
                self._touched = []  # a blip, or something taller than told: the usual way from here
                here = self._robot_q()
        if self._shape is None:  # from wherever the arm is, through the arm straight up
            # The base keeps its angle on the way up: turning it while the arm is still low
            # (a probe's last pose beside an object) would swing the arm through what stands there.
            up = np.array([here[0], *STRAIGHT_UP, *here[3:]])
            up[3] = self._hover_of(shape).pose(pan)[3]
            yield "up", up, p.move_speed_scale, False
        elif self._low:
            yield from self._rise()
        target = self._hover_of(shape).pose(pan)
        here = self._robot_q()
        moves = []
        if (
            self._shape is not None
            and self._shape.kind != shape.kind
            and not self._clear_between(here, target)
        ):
            moves.append(("up", np.array([here[0], *STRAIGHT_UP, *target[3:]])))
        moves.append(("over", target))
        self._shape = shape
        for what, goal in moves:
            # Guarded, though above everything the robot expects: a touch up here is a blip or
            # something taller than told. Try again; a second touch in a row gives up the landing.
            for attempt in range(3):
                yield f"{self._label}: {what}", goal, p.move_speed_scale, True
                if not self._touched:
                    break
                self._touched = []
                if attempt == 2:
                    return False
        return True

    def _rise(self) -> Iterator[Step]:
        assert self._shape is not None
        here = self._robot_q()
        # Unguarded: rising only moves away from what the arm rests on or has just backed off from.
        yield (
            f"{self._label}: rise",
            self._hover_of(self._shape).pose(float(here[0])),
            self.params.move_speed_scale,
            False,
        )
        self._low = False

    def _sweep_until_touch(self, shape: ArmShape, pan: float) -> Iterator[Step]:
        """Sweep towards `pan`; on a touch, back off and return (touch pan, hop pan); else None."""
        p = self.params
        assert self.coverage is not None
        start = float(self._robot_q()[0])
        stretches = self.coverage.free_stretches(
            shape, start, pan, self._tallest, LANDING_REACH_M + FREE_MARGIN_M, MIN_FREE_STRETCH_RAD
        )
        for end, free in stretches:
            target = shape.pose(end)
            speed = p.free_speed_m_s if free else p.speed_m_s
            yield (
                f"{self._label}: sweep",
                target,
                speed_scale(self._robot_q(), target, speed, self._reach),
                True,
            )
            if self._touched:
                break
        stop = float(self._robot_q()[0])
        self.coverage.mark_sweep(shape, start, stop)
        if not self._touched:
            return None
        felt, self._touched = self._touched, []
        self.coverage.explain([c.point for c in felt])
        direction = math.copysign(1.0, pan - start)
        q_stop = self._robot_q()
        # Hop past the object: its assumed depth plus the touching pad's own extent along the arc.
        hop = self._hop_angle(felt, q_stop)
        back = max(p.backoff_m / max(math.hypot(c.point[0], c.point[1]), 0.2) for c in felt)
        retreat = shape.pose(stop - direction * back)
        yield (
            f"{self._label}: back off",
            retreat,
            speed_scale(q_stop, retreat, p.speed_m_s, self._reach),
            False,
        )
        return stop, stop + direction * hop

    # -- helpers ---------------------------------------------------------------------------------
    def _hover_of(self, shape: ArmShape) -> ArmShape:
        return _hover(shape, self._hover_height, self._hover_radius)

    def _planned_over(self, start: np.ndarray, goal: np.ndarray) -> np.ndarray | None:
        """A joint path from start to goal around the table, the bin and the room where objects
        not found yet may stand (up to the tallest the size class allows), 1 cm clear; or None."""
        assert self._robot is not None
        wc = self.workcell
        known = known_world(wc)
        known.add_obstacle(
            standing_room(wc.region_x, wc.region_y, wc.max_object_height + 0.01, wc.table_height)
        )
        width = self._robot.sense().gripper_width
        result = plan(known, start, goal, time_budget_s=1.0, seed=0, gripper_width=width)
        return result.path if result.ok else None

    def _clear_between(self, a: np.ndarray, b: np.ndarray) -> bool:
        return all(
            clearance(a + s * (b - a), self._hover_radius)
            >= self._hover_height - self.params.hover_clearance_m
            for s in np.linspace(0.0, 1.0, 9)
        )

    def _known(self) -> list:
        """The localized hypotheses the task handed over (objects known precisely)."""
        if self._hypotheses_key is None or not self.bb.exists("hypotheses"):
            return []
        return [h for h in self.bb.get("hypotheses") or [] if h.localized]

    def _occupied(self, depth: float | None = None) -> np.ndarray:
        """Where objects stand, (k, 3): z is the top above the table, inf where unknown.

        Localized hypotheses give their footprint and height; contacts they do not explain
        (a touch at hover height is a blip or too tall to matter) the body beyond the touch.
        """
        depth = self.params.object_hop_m if depth is None else depth
        known = self._known()
        parts = []
        for h in known:
            c, s = math.cos(h.yaw), math.sin(h.yaw)
            half = np.asarray(h.size) / 2 + 0.01
            grid = np.array([(a, b) for a in np.linspace(-1, 1, 5) for b in np.linspace(-1, 1, 5)]) * half
            xy = grid @ np.array([[c, s], [-s, c]]) + np.asarray(h.position)
            top = h.height if h.height is not None else math.inf
            parts.append(np.column_stack([xy, np.full(len(xy), top)]))
        for contact in self.bb.contacts:
            if contact.source == "transit" or any(_explained_by(h, contact) for h in known):
                continue
            body = contact.occupied(depth)
            parts.append(np.column_stack([body[:, :2], np.full(len(body), math.inf)]))
        return np.concatenate(parts) if parts else np.zeros((0, 3))

    def _felt(self) -> bool:
        """Whether this sweep has felt anything (not counting a blip above everything)."""
        return any(c.source != "transit" for c in self.bb.contacts)

    def _robot_q(self) -> np.ndarray:
        assert self._robot is not None
        return self._robot.commanded_q

    def _start_next(self) -> bool:
        assert self._robot is not None and self._steps is not None
        self._n_steps += 1
        self._current = next(self._steps, None) if self._n_steps <= MAX_STEPS else None
        if self._current is None:
            return False
        what, target, scale, guarded = self._current
        robot = self._robot
        path = target if np.ndim(target) == 2 else np.vstack([robot.commanded_q, target])
        calibration = self.bb.calibration
        guard = make_guard(self.guard_spec, calibration, robot.sense()) if guarded else None
        self._motion_id = robot.execute(timed(path, scale), guard)
        self.feedback_message = what
        self.motion_kind = motion_kind(what)
        return True

    def update(self) -> Status:
        robot = self._robot
        assert robot is not None
        if self._current is None:  # the plan had nothing (more) to do
            self.feedback_message = "nothing to sweep"
            return Status.SUCCESS
        snap = robot.sense()
        waiting = still_moving(snap, self._motion_id)
        if waiting is Status.FAILURE:
            self.feedback_message = f"protective stop: {snap.motion.reason}"
        if waiting is not None:
            return waiting
        if snap.motion.state is MotionState.GUARD_STOP:
            self._record(snap)
        return Status.RUNNING if self._start_next() else Status.SUCCESS

    def _record(self, snap) -> None:
        """Every pad over threshold at the stop becomes a contact."""
        assert self._robot is not None and self._current is not None
        calibration = self.bb.calibration
        pads = calibration.touched(snap.pad_pressure)
        what = self._current[0].split(": ")[-1]
        source = {"lower": "lower", "sweep": "sweep"}.get(what, "transit")
        q_stop = self._robot.commanded_q
        # The direction the pads were moving: towards the step's target from where it started.
        qd = np.atleast_2d(self._current[1])[-1] - q_stop
        base = _base(self._robot)
        contacts = list(self.bb.contacts)
        shape = self._shape.name if self._shape is not None else ""
        for pad in pads if len(pads) else self._pads_from_reason(snap.motion.reason):
            motion = pad_motion(int(pad), q_stop, qd, base)
            contact = estimate_contact(
                int(pad), snap.motion.stop_time or snap.time, q_stop, motion, base, source, shape, qd
            )
            contacts.append(contact)
            self._touched.append(contact)
        self.bb.contacts = contacts

    @staticmethod
    def _pads_from_reason(reason: str) -> list[int]:
        # The pad may have relaxed below threshold by the time the arm is at rest.
        if not reason.startswith("pad "):
            return []
        return [int(part.split(" ")[0]) for part in reason[4:].split(",")]

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID and self._robot is not None:
            self._robot.stop(f"{self.name} cancelled")

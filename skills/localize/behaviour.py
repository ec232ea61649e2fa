"""The Localize Hypotheses behaviour: the robot pins each hypothesis down by touch.

For every hypothesis on the blackboard (a loop over them, each within its own
sim-time budget):

1. **Near side, soft**: the arm takes the cane-tip shape (wrist low, tool up) a
   little nearer the base than the object can be, and extends along the line
   through it until wrist pad 8 (a soft cylinder across the line, 22 cm long)
   meets the object's side nearest the base. A rigid part landing on an object
   stops against the motors' full force (a protective stop, and it would break a
   glass), so what the robot does not know yet it meets with its soft pads.
2. **Top, soft**: the gripper points down over the object with its fingers wide
   open around it (the near side and the size class guarantee it fits between
   them) and comes down, slowly only below the tallest top expected, until its
   soft bottom, pad 10, lands on the top between the fingers: the height, on the
   way to the straddles and without a second cane-tip landing. (`top_by_gripper`
   False: pad 8 is lowered onto the top from the cane tip instead, as before.)
3. **Outline, with the fingertips**: the fingertip pads a little below the top (the
   body clears it), the gripper slides along the closing axis one way and the
   other, guarded by the taxels: each finger's pad meets the near side, a point of
   the outline (where across the pad the taxels felt it). Then the closing axis
   turns (`directions` in all: along the line, across it, then between), re-centring
   after each; at the probing height where the outline felt so far lies well inside
   the circle the fingers sweep, else above the top.
4. **Fit** a circle or a rectangle to the outline points and the near side
   (`skills.probe`): centre, size, yaw; the height from step 2.

A top felt but no outline (the guess stood beside the object, across the line): the
gripper's bottom lands along the line across, where the top may be, and steps 3-4 run there.

A hypothesis whose near side is not found is dropped. Motions are planned with
OMPL around everything known (table, bin, the other hypotheses grown by a
margin), or follow straight lines (`skills.motion.cartesian`), timed by Ruckig;
`update()` only polls the robot's controller.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Iterator

import numpy as np
import py_trees
from py_trees.common import Access, Status

from robots import model as rm
from robots.kinematics import fk, wrist_turned
from robots.robot import Robot
from robots.snapshot import MotionState, Snapshot
from skills.contact import estimate_contact, pad_motion
from skills.grasp_plan import reference_q
from skills.guards import GuardSpec, make_guard
from skills.hypothesis import Hypothesis
from skills.localize.cane_tip import CaneTipProbes
from skills.localize.fingers import FingerProbes
from skills.localize.from_above import FromAbove
from skills.localize.outline import (
    _centre_from,
    _doubt_across,
    _pads_in,
    explained_at,
)
from skills.localize.params import LocalizeParams
from skills.localize.steps import (
    ALL_PADS,
    FINGER_HANG,
    _decimate,
    _Grip,
    _Hold,
    _Move,
    _pad_speed_scales,
    _Result,
    _Step,
    _tool_speed_scales,
)
from skills.motion.cartesian import straight_line
from skills.motion.collision import CollisionModel
from skills.motion.obstacles import bin_obstacles, standing_room, table_obstacle
from skills.motion.planner import PlanResult, plan, plan_to_pose
from skills.motion.poses import down_pose
from skills.motion.timing import JointTrajectory
from skills.move import motion_kind, still_moving
from skills.probe import Support
from skills.probe_guards import with_push, with_taxels
from skills.sweep import timed
from skills.workcell import Workcell

LOOK_ACROSS_M = 0.10  # a top felt under the gripper's bottom: how far across the line it may stand


class LocalizeHypotheses(FingerProbes, CaneTipProbes, FromAbove, py_trees.behaviour.Behaviour):
    """Probe every hypothesis on the blackboard and replace it with what the probes found.

    Reads: `hypotheses_key` (list[Hypothesis]), the skin calibration.
    Writes: `hypotheses_key` (localized ones replaced, unfound ones dropped),
    `touches_key` (every probe touch, for the report and the plot), `rejected_key`
    (the names of hypotheses the robot could not find).
    SUCCESS when every hypothesis had its turn; FAILURE on a protective stop.
    """

    def __init__(
        self,
        name: str,
        workcell: Workcell,
        params: LocalizeParams | None = None,
        hypotheses_key: str = "/explore/hypotheses",
        touches_key: str = "/explore/probe_touches",
        rejected_key: str = "/explore/rejected",
        calibration_key: str = "/skin/calibration",
        coverage_key: str | None = None,
        hand_off: bool = False,
        first_only: bool = False,
        contacts_key: str | None = None,
    ) -> None:
        super().__init__(name)
        self.workcell = workcell
        # True: only the first hypothesis on the list is probed; the others stand for obstacles
        # (clear_table pins one object down just before it grasps it).
        self.first_only = first_only
        # Given: a cane-tip landing stopped by a pad on something becomes a contact there (an
        # object no sweep felt), and a hypothesis not found after a landing was stopped so is
        # left to be clustered again, not rejected (three_objects seed 20: three landings for a can
        # came down on an unfound box's top, and the can was dropped as not there).
        self._contacts_key = contacts_key
        self._landings_stopped = 0
        # True: what comes next takes the arm on from the last straddle (clear_table grasps that
        # object from there): no rise at the end.
        self.hand_off = hand_off
        self._last_one = False
        self.params = params or LocalizeParams()
        self.bb = self.attach_blackboard_client(name)
        self._coverage_key = coverage_key
        if coverage_key is not None:
            self.bb.register_key("coverage", Access.READ, remap_to=coverage_key)
        if contacts_key is not None:
            self.bb.register_key("contacts", Access.WRITE, remap_to=contacts_key)
        self.bb.register_key("hypotheses", Access.WRITE, remap_to=hypotheses_key)
        self.bb.register_key("touches", Access.WRITE, remap_to=touches_key)
        self.bb.register_key("rejected", Access.WRITE, remap_to=rejected_key)
        self.bb.register_key("calibration", Access.READ, remap_to=calibration_key)
        self._robot: Robot | None = None
        self._world: CollisionModel | None = None
        self._probe_world: CollisionModel | None = None
        self._steps: Iterator[_Step] | None = None
        self._step: _Step | None = None
        self._hold_until = 0.0
        self._held: list[np.ndarray] = []
        self._motion_id = -1
        self.motion_kind: str | None = None  # what the robot time goes to (`tasks.time_ledger`)
        self._result: _Result | None = None
        self._finger_on_top: np.ndarray | None = None  # where the last straddle's descent met a top
        self._held_ahead: tuple[float, float] | None = None  # a finger's outer face held back there
        self._nothing_below = False  # the last landing on a top went down to the table untouched
        self._grip_since = 0.0
        self._hypothesis_start = 0.0
        self._taxel_history: deque[np.ndarray] = deque(maxlen=8)
        z0 = workcell.table_height
        self._z_clear = z0 + workcell.max_object_height + 0.03  # everything known stands below this

    def setup(self, **kwargs) -> None:
        self._robot = kwargs["robot"]
        self._world = kwargs.get("world_model")

    def initialise(self) -> None:
        assert self._robot is not None, "setup(robot=...) first"
        if self._world is None:
            self._world = _known_world(self.workcell, self._robot)
        for key in ("touches", "rejected"):
            if not self.bb.exists(key) or self.bb.get(key) is None:
                self.bb.set(key, [])
        wc = self.workcell
        self._probe_world = CollisionModel(
            [table_obstacle(wc.table_center, wc.table_size, wc.table_height)], base_pose=self._world.base_pose
        )
        self._steps = self._plan()
        self._step = None
        self._advance()

    # -- the plan --------------------------------------------------------------------------------
    def _hypotheses(self) -> list[Hypothesis]:
        return list(self.bb.get("hypotheses") or []) if self.bb.exists("hypotheses") else []

    def _plan(self) -> Iterator[_Step]:
        # Nearest the base first: each one probed clears the way to those behind it.
        todo = [h for h in self._hypotheses() if not h.localized]
        todo = todo[:1] if self.first_only else sorted(todo, key=lambda h: math.hypot(*h.position))
        names = [h.name for h in todo]
        deferred: set[str] = set()
        p = self.params
        while names:
            name = names.pop(0)
            current = next((h for h in self._hypotheses() if h.name == name), None)
            if current is None:
                continue
            if self._duplicate(current.position, p.duplicate_m):
                # what felt it was the object now localized around it: nothing more to probe
                self.bb.hypotheses = [h for h in self._hypotheses() if h.name != name]
                continue
            lines = self._lines(current)
            if names and name not in deferred and (not lines or lines[0][0] > p.crowding_tolerance_m):
                # others not localized yet crowd every approach: after them, they are known
                deferred.add(name)
                names.append(name)
                continue
            assert self._robot is not None
            self._hypothesis_start = self._robot.time
            self._sync_obstacles()
            self._last_one = not names
            self._landings_stopped = 0
            found = yield from self._localize(current)
            hypotheses = [h for h in self._hypotheses() if h.name != name]
            if found is None and self._blocked():
                hypotheses.append(current)  # something unfound stood in the way: cluster it again
            elif found is None:
                self.bb.rejected = [*self.bb.rejected, current.name]
            elif found.localized and self._duplicate(found.position, 0.0):
                pass  # the probes met an object localized already (in front of this one): not this one
            else:
                hypotheses.append(found)
            hypotheses.sort(key=lambda h: h.name)
            self.bb.hypotheses = hypotheses
            self._sync_obstacles()
        if not self.hand_off:
            yield from self._rise_clear()

    def _blocked(self) -> bool:
        """Whether a cane-tip landing for the hypothesis just tried came down on something
        (recorded as a contact): what stood in the way may be why it was not found."""
        return self._contacts_key is not None and self._landings_stopped > 0

    def _note_landing_stop(self, q_from: np.ndarray) -> None:
        """A cane-tip landing stopped by pads on something: each pad's touch becomes a contact."""
        assert self._robot is not None and self._result is not None
        touched = _pads_in(self._result.reason)
        if self._contacts_key is None or not touched:
            return
        self._landings_stopped += 1
        q_stop = self._robot_q()
        qd = q_stop - np.asarray(q_from, dtype=float)
        base = self._base()
        contacts = list(self.bb.get("contacts") or []) if self.bb.exists("contacts") else []
        for pad in touched:
            motion = pad_motion(pad, q_stop, qd, base)
            contacts.append(
                estimate_contact(pad, self._result.snap.time, q_stop, motion, base, "lower", "tip", qd)
            )
        self.bb.contacts = contacts

    def _duplicate(self, position: tuple[float, float], margin: float) -> bool:
        """Whether a position lies within the outline of an object localized already."""
        return explained_at(position, self._hypotheses(), margin)

    def _over_budget(self) -> bool:
        assert self._robot is not None
        return self._robot.time - self._hypothesis_start > self.params.budget_s

    def _localize(self, h: Hypothesis) -> Iterator[_Step]:
        """Probe one hypothesis; returns the refined hypothesis, or None if nothing was found."""
        p = self.params
        if p.approach == "from_above":
            return (yield from self._from_above(h))
        near = yield from self._near_side(h)
        if near == "blocked":  # the arm cannot come low along any line: the gripper, from above
            return (yield from self._from_above(h))
        if near is None:
            yield from self._rise_clear()
            return None
        u, s_in, pan = near
        supports = [Support((float(u[0]), float(u[1])), s_in)]
        v = np.array([-u[1], u[0]])
        guess = (s_in + self._mid_half()) * u + float(np.dot(h.position, v)) * v
        # Its sides across the line (`side_probes`, none by default), with wrist pad 9 (else 7)
        # turning the base gently: only where the sweep left the centre in doubt across the line
        # (the fingers' first straddle must have the object between its pads); else the fingers
        # find the sides themselves. Pad 7's comes only if pad 9's found none.
        turns = (1.0, -1.0) if _doubt_across(h, v) > p.side_probe_doubt_m else ()
        sides = 0
        for turn in turns:
            if sides >= p.side_probes:
                break
            side = yield from self._side(u, s_in, guess, turn)
            if side is not None:
                supports.append(side)
                sides += 1
                guess = _centre_from(supports, guess, self._mid_half())
        across = float(guess @ v)
        centre = (s_in + p.max_half_width) * u + across * v
        yaw0 = math.atan2(u[1], u[0])
        if p.top_by_gripper:  # the gripper's soft bottom finds the top on its way down to the straddle
            found = yield from self._fingers(h, centre, supports, None, yaw0, find_top=True)
            if found is not None:
                # Its top reaches under the bottom's edge, up to 7 cm across the line (the
                # bottom is 7.5 cm wide, its soft shell 1.5 cm more, a rim 2 cm beyond).
                span = (centre - LOOK_ACROSS_M * v, centre + LOOK_ACROSS_M * v)
                return (yield from self._outline_along(h, found, span, centre, supports, yaw0))
            # Nothing under its 10 cm: pad 8, 22 cm long across the line, looks wider.
        empty = p.top_by_gripper and self._nothing_below
        pad_top = yield from self._top(h, u, s_in, pan)
        if pad_top is None:  # nothing under the pad: too low to feel from above, or not there
            return h.with_(
                position=(float(centre[0]), float(centre[1])), localized=True, confidence=0.3, probes=1
            )
        top, *ends = pad_top
        # The top lies somewhere under pad 8, 22 cm long across the line.
        near = (s_in + self._mid_half()) * u
        span = (near + (ends[0] @ v) * v, near + (ends[1] @ v) * v)
        if empty:
            # The open gripper went down to the table at the centre and met nothing: no object
            # stands between its fingers there, and straddles there cannot feel one (seed 18:
            # three, 30 s, and the budget ran out before the top). The bottom lands along the
            # span first, where pad 8 felt the top; the straddles follow where it landed.
            along = yield from self._top_along(h, span, top, centre)
            if along is not None:
                at, top = along
                return (yield from self._fingers(h, at, supports, top, yaw0, follow_finger=False))
            # No landing met it either: the straddles at the centre, and their guess, as before.
            return (yield from self._fingers(h, centre, supports, top, yaw0))
        found = yield from self._fingers(h, centre, supports, top, yaw0)
        return (yield from self._outline_along(h, found, span, centre, supports, yaw0))

    def _outline_along(
        self,
        h: Hypothesis,
        found: Hypothesis,
        span: tuple[np.ndarray, np.ndarray],
        tried: np.ndarray,
        supports: list[Support],
        yaw0: float,
    ) -> Iterator[_Step]:
        """Where a top was felt somewhere along span but the fingers, straddling at `tried`,
        found no outline: the gripper's bottom lands along the span until it meets the top,
        and the fingers straddle there. Seeds 214 and 220 of explore_four: the guess stood 9
        and 12 cm across the line, from a contact anywhere along a lowered cane's pad, and
        the object ended a false positive and a miss. Where a top was landed on, the result
        stands there, an outline found or not."""
        if found.explains or found.height is None or self._over_budget():
            return found
        top = self.workcell.table_height + found.height
        along = yield from self._top_along(h, span, top, tried)
        if along is None:
            return found
        at, top = along
        return (yield from self._fingers(h, at, supports, top, yaw0, follow_finger=False))

    def _move_above(self, xy: np.ndarray, yaw: float) -> Iterator[_Step]:
        """A planned move to point down above xy (fingers above everything known); False if no path."""
        assert self._robot is not None and self._world is not None
        yield from self._rise_clear()
        pose = down_pose((xy[0], xy[1], self._z_clear + FINGER_HANG + 0.02), yaw)
        snap = self._robot.sense()

        def to_pose() -> PlanResult:
            return plan_to_pose(
                self._world,
                self._robot_q(),
                pose,
                # Handing off to a grasp: the straddles in the grasp planner's posture (elbow up),
                # the one its lift and carry go on from (from the cane tip's nearest, seed 11's
                # lift met the elbow's stretch 28 cm up, and a carry swung a can over).
                reference=reference_q((float(xy[0]), float(xy[1]))) if self.hand_off else None,
                time_budget_s=1.0,
                seed=0,
                gripper_width=snap.gripper_width,
            )

        if not (yield from self._planned_move(to_pose, "over", "cannot reach above the hypothesis")):
            return False
        yield from self._line_to(pose[:3, 3], self.params.return_speed_m_s, "settle")
        return True

    def _joints_to(self, q: np.ndarray, what: str) -> Iterator[_Step]:
        """A planned joint move around everything known, from above it all; False if there is no path."""
        assert self._robot is not None and self._world is not None
        start = self._robot_q()
        if np.max(np.abs(start - q)) < 1e-3:
            return True
        yield from self._rise_clear()
        snap = self._robot.sense()

        def to_q() -> PlanResult:
            return plan(
                self._world, self._robot_q(), q, time_budget_s=1.0, seed=0, gripper_width=snap.gripper_width
            )

        return (yield from self._planned_move(to_q, what, "no path"))

    def _planned_move(self, planned: Callable[[], PlanResult], what: str, failure: str) -> Iterator[_Step]:
        """Plan (out of a hypothesis' margin first if the start is in it) and follow the path
        above everything expected, guarded; whether the arm got there.

        Up there a touch is most often a pad's blip: planned again from where it stopped, once
        (three_objects seed 52 at 4c268e7: pad 7 at +2.5 Pa stopped the move above a can, which
        was then grasped from above on its near side alone, a finger pad reading 322 N on it,
        and dropped on the carry). A second touch ends the move."""
        for _ in range(2):
            result = self._transit(planned)
            if not result.ok and (yield from self._escape(result.reason)):
                result = self._transit(planned)
            if not result.ok or result.path is None:
                self.feedback_message = f"{failure}: {result.reason}"
                return False
            guard = GuardSpec(ALL_PADS, wrench_force_n=3 * self.params.wrench_force_n)
            yield _Move(what, result.path, self.params.approach_speed_m_s, guard, tool=False, paced=True)
            if self._arrived():
                return True
        return False

    def _arrived(self) -> bool:
        """Whether the planned move just made got where it was going. A touch on the way (a
        pad's blip, or something not known) stops it short, and what was to follow would start
        from there: seed 53's cane tip, stopped by a blip of pad 10 70 cm short, was lowered
        from there across the table onto a box and rose off it unguarded, tipping it."""
        result = self._result
        if result is not None and result.touched:
            self.feedback_message = f"stopped on the way: {result.reason}"
            return False
        return True

    def _transit(self, planned: Callable[[], PlanResult]) -> PlanResult:
        """A planned move between poses above everything, kept above the table's standing room
        where it can be: an object not found yet may stand anywhere there, and a link moving
        at the planned speed meets it before a pad's touch can stop the arm (seed 15: the
        wrist hit an unfound box at 605 N). Else as the known world allows."""
        assert self._world is not None
        w = self.workcell
        room = standing_room(w.region_x, w.region_y, w.max_object_height + 0.01, w.table_height)
        self._world.add_obstacle(room)
        try:
            result = planned()
        finally:
            self._world.remove_obstacle(room.name)
        return result if result.ok else planned()

    def _escape(self, reason: str | None) -> Iterator[_Step]:
        """Where the planner finds the arm's start inside a hypothesis' margin (a probe left it
        close by): straight up out of it, the tool kept as it is; whether it moved."""
        if not reason or "start in collision" not in reason:
            return False
        assert self._robot is not None
        tcp = self._tcp(self._robot.sense())
        up = tcp[:3, 3] + np.array([0.0, 0.0, 0.15])
        yield from self._line_to(up, self.params.rise_speed_m_s, "escape", GuardSpec(ALL_PADS), check=False)
        return bool(self._result is not None and not self._result.reason.startswith("no line"))

    def _rise(self, z_tcp: float) -> Iterator[_Step]:
        assert self._robot is not None
        tcp = self._tcp(self._robot.sense())
        if tcp[2, 2] > -0.9:  # not pointing down: a cane-tip pose rises into its hover twin
            yield from self._tip_rise(float(self._robot_q()[0]))
            return
        if z_tcp > tcp[2, 3] + 1e-3:
            yield from self._line_to(
                np.array([tcp[0, 3], tcp[1, 3], z_tcp]), self.params.rise_speed_m_s, "rise"
            )

    def _rise_clear(self) -> Iterator[_Step]:
        yield from self._rise(self._z_clear + FINGER_HANG)

    def _turn_to(self, pose: np.ndarray, taxel_n: float | None = None) -> Iterator[_Step]:
        """Move the tool to a pose: pointing down over the same spot, a wrist-3 turn; else a line.

        `taxel_n`: the finger pads guard it too (turning around an object)."""
        assert self._robot is not None and self._probe_world is not None
        snap = self._robot.sense()
        here = self._tcp(snap)
        q = self._robot_q()
        if here[2, 2] < -0.99 and np.linalg.norm(here[:3, 3] - pose[:3, 3]) < 0.03:
            if np.linalg.norm(here[:3, 3] - pose[:3, 3]) > 1e-3:
                yield from self._line_to(pose[:3, 3], self.params.rise_speed_m_s, "across", taxel_n=taxel_n)
                if taxel_n is not None and self._result is not None and self._result.touched:
                    return
                q = self._robot_q()
            yaw = math.atan2(pose[1, 1], pose[0, 1])
            goal = wrist_turned(q, yaw, math.atan2(here[1, 1], here[0, 1]), self._base())
            if goal is not None:
                guard = GuardSpec(ALL_PADS, wrench_force_n=15.0)
                path = np.array([q, goal])
                yield _Move("turn", path, self.params.rise_speed_m_s, guard, tool=False, taxel_n=taxel_n)
                return
        line = straight_line(
            self._probe_world, self._robot_q(), pose, keep_orientation=False, gripper_width=snap.gripper_width
        )
        if len(line.path) >= 2:
            # Few waypoints, as for any tool line: through every IK step the timing stopped and
            # went (seed 10: a quarter turn of the wrist in 6.1 s instead of about 1).
            path = _decimate(line.path, self._base())
            yield _Move("turn", path, self.params.return_speed_m_s, GuardSpec(ALL_PADS, wrench_force_n=15.0))

    def _line_to(
        self,
        xyz: np.ndarray,
        speed: float,
        what: str,
        guard: GuardSpec | None = None,
        check: bool = True,
        taxel_n: float | None = None,
        against: bool = False,
    ) -> Iterator[_Step]:
        """A straight tool line to xyz, orientation kept; `against`: stopped when the wrist feels
        the tool held back along the line (`skills.probe_guards.with_push`)."""
        assert self._robot is not None and self._probe_world is not None and self._world is not None
        snap = self._robot.sense()
        target = self._tcp(snap)
        target[:3, 3] = xyz
        world = self._world if check else self._probe_world
        line = straight_line(world, self._robot_q(), target, gripper_width=snap.gripper_width)
        if not line.ok and check:
            line = straight_line(self._probe_world, self._robot_q(), target, gripper_width=snap.gripper_width)
        if len(line.path) < 2:
            self._result = _Result(False, f"no line: {line.reason}", snap, speed)
            return
        guard = guard if guard is not None else GuardSpec(ALL_PADS, wrench_force_n=15.0)
        way = None
        if against:
            way = np.asarray(xyz, dtype=float) - self._tcp(snap)[:3, 3]
            way = way / max(float(np.linalg.norm(way)), 1e-9)
        yield _Move(what, _decimate(line.path, self._base()), speed, guard, taxel_n=taxel_n, against=way)

    def _sync_obstacles(self, exclude: str | None = None) -> None:
        """Every hypothesis (but `exclude`, being touched) as a box the planner keeps clear of."""
        assert self._world is not None
        for o in self._world.obstacles:
            if o.name.startswith("hypothesis "):
                self._world.remove_obstacle(o.name)
        z0 = self.workcell.table_height
        for h in self._hypotheses():
            if h.name == exclude:
                continue
            box = h.obstacle(self.params.hypothesis_margin_m, self.workcell.max_object_height, z0)
            self._world.add_obstacle(box.__class__(f"hypothesis {h.name}", box.center, box.size, box.yaw))

    def _base(self) -> np.ndarray:
        assert self._world is not None
        return self._world.base_pose

    def _tcp(self, snap: Snapshot) -> np.ndarray:
        return fk(snap.q, rm.TOOL_OFFSET, self._base())

    def _robot_q(self) -> np.ndarray:
        assert self._robot is not None
        return self._robot.commanded_q

    def _stop_time(self) -> float:
        assert self._robot is not None
        return self._robot.config.stop_time_s

    # -- the tick --------------------------------------------------------------------------------
    def _advance(self) -> bool:
        """Start the next step; False when the plan is done."""
        assert self._robot is not None and self._steps is not None
        self._step = next(self._steps, None)
        if self._step is None:
            return False
        robot = self._robot
        self.feedback_message = self._step.what
        self.motion_kind = motion_kind(self._step.what)
        if isinstance(self._step, _Hold):
            self._hold_until = robot.time + self._step.seconds
            self._held = []
            return True
        if isinstance(self._step, _Grip):
            robot.set_gripper(self._step.width)
            self._grip_since = robot.time
            return True
        step = self._step
        path = np.vstack([robot.commanded_q, step.path[1:]]) if len(step.path) > 1 else step.path
        if step.tool:
            scale = _tool_speed_scales(path, step.speed_m_s, self._base())
        else:
            scale = _pad_speed_scales(path, step.speed_m_s)
        trajectory: JointTrajectory = timed(path, scale if step.paced else float(scale.min()))
        calibration = self.bb.get("calibration") if self.bb.exists("calibration") else None
        start = robot.sense()
        guard = make_guard(step.guard, calibration, start) if step.guard else None
        if step.taxel_n is not None:
            guard = with_taxels(guard, self._rest_taxels(start), step.taxel_n)
        if step.against is not None:
            tcp = self._tcp(start)
            guard = with_push(guard, tcp[:3, :3].T @ step.against)
        self._motion_id = robot.execute(trajectory, guard)
        return True

    def _rest_taxels(self, snap: Snapshot | None = None) -> np.ndarray:
        """The finger pads' untouched reading a probe compares with: the mean of the last few
        readings while not probing, else the current one."""
        if len(self._taxel_history) >= 4:
            return np.mean(self._taxel_history, axis=0)
        assert self._robot is not None
        return (snap or self._robot.sense()).taxels

    def update(self) -> Status:
        robot = self._robot
        assert robot is not None
        snap = robot.sense()
        probing = isinstance(self._step, _Move) and self._step.taxel_n is not None
        if not probing and (
            not self._taxel_history
            or (  # each taxel frame is a new read-only array: the same one is the same reading
                snap.taxels is not self._taxel_history[-1]
                and not np.array_equal(snap.taxels, self._taxel_history[-1])
            )
        ):
            self._taxel_history.append(
                snap.taxels
            )  # untouched readings: the rest the next probe compares with
        if self._step is None:
            return Status.SUCCESS
        if isinstance(self._step, _Hold):
            self._held.append(snap.wrench)
            if robot.time < self._hold_until - 1e-9:
                return Status.RUNNING
            self._result = _Result(False, "", snap, 0.0)
        elif isinstance(self._step, _Grip):
            settled = (
                abs(snap.gripper_width - self._step.width) < 0.003 or robot.time - self._grip_since > 2.0
            )
            if not settled:
                return Status.RUNNING
            self._result = _Result(False, "", snap, 0.0)
        else:
            waiting = still_moving(snap, self._motion_id)
            if waiting is Status.FAILURE:
                self.feedback_message = f"protective stop: {snap.motion.reason}"
            if waiting is not None:
                return waiting
            motion = snap.motion
            touched = motion.state is MotionState.GUARD_STOP
            self._result = _Result(touched, motion.reason, snap, self._step.speed_m_s)
        return Status.RUNNING if self._advance() else Status.SUCCESS

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID and self._robot is not None:
            self._robot.stop(f"{self.name} cancelled")


def _known_world(workcell: Workcell, robot: Robot) -> CollisionModel:
    z0 = workcell.table_height
    base = np.eye(4)
    base[:3, 3] = robot.base_position
    return CollisionModel(
        [
            table_obstacle(workcell.table_center, workcell.table_size, z0),
            *bin_obstacles(workcell.bin_position, workcell.bin_size, workcell.bin_wall, z0),
        ],
        clearance=0.01,
        base_pose=base,
    )

"""Grasp skills: plan from an estimate, approach, descend, close (blind or haptic), lift and check.

Two variants that trials compare (seed 002):

- *blind*: go to the estimated pose, close at the configured force, lift. It
  succeeds or fails on the localization alone; an estimate off by a few cm makes
  the first finger to touch push the object (and tall light ones topple), and the
  RG6's least force (25 N) breaks a fragile glass.
- *haptic*: the finger taxels drive it. A touch is two taxel frames above the
  threshold (one noisy frame is not). The descent is quick where nothing can be
  met and slow where the fingertips cross the felt top; whatever stops it, the arm
  comes off the contact at once, then: a pad's inner face touching means the
  object stands off-centre towards that finger (shift by the gap); a fingertip
  landing on the top (the pad's end, or the wrist alone for the finger's outer
  part) means it stands under that finger (shift by half the opening, open wider,
  and across by where the rim pressed the pad's columns). The fingers close by a
  slowly ramped width so a touch never turns into a push; when one finger touches
  first the tool moves towards it (never back the other way), and closing goes
  on; once both touch, the width is regulated until the grasp state reads *safe*
  ten periods in a row (`skills.grasp_state`); a grip pressing the pads off their
  centre line is re-made over the object's axis, a top guessed from the size class
  is corrected by the highest pressed row. A short lift then checks the weight on
  the wrist and that the contact centroid does not drift, re-grips harder when it
  slips, and sets the object down and fails otherwise. A retry lets go of the last
  grip first (set down, fingers open), and a top met above the object while
  lowering to the pre-grasp moves the estimate there for the next attempt.

Blackboard (keys are constructor arguments): the target `ObjectEstimate`, the
other hypotheses, the `GraspPlan`, the `Grip` (what the closing left for the
lift, verification and release) and a `GraspLog` (attempts and grasps held).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import py_trees
from py_trees.common import Access, Status

from robots import model as rm
from robots.kinematics import ik, tool_pose, tool_y_yaw
from robots.snapshot import Snapshot
from skills.grasp_motion import RobotProcedure, StepFailedError, Steps, timed_line
from skills.grasp_plan import (
    FINGER_THICKNESS,
    MAX_OPENING,
    PAD_HALF_LENGTH,
    TIPS_BELOW_TCP,
    GraspParams,
    GraspPlan,
    GraspPlanError,
    ObjectEstimate,
    arm_around,
    as_estimate,
    collision_model,
    down_pose,
    plan_grasp,
)
from skills.grasp_state import (
    GraspState,
    GripRegulator,
    StateRule,
    TouchDetector,
    contact_centroid,
    finger_forces,
    lateral_offset,
)
from skills.guards import GuardSpec
from skills.motion.cartesian import straight_line
from skills.motion.collision import CollisionModel
from skills.motion.planner import plan as plan_joints
from skills.workcell import Workcell

GRIP_FORCE_FLOOR = rm.GRIP_FORCE_RANGE[0]
SLOW_ZONE_M = 0.025  # the last part of a haptic descent, where the gripper body may meet a top
# The body and fingers are rigid: at this speed a top met stops the arm before 150 N.
SLOW_DESCENT_M_S = 0.008
TIP_SLOW_ABOVE_M = 0.008  # the slow crossing of the felt top by the fingertips starts this high
TIP_SLOW_BELOW_M = 0.004  # and ends this far below it (a felt top is known to 1-2 mm)
FAST_LEAD_M = 0.004  # the haptic close's lead over the fingers where the object is not expected yet
FAST_STOP_M = 0.008  # ... and, further out, where the fingers close at top speed to (wider than that)
FAST_CLOSE_M_S = 0.16  # the RG6's top closing speed (width)
CLOSE_STALL_S = 2.0  # fingers closing no further for this long, without both pads touching, stalled
# The fingers close slowly (their lead small) only from this much wider than the estimated width.
CLOSE_SLOW_ABOVE_M = 0.008
RELIEF_M = 0.004
LATERAL_TOLERANCE_M = 0.006  # a grip this far off the pads' centre line across them is re-made
LATERAL_EDGE_EXTRA_M = 0.006  # beyond the offset read at a pad's edge (the object may stand further)
MAX_LATERAL = 2  # off a contact that stopped a descent, at once
LOPSIDED_N = 3.0  # one pad pressing this much harder than the other, both touching, is lopsided
BALANCE_STEP_M = 0.0003  # the tool's step towards the harder pad (about 8 N of difference per mm)
MAX_BALANCES = 6
HEIGHT_STEP_M = 0.04  # lowering step when looking for an object whose top was never felt
REGRIP_LIFT_M = 0.015  # after a re-grip, lift this much more to see whether it holds
CARRY_GRIP_PER_WEIGHT = 2.0  # the weaker finger's force floor for the carry, per newton of weight
WRIST_TOUCH_N = 6.0  # a wrist force change this large is a touch (the F/T noise is 1 N per sample)
SAME_POSTURE_RAD = 0.1  # joints this near the planned grasp's (wrist 3 aside): the same posture
TURN_TOLERANCE_RAD = math.radians(3.0)  # around an object, grasp without turning if this near
PAD_GUARD = GuardSpec()  # every AIRSKIN pad: free-space moves stop on any touch


@dataclass
class GraspLog:
    """What the grasp skills did in an episode: attempts, grasps held, and events."""

    attempts: int = 0
    held: int = 0
    events: list[dict[str, Any]] = field(default_factory=list)
    # (hypotheses key, name) of each object released into the bin: no obstacle on the table any more.
    binned: set[tuple[str, str]] = field(default_factory=set)

    def note(self, time: float, what: str, **details: Any) -> None:
        self.events.append({"time_s": round(time, 3), "event": what, **details})


@dataclass
class Grip:
    """What closing the fingers left behind: the commanded width and the touch at the grasp."""

    width_cmd: float
    rest: np.ndarray
    haptic: bool
    settled_force_n: float = 0.0
    centroid: float | None = None
    weight_n: float = 0.0
    state: str = ""
    regulator: GripRegulator | None = None
    holding: bool = True
    grasp_tcp: tuple[float, float, float] | None = None
    """Where the TCP closed on the object (m, world)."""
    lifted_m: float = 0.0
    """How far the object has been lifted from where it stood (the lift check's)."""

    def still_held(self, snap: Snapshot, touch_n: float) -> bool:
        """Haptic: a finger pad feels the object; blind: the fingers have not closed on nothing."""
        if self.haptic:
            return float(finger_forces(snap.taxels, self.rest).max()) >= touch_n
        return snap.gripper_width >= 0.004


def mean_force(samples: list[np.ndarray]) -> np.ndarray:
    """Mean of wrist force readings: the F/T noise averaged out."""
    return np.mean(np.array(samples), axis=0) if samples else np.zeros(3)


def vertical_load(samples: list[np.ndarray]) -> float:
    """The load along the tool axis (vertical when the tool points down), averaged, unsigned (N).

    Only the axial component: the two fingers' squeeze cancels across the closing axis,
    but an off-centre grasp leaves a sideways remainder that is not weight.
    """
    return abs(float(mean_force(samples)[2]))


class _GraspBehaviour(RobotProcedure):
    """Shared blackboard wiring of the grasp behaviours."""

    def __init__(
        self,
        name: str,
        workcell: Workcell,
        params: GraspParams,
        target_key: str = "/grasp/target",
        hypotheses_key: str = "/grasp/hypotheses",
        plan_key: str = "/grasp/plan",
        grip_key: str = "/grasp/grip",
        log_key: str = "/grasp/log",
        calibration_key: str = "/skin/calibration",
    ) -> None:
        super().__init__(name, calibration_key)
        self.workcell = workcell
        self.params = params
        self.bb.register_key("target", Access.WRITE, remap_to=target_key)
        self.bb.register_key("hypotheses", Access.READ, remap_to=hypotheses_key)
        self.hypotheses_key = hypotheses_key
        self.bb.register_key("plan", Access.WRITE, remap_to=plan_key)
        self.bb.register_key("grip", Access.WRITE, remap_to=grip_key)
        self.bb.register_key("log", Access.WRITE, remap_to=log_key)
        self.rest_grid = np.zeros((2, 1, 1))  # the pads at rest, set by rest_forces()

    def servo(self) -> None:
        """While a haptic grip is held, keep its force in the safe band (every control period)."""
        if not self.bb.exists("grip"):
            return
        grip = self.bb.grip
        if grip is None or grip.regulator is None or not grip.holding or self.robot is None:
            return
        _, width = grip.regulator.update(self.snap)
        grip.width_cmd = width
        self.robot.set_gripper(width, GRIP_FORCE_FLOOR, 0.1)

    @property
    def log(self) -> GraspLog:
        if not self.bb.exists("log"):
            self.bb.log = GraspLog()
        return self.bb.log

    def others(self) -> list[ObjectEstimate]:
        """The hypotheses still standing on the table (those put in the bin are no obstacles)."""
        hypotheses = self.bb.get("hypotheses") if self.bb.exists("hypotheses") else []
        estimates = [as_estimate(h, f"h{i}") for i, h in enumerate(hypotheses or [])]
        return [e for e in estimates if (self.hypotheses_key, e.name) not in self.log.binned]

    def tool(self) -> np.ndarray:
        """The tool pose the arm is commanded to (4x4, world)."""
        assert self.robot is not None
        return tool_pose(self.robot.commanded_q, self.base())

    def base(self) -> np.ndarray:
        base = np.eye(4)
        base[2, 3] = self.workcell.table_height
        return base

    def tcp(self) -> np.ndarray:
        """Where the TCP is commanded to be (m, world)."""
        return self.tool()[:3, 3]

    def around(self, target: ObjectEstimate) -> bool:
        """Whether the open fingers stand around the target at its grasp height already (the
        last straddle of its localization left them there)."""
        assert self.robot is not None
        q, width = self.robot.commanded_q, self.snap.gripper_width
        return arm_around(q, width, target, self.params, self.workcell.table_height)

    def z_safe(self) -> float:
        """A TCP height whose fingertips pass above every object the size class allows."""
        return self.workcell.table_height + self.workcell.max_object_height + TIPS_BELOW_TCP + 0.03

    def sky_model(self) -> CollisionModel:
        """No obstacles: for straight moves up, where nothing stands above the workcell."""
        return CollisionModel([], base_z=self.workcell.table_height)

    def local_model(self, exclude: str):
        return collision_model(self.workcell, self.others(), self.params.hypothesis_margin_m, exclude=exclude)

    def rest_forces(self, samples: int = 3) -> Steps:
        """The finger pads' reading before a touch (their noise floor), over a few taxel updates.

        The mean grid is kept as ``rest_grid`` for readings across the pads.
        """
        grids = []
        for _ in range(samples):
            grids.append(np.asarray(self.snap.taxels, dtype=float))
            yield
        self.rest_grid = np.mean(grids, axis=0)
        return finger_forces(self.rest_grid)

    def let_go_of_last_grip(self) -> Steps:
        """A grip a failed attempt left closed: stop its force loop, set the object down, open.

        Without this the regulator of the last grip would go on closing the fingers through
        the next approach and descent (it finds no contact there and keeps narrowing), and
        an object still lifted in the fingers would be dropped from the lift height.
        """
        assert self.robot is not None
        grip: Grip | None = self.bb.get("grip") if self.bb.exists("grip") else None
        if grip is None or not grip.holding:
            return
        grip.holding = False
        lifted = grip.grasp_tcp is not None and grip.lifted_m > 0.0 and self.tcp()[2] > grip.grasp_tcp[2]
        # Nothing left in the fingers (dropped on the way): nothing to set down, and lowering
        # the bare fingers onto whatever lies below is a rigid landing (fragile seed 24: 484 N
        # on a box that had fallen into the bin).
        if lifted and grip.still_held(self.snap, self.params.touch_n):
            yield from self._set_down(grip)
        yield from self.gripper(self.snap.gripper_width + 0.02, GRIP_FORCE_FLOOR, 0.16)
        grip.lifted_m = 0.0

    def _set_down(self, grip: Grip) -> Steps:
        """Lower what the grip holds until its bottom meets the table (or a touch stops it).

        Above where it stood (a lift check, a carry that could not start) the way down is the
        way it came up: briskly to just above the lift height, then gently. Elsewhere (a carry
        stopped on the way) something may stand below: the whole way down is wrist-guarded,
        and with no free straight way down it is let go of where it is.
        """
        assert grip.grasp_tcp is not None
        here = self.tcp()
        drop = float(here[2] - grip.grasp_tcp[2])
        near = math.dist(here[:2], grip.grasp_tcp[:2]) < 0.015
        model = self.local_model(exclude=as_estimate(self.bb.target).name)
        width = self.snap.gripper_width + 0.01
        try:
            brisk = drop - grip.lifted_m - 0.01
            if brisk > 0.005:
                guard = None if near else _wrist_guard(self.snap.wrench[:3].copy())
                motion = yield from self.move_line(
                    model, np.array([0.0, 0.0, -brisk]), 0.15, guard, width, "set down"
                )
                if motion.reason:
                    self.log.note(self.snap.time, "set down on something", reason=motion.reason)
                    return
                drop = float(self.tcp()[2] - grip.grasp_tcp[2])
            wrist_rest = self.snap.wrench[:3].copy()
            down = np.array([0.0, 0.0, -(drop - 0.003)])
            yield from self.move_line(model, down, 0.04, _wrist_guard(wrist_rest), width, "set down")
        except StepFailedError as exc:
            self.log.note(self.snap.time, "no free way down to set it down", reason=str(exc))
            return
        self.log.note(self.snap.time, "set down what the last grip held")


class PlanGrasp(_GraspBehaviour):
    """Plan a top-down grasp of the target: closing direction, opening, pre-grasp, free descent.

    Reads: target, hypotheses. Writes: plan. FAILURE when no grasp is reachable and free.
    """

    def steps(self) -> Steps:
        assert self.robot is not None
        target = as_estimate(self.bb.target)
        # Around it already: the closing direction nearest the one the fingers have.
        here = tool_y_yaw(self.robot.commanded_q, self.base()) if self.around(target) else None
        try:
            grasp = plan_grasp(
                target,
                self.others(),
                self.workcell,
                self.params,
                wrist_yaw=here,
                q_now=self.robot.commanded_q,
            )
        except GraspPlanError as exc:
            raise StepFailedError(str(exc)) from None
        self.bb.plan = grasp
        self.feedback_message = (
            f"close along {math.degrees(grasp.closing_yaw):.0f} deg, open {grasp.opening * 100:.1f} cm, "
            f"TCP at z {grasp.grasp_z:.3f} m{'' if here is None else ', the fingers around it already'}"
        )
        return
        yield


class ApproachPregrasp(_GraspBehaviour):
    """Open to the planned width and move, collision-free, to above the object; pads guard the move.

    Reads: plan, hypotheses (the target's own box is an obstacle on the way).
    """

    def steps(self) -> Steps:
        assert self.robot is not None
        grasp: GraspPlan = self.bb.plan
        yield from self.let_go_of_last_grip()
        if self.around(grasp.target) and (yield from self.close_in(grasp)):
            self.log.note(self.snap.time, "grasp from around the object (its probes left the fingers there)")
            self.feedback_message = "around the object already: at the grasp pose"
            return
        # The target's current estimate first: a hypothesis of the same name is the stale one.
        model = collision_model(
            self.workcell, [grasp.target, *self.others()], self.params.hypothesis_margin_m
        )
        # Open only where the open fingers are clear: back off first if they would not be.
        width = max(grasp.opening, self.snap.gripper_width)
        if model.first_collision(self.robot.commanded_q, width) is not None:
            yield from self.back_off(model, width)
        self.robot.set_gripper(grasp.opening, GRIP_FORCE_FLOOR, 0.16)
        width = max(grasp.opening, self.snap.gripper_width)
        # Cross the table high: objects the robot has not found (or placed wrong) may stand
        # anywhere up to the size class's height, and the fingers carry no skin.
        z_safe = self.z_safe()
        here = tool_pose(self.robot.commanded_q, model.base_pose)
        if here[2, 3] < z_safe - 0.01:
            up = np.array([0.0, 0.0, z_safe - here[2, 3]])
            line = straight_line(model, self.robot.commanded_q, up, step_m=0.01, gripper_width=width)
            if line.ok:
                yield from self.follow(timed_line(line.path, model, 0.25), self.guard(PAD_GUARD))
        above = grasp.pregrasp.copy()
        above[2, 3] = max(above[2, 3], z_safe)
        goals = [q for q in ik(above, grasp.q_pregrasp, base=model.base_pose) if model.is_valid(q, width)]
        goal = goals[0] if goals else grasp.q_pregrasp
        result = plan_joints(
            model,
            self.robot.commanded_q,
            goal,
            time_budget_s=self.params.planning_time_s,
            seed=0,
            gripper_width=width,
        )
        if not result.ok:
            raise StepFailedError(f"no path to the pre-grasp pose: {result.reason}")
        motion = yield from self.move_joints(
            result.path[1:], self.params.approach_speed, self.guard(PAD_GUARD)
        )
        if motion.reason:
            raise StepFailedError(f"touched on the way: {motion.reason}")
        if goals and above[2, 3] > grasp.pregrasp[2, 3] + 0.005:
            wrist_rest = self.snap.wrench[:3].copy()
            rest = yield from self.rest_forces()
            motion = yield from self.move_line(
                model,
                grasp.pregrasp,
                0.15,
                _touch_guard(rest, self.params.touch_n, wrist_rest),
                width,
                "lower",
            )
            if motion.reason:
                yield from self.touched_a_top(model, grasp, rest, width)
                raise StepFailedError(f"touched above the object: {motion.reason}")
        yield from self.gripper(grasp.opening, GRIP_FORCE_FLOOR, 0.16)
        self.feedback_message = "above the object"

    def close_in(self, grasp: GraspPlan) -> Steps:
        """From around the object at the grasp height, closing along the planned direction
        already: centre the open fingers on it; whether they got there.

        No turn: it would sweep the fingers' unfelt outer faces round a circle that may hold
        more than the estimate says (seed 19's hypothesis, felt beside a cylinder, stood 10 cm
        off it, and a turn knocked the cylinder over). A touch on the way stops the centring;
        either way the approach from above takes over.
        """
        assert self.robot is not None
        target = grasp.target
        width = self.snap.gripper_width
        q = self.robot.commanded_q
        turn = math.remainder(grasp.closing_yaw - tool_y_yaw(q, self.base()), math.pi)
        if abs(turn) > TURN_TOLERANCE_RAD:
            return False
        # The lift and the carry go on from this posture, which the probes chose: only the
        # grasp planner's own (its descent's last), else they meet what it avoids (seed 11's
        # lift ran into the elbow's stretch 28 cm up; a one-can carry swung the can over).
        if float(np.max(np.abs(q[:5] - grasp.descent[-1][:5]))) > SAME_POSTURE_RAD:
            return False
        rest = yield from self.rest_forces()
        guard = _touch_guard(rest, self.params.touch_n, self.snap.wrench[:3].copy())
        model = self.local_model(exclude=target.name)
        motion = yield from self.move_line(model, grasp.grasp, 0.04, guard, width, "centre on it")
        if motion.reason:
            self.log.note(self.snap.time, "touched centring on the object", reason=motion.reason)
            return False
        return True

    def touched_a_top(self, model, grasp: GraspPlan, rest: np.ndarray, width: float) -> Steps:
        """A finger met a top while lowering to the pre-grasp: the object stands there, not where
        it was estimated. Off the top at once; the estimate moves under that finger, at the height
        felt, so that the next attempt grasps it there instead of landing on it again."""
        snap = self.snap
        forces = finger_forces(snap.taxels, rest)
        if float(forces.max()) > self.params.touch_n:
            side = 1.0 if forces[0] >= forces[1] else -1.0  # the left finger sits at +axis
        else:
            side = _finger_on_top(snap)
        tcp = self.tcp()
        yield from self.move_line(model, np.array([0.0, 0.0, 0.02]), 0.05, None, width, "off the top")
        target = as_estimate(self.bb.target)
        xy = tcp[:2] + side * (width / 2) * grasp.closing_axis[:2]
        height = float(tcp[2] - TIPS_BELOW_TCP - grasp.table_z)
        self.bb.target = replace(
            target.moved_to((float(xy[0]), float(xy[1]))), height=height, height_known=True
        )
        self.log.note(
            snap.time,
            "top met above the object",
            moved_to=[round(float(v), 4) for v in xy],
            height_m=round(height, 3),
        )

    def back_off(self, model, width: float) -> Steps:
        """Straight up until the arm is clear of every hypothesis (it may end a sweep among them)."""
        assert self.robot is not None
        bare = collision_model(self.workcell, [], 0.0)
        for _ in range(8):
            up = np.array([0.0, 0.0, 0.05])
            yield from self.move_line(bare, up, 0.15, self.guard(PAD_GUARD), None, "back off")
            if model.first_collision(self.robot.commanded_q, width) is None:
                return
        # Still inside a hypothesis box high above the table: the box is wrong, not the arm.
        for _ in range(4):
            pair = model.first_collision(self.robot.commanded_q, width)
            if pair is None:
                return
            hypothesis = next(
                (n.strip() for n in pair.split(" - ") if n.strip().startswith("hypothesis ")), None
            )
            if hypothesis is None:
                raise StepFailedError(f"could not back off clear: {pair}")
            model.remove_obstacle(hypothesis)
            self.log.note(self.snap.time, "ignored a hypothesis the arm stands in", hypothesis=hypothesis)
        raise StepFailedError("could not back off clear of the hypotheses")


class LetGo(_GraspBehaviour):
    """Before a retry probes the object again: let go of what the failed attempt left in the fingers.

    The probes start with sideways moves; fingers still closed on the object (a closing that
    did not settle, a lift check that failed) would drag it over. Set it down, open to the
    planned opening and rise straight up above every object expected.
    """

    def steps(self) -> Steps:
        assert self.robot is not None
        yield from self.let_go_of_last_grip()
        grasp: GraspPlan | None = self.bb.get("plan") if self.bb.exists("plan") else None
        width = self.snap.gripper_width
        opening = min(MAX_OPENING, max(width + 0.02, grasp.opening if grasp is not None else 0.0))
        yield from self.gripper(opening, GRIP_FORCE_FLOOR, 0.16)
        z_safe = self.z_safe()
        rise = z_safe - float(self.tcp()[2])
        if rise > 0.01:
            # Straight up from wherever the attempt ended, the bin too: nothing stands above the
            # workcell, and fingers resting on a bin wall must not make the way up "in collision".
            up = np.array([0.0, 0.0, rise])
            yield from self.move_line(
                self.sky_model(), up, 0.15, self.guard(PAD_GUARD), opening, "up off the object"
            )
        self.feedback_message = f"open to {opening * 100:.1f} cm, above everything expected"


class DescendToGrasp(_GraspBehaviour):
    """The straight descent to the grasp height.

    Blind: unguarded (only the robot's protective stop). Haptic: guarded by the finger
    pads and the wrist; a pad touch means the object stands off-centre towards that
    finger, a wrist touch that a finger met the object's top: the tool shifts towards
    that finger (never pushing) and the estimate moves with it, then the descent goes on.
    """

    def steps(self) -> Steps:
        assert self.robot is not None
        params = self.params
        grasp: GraspPlan = self.bb.plan
        target = grasp.target
        model = self.local_model(exclude=target.name)
        if not params.haptic_feedback:
            if np.linalg.norm(self.tcp() - grasp.grasp[:3, 3]) > 0.001:  # else there from its probes
                speed = params.descent_speed_m_s
                yield from self.move_line(model, grasp.grasp, speed, None, grasp.opening, "descent")
            self.feedback_message = "at the grasp pose"
            return
        axis = grasp.closing_axis
        center = np.array(target.center_xy, dtype=float)
        start_xy = center.copy()
        rest = yield from self.rest_forces()
        wrist_rest = self.snap.wrench[:3].copy()
        corrections = 0
        grasp_z = grasp.grasp_z
        top = grasp.table_z + target.height if target.height_known else None
        while True:
            guard = _touch_guard(rest, params.touch_n, wrist_rest)
            motion = None
            for z_goal, speed in _descent_stages(self.tcp()[2], grasp_z, top, params.descent_speed_m_s):
                goal = down_pose((center[0], center[1], z_goal), grasp.closing_yaw)
                motion = yield from self.move_line(model, goal, speed, guard, grasp.opening, "descent")
                if motion.reason:
                    break
            if motion is None or not motion.reason:
                break
            # What the touch felt, read while still in contact; then off it at once: the arm
            # stopped a fraction of a millimetre into a rigid contact holds that press.
            snap = self.snap
            forces = finger_forces(snap.taxels, rest)
            rows = np.asarray(snap.taxels, dtype=float).sum(axis=2) - rest[:, None] / snap.taxels.shape[1]
            torque_side = _finger_on_top(snap)
            z_stop = float(self.tcp()[2])
            yield from self.move_line(
                model, np.array([0.0, 0.0, RELIEF_M]), 0.03, None, grasp.opening, "relieve"
            )
            pad = float(forces.max()) > params.touch_n
            if not pad and motion.reason.startswith("wrist") and z_stop < grasp_z + SLOW_ZONE_M + 0.005:
                # The body met a top above the estimate: the object is taller. Grasp from here.
                grasp_z = z_stop + 0.015
                up = np.array([0.0, 0.0, grasp_z - self.tcp()[2]])
                yield from self.move_line(model, up, 0.02, None, grasp.opening, "back off the top")
                self.log.note(self.snap.time, "taller than estimated", grasp_z=round(grasp_z, 3))
                self.bb.plan = grasp = replace(grasp, grasp_z=grasp_z)
                break
            if corrections >= params.max_recentre:
                raise StepFailedError(f"still touching after {corrections} corrections: {motion.reason}")
            corrections += 1
            width = snap.gripper_width
            finger = int(np.argmax(forces))
            sideways = np.zeros(3)
            on_tip = pad and _pressed_at_the_tip(rows[finger])
            if pad and not on_tip:
                # A pad's inner face met the object's side: it stands off-centre towards that finger.
                side = 1.0 if finger == 0 else -1.0  # the left finger sits at +axis
                shift = max(0.004, width / 2 - grasp.width_across / 2)
                why = "a finger pad touched"
            else:
                # A fingertip landed on the top: the object stands under that finger. On the pad
                # (the finger's inner 4 mm) its centre lies within a radius of the pad; on the
                # finger's outer part alone (only the wrist felt it) a radius beyond it.
                radius = grasp.width_across / 2
                if on_tip:
                    side = 1.0 if finger == 0 else -1.0
                    shift = width / 2
                    # Where across the pad's end the rim pressed says which way the object stands
                    # off the fingers' centre line, where the closing would meet it with the
                    # fingers' unfelt edges (a light bottle tipped over on them).
                    across = lateral_offset(
                        snap.taxels[finger : finger + 1],
                        self.rest_grid[finger : finger + 1],
                        rm.FINGERTIP_PAD_SIZE[0],
                    )
                    if across is not None and abs(across) > LATERAL_TOLERANCE_M:
                        sideways = across * grasp.grasp[:3, 0]
                else:
                    side = torque_side
                    shift = width / 2 + FINGER_THICKNESS * 0.6 + radius
                why = "a fingertip met the top"
                yield from self.move_line(
                    model, np.array([0.0, 0.0, 0.015]), 0.05, None, grasp.opening, "back off"
                )
                # A radius of doubt about the centre is more than the opening's margin: open wider.
                wider = min(MAX_OPENING, grasp.width_across + 2 * (radius + 0.01))
                if wider > grasp.opening + 0.002:
                    self.bb.plan = grasp = replace(grasp, opening=wider)
                    yield from self.gripper(wider, GRIP_FORCE_FLOOR, 0.16)
            self.log.note(
                snap.time,
                "descent correction",
                why=why,
                shift_m=round(side * shift, 4),
                across_m=round(float(np.linalg.norm(sideways)), 4),
            )
            if np.linalg.norm(center + side * shift * axis[:2] - start_xy) > grasp.opening / 2 + 0.02:
                yield from self.move_line(
                    model, np.array([0.0, 0.0, 0.03]), 0.05, None, grasp.opening, "back off"
                )
                raise StepFailedError(f"the object is not where it was estimated ({why} {corrections} times)")
            # The shift lifts the touching finger off; the other one moves in, so it is guarded.
            shift_rest = yield from self.rest_forces(2)
            shift_guard = _one_finger_guard(shift_rest, 1 if side > 0 else 0, params.touch_n)
            yield from self.move_line(
                model, side * shift * axis + sideways, 0.04, shift_guard, grasp.opening, "re-centre"
            )
            center = np.array(self.tcp()[:2], dtype=float)
            rest = yield from self.rest_forces()
            wrist_rest = self.snap.wrench[:3].copy()
        moved = target.moved_to((float(center[0]), float(center[1])))
        if moved != target:
            self.bb.target = moved
            self.bb.plan = _replace_target(grasp, moved)
        self.feedback_message = f"at the grasp pose after {corrections} corrections"


def _descent_stages(
    z_now: float, grasp_z: float, top: float | None, fast_m_s: float
) -> list[tuple[float, float]]:
    """The descent as (TCP height, speed) stages, from z_now down to grasp_z.

    Slowly where something may be met: where the fingertips cross the estimated top
    (a fingertip lands on it when the estimate is off by more than the opening's margin),
    or, when no top was felt, where the gripper body comes near the grasp height (the
    object may be taller than the size class says); quickly elsewhere.
    """
    if top is not None:
        # A top that was felt is known to a few mm: the body, 2 cm above it at the grasp, is
        # clear of it; the fingertips cross it where they might land on it.
        tips_at = top + TIPS_BELOW_TCP
        slow = [(tips_at + TIP_SLOW_ABOVE_M, tips_at - TIP_SLOW_BELOW_M)]
    else:
        slow = [(grasp_z + SLOW_ZONE_M, grasp_z)]
    stages: list[tuple[float, float]] = []
    z = z_now
    for high, low in sorted(slow, reverse=True):
        high, low = min(high, z), max(low, grasp_z)
        if high < low:
            continue
        if z > high + 0.002:
            stages.append((high, fast_m_s))
        stages.append((low, SLOW_DESCENT_M_S))
        z = low
    if z > grasp_z + 0.0005:
        stages.append((grasp_z, fast_m_s))
    return stages


def _pressed_at_the_tip(rows: np.ndarray) -> bool:
    """Whether a pad's force sits in its rows nearest the fingertip (a landing on a top)."""
    rows = np.clip(np.asarray(rows, dtype=float), 0.0, None)
    total = float(rows.sum())
    return total > 0 and float(rows[-3:].sum()) > 0.6 * total


def _replace_target(grasp: GraspPlan, target: ObjectEstimate) -> GraspPlan:
    pose = grasp.grasp.copy()
    pose[:2, 3] = target.center_xy
    return GraspPlan(
        target,
        grasp.closing_yaw,
        grasp.width_across,
        grasp.opening,
        grasp.grasp_z,
        grasp.pregrasp,
        pose,
        grasp.q_pregrasp,
        grasp.descent,
        grasp.table_z,
    )


def _touch_guard(rest: np.ndarray, touch_n: float, wrist_rest: np.ndarray):
    touch = TouchDetector(rest, touch_n)

    def guard(snap: Snapshot) -> str | None:
        if touch.update(snap.taxels).any():
            return f"finger pad touch ({touch.forces.max():.1f} N)"
        push = float(np.linalg.norm(snap.wrench[:3] - wrist_rest))
        if push > WRIST_TOUCH_N:
            return f"wrist touch ({push:.1f} N)"
        return None

    return guard


def _wrist_guard(wrist_rest: np.ndarray, limit_n: float = WRIST_TOUCH_N):
    def guard(snap: Snapshot) -> str | None:
        push = float(np.linalg.norm(snap.wrench[:3] - wrist_rest))
        return f"wrist touch ({push:.1f} N)" if push > limit_n else None

    return guard


def _finger_on_top(snap: Snapshot) -> float:
    """+1 when the left finger (at +y of the tool) pressed on something below it, else -1.

    An upward push at the fingertip at +y gives a torque about the sensor's x axis whose
    sign tells the side (measured in simulation with the gripper pointing down).
    """
    return 1.0 if snap.wrench[3] > 0 else -1.0


class CloseBlind(_GraspBehaviour):
    """Close at the configured force and wait for the fingers to stop (no touch is read).

    Writes: grip.
    """

    def steps(self) -> Steps:
        assert self.robot is not None
        self.log.attempts += 1
        self.log.note(self.robot.time, "grasp attempt", variant="blind")
        # The pads' rest reading is kept for the release check in the bin; the grasp ignores them.
        rest = yield from self.rest_forces()
        yield from self.gripper(0.0, self.params.force_n, 0.1)
        snap = self.snap
        tcp = self.tcp()
        self.bb.grip = Grip(
            0.0, rest, haptic=False, state="closed", grasp_tcp=(float(tcp[0]), float(tcp[1]), float(tcp[2]))
        )
        self.feedback_message = f"closed to {snap.gripper_width * 100:.1f} cm at {self.params.force_n:.0f} N"


class CloseHaptic(_GraspBehaviour):
    """Close by a ramped width until both pads touch, re-centring on a one-sided touch; regulate,
    stepping the tool towards a pad that presses far harder than the other.

    Writes: grip (with the regulator's width and the settled force). FAILURE when the
    fingers close on nothing, or the grip never settles in the safe band.
    """

    def steps(self) -> Steps:
        assert self.robot is not None
        params = self.params
        grasp: GraspPlan = self.bb.plan
        self.log.attempts += 1
        self.log.note(self.robot.time, "grasp attempt", variant="haptic")
        rest = yield from self.rest_forces()
        model = self.local_model(exclude=grasp.target.name)
        rule = StateRule(params.touch_n, params.hold_force_n[0], params.excessive_force_n, params.slip_rows)
        # Slowly from the estimate's widest side on: an outline estimated too narrow across the
        # fingers (a round glass probed as a 4.6 x 6.4 cm box) is still met slowly.
        widest = max(grasp.width_across, *as_estimate(grasp.target).size_xy)
        near = min(grasp.opening, widest + CLOSE_SLOW_ABOVE_M)
        recentres = 0
        last_side = 0.0
        touch = TouchDetector(rest, params.touch_n)
        lowest = grasp.table_z + TIPS_BELOW_TCP + params.tip_clearance_m
        searched = False
        lowered = False
        laterals = 0
        target = as_estimate(self.bb.target)
        progress_width, progress_time = self.snap.gripper_width, self.robot.time
        while True:
            while True:
                yield
                snap = self.snap
                if touch.rest is not rest:
                    touch = TouchDetector(rest, params.touch_n)
                touching = touch.update(snap.taxels)
                forces = touch.forces
                if touching.all():
                    z = float(tool_pose(self.robot.commanded_q, model.base_pose)[2, 3])
                    top = _top_from_rows(snap.taxels, rest, z)
                    unsure = searched or (not target.height_known and not lowered)
                    if unsure and top is not None and top - params.depth_below_top_m < z - 0.008:
                        # Found by lowering, or closed at a height guessed from the size class: the
                        # top sits low on the pads. Open a little, go down to the grasp depth below
                        # the top the taxels felt, and close again there.
                        searched = False
                        lowered = True
                        self.robot.set_gripper(snap.gripper_width + 0.01, GRIP_FORCE_FLOOR, 0.1)
                        yield from self.wait(0.2)
                        down = np.array([0.0, 0.0, max(top - params.depth_below_top_m, lowest) - z])
                        guard = _touch_guard(
                            finger_forces(self.snap.taxels) + 5.0, params.touch_n, self.snap.wrench[:3]
                        )
                        yield from self.move_line(
                            model, down, 0.02, guard, snap.gripper_width + 0.012, "lower"
                        )
                        self.log.note(self.snap.time, "top felt on the pads", top_z=round(float(top), 3))
                        progress_width, progress_time = self.snap.gripper_width, self.robot.time
                        continue
                    break
                width = snap.gripper_width
                if width < progress_width - 0.001:
                    progress_width, progress_time = width, snap.time
                elif snap.time - progress_time > CLOSE_STALL_S:
                    # The fingers stopped closing with both pads not touching: the object is held
                    # on a finger's unfelt edge (or pushed against something). Let go and fail.
                    yield from self.gripper(grasp.opening, GRIP_FORCE_FLOOR, 0.16)
                    raise StepFailedError(
                        f"the closing stalled at {width * 100:.1f} cm, pads {np.round(forces, 1)} N"
                    )
                shift = min(width / 2 - grasp.width_across / 2, width / 2 - 0.004)
                side = 1.0 if touching[0] else -1.0
                may_recentre = recentres < params.max_recentre and shift > params.recentre_min_m
                if touching.any() and may_recentre and side != -last_side:
                    # One finger first, far from where both would touch: hold the width and move the
                    # tool towards that finger, which lifts it off the object instead of pushing.
                    # Never back the other way: a re-centre that the other finger stopped has put
                    # the object between the fingers (a wider object than estimated, a box met
                    # across a corner), and moving back only takes it round again.
                    recentres += 1
                    last_side = side
                    self.robot.set_gripper(width + 0.001, GRIP_FORCE_FLOOR, 0.1)
                    other = 1 if touching[0] else 0
                    guard = _one_finger_guard(rest, other, params.touch_n)
                    self.log.note(
                        snap.time,
                        "re-centre",
                        shift_m=round(side * shift, 4),
                        width_m=round(width, 4),
                        forces_n=[round(float(f), 2) for f in forces],
                    )
                    yield from self.move_line(
                        model, side * shift * grasp.closing_axis, 0.03, guard, width + 0.002, "re-centre"
                    )
                    progress_width, progress_time = self.snap.gripper_width, self.robot.time
                    continue
                if width < max(0.004, 0.5 * grasp.width_across):
                    # Closed past half the width it expects with no touch: nothing is between them.
                    yield from self.gripper(grasp.opening, GRIP_FORCE_FLOOR, 0.16)
                    z = float(tool_pose(self.robot.commanded_q, model.base_pose)[2, 3])
                    if not target.height_known and z - HEIGHT_STEP_M >= lowest:
                        # The top was never felt: the object may be shorter. A step shorter than the
                        # pads keeps the gripper body above any top the pads have not met.
                        rest = yield from self.rest_forces()
                        wrist_rest = self.snap.wrench[:3].copy()
                        down = np.array([0.0, 0.0, -HEIGHT_STEP_M])
                        guard = _touch_guard(rest, params.touch_n, wrist_rest)
                        motion = yield from self.move_line(model, down, 0.05, guard, grasp.opening, "lower")
                        if motion.reason.startswith("wrist"):
                            raise StepFailedError(
                                f"touched while lowering to look for the object: {motion.reason}"
                            )
                        # A pad that touched on the way down found the object's side: close from here.
                        self.log.note(self.snap.time, "height search", tcp_z=round(z - HEIGHT_STEP_M, 3))
                        searched = True
                        recentres = 0
                        last_side = 0.0
                        progress_width, progress_time = self.snap.gripper_width, self.robot.time
                        continue
                    self.bb.target = target.searched_across(grasp.closing_yaw)
                    raise StepFailedError("closed on nothing")
                # The fingers are position-controlled and stiff: the force at a touch grows with how far
                # the command leads the fingers, so near the object it leads by half a millimetre only.
                # Quickly only while wider than where the object is expected to be met; from there
                # on slowly: one narrower than estimated may be met anywhere below (a glass the
                # localization thought 1.5 cm wider was met at full speed and broke at 26 N).
                if width < near:
                    self.robot.set_gripper(width - params.close_lead_m, GRIP_FORCE_FLOOR, 0.1)
                elif width < near + FAST_STOP_M + 0.002:  # the fingers' slow approach to it, its last 2 mm
                    self.robot.set_gripper(width - FAST_LEAD_M, GRIP_FORCE_FLOOR, 0.1)
                else:
                    # Far from it, straight for FAST_STOP_M short of there at the gripper's top
                    # speed (the position control slows the fingers into it), then as before.
                    # Three_objects seed 8's 6 cm box, from the 15 cm its probes left open: the
                    # fingers reached the slow zone after 1.9 s at a 4 mm lead, now after 0.8 s.
                    self.robot.set_gripper(near + FAST_STOP_M, GRIP_FORCE_FLOOR, FAST_CLOSE_M_S)
            regulator = GripRegulator(
                self.snap.gripper_width + 0.0002,
                rest,
                rule,
                params.hold_force_n,
                params.width_step_m,
                params.settle_periods,
            )
            start = self.robot.time
            lopsided = balances = 0
            while not regulator.settled:
                yield
                state, w = regulator.update(self.snap)
                self.robot.set_gripper(w, GRIP_FORCE_FLOOR, 0.1)
                weak, strong = float(np.min(regulator.forces)), float(np.max(regulator.forces))
                lopsided = lopsided + 1 if weak > params.touch_n and strong - weak > LOPSIDED_N else 0
                if lopsided >= params.settle_periods and balances < MAX_BALANCES:
                    # Both pads press, one far harder, and no width evens them out: the tool stands
                    # a fraction of a millimetre off the object's centre, and the table's friction
                    # holds the object there (a can estimated 4 mm off, seeds 24 and 39: 8 N
                    # against 2 N until the grip gave up). A step towards the harder finger.
                    balances += 1
                    lopsided = 0
                    pressed = [round(float(f), 2) for f in regulator.forces]
                    self.log.note(self.snap.time, "balance", forces_n=pressed)
                    side = 1.0 if regulator.forces[0] > regulator.forces[1] else -1.0
                    yield from self.move_line(
                        model, side * BALANCE_STEP_M * grasp.closing_axis, 0.01, None, w, "balance"
                    )
                if self.robot.time - start > 3.0:
                    raise StepFailedError(
                        f"grip did not settle: {state.value}, forces {np.round(regulator.forces, 1)} N"
                    )
            offset = lateral_offset(self.snap.taxels, self.rest_grid, rm.FINGERTIP_PAD_SIZE[0])
            # A round object presses where its axis is; a box's face meets the pads in a patch
            # whose force the contact solver shares out among its corners at random, so for a
            # box only a grip at the pads' very edge counts (a cylinder taken for a box, held
            # on a chord, slipped out on lifting).
            edge = offset is not None and abs(offset) > 0.35 * rm.FINGERTIP_PAD_SIZE[0]
            if offset is None or abs(offset) < LATERAL_TOLERANCE_M or not (target.round or edge):
                break
            if laterals >= MAX_LATERAL:
                break
            # The grip presses near the pads' edge: the object stands off the fingers' centre line
            # (across the closing direction, where no re-centre while closing can see it), and a
            # grip on an edge slips on lifting. Open, move the tool over its axis, close again.
            laterals += 1
            step = offset + math.copysign(LATERAL_EDGE_EXTRA_M, offset) if edge else offset
            across = grasp.grasp[:3, 0]
            self.log.note(
                self.snap.time, "lateral re-centre", offset_m=round(offset, 4), step_m=round(step, 4)
            )
            held_at = self.snap.gripper_width
            self.robot.set_gripper(held_at + 0.012, GRIP_FORCE_FLOOR, 0.1)
            yield from self.wait(0.2)
            # The object's width across the fingers is known from the grip now: open only a
            # little, and close slowly from there (over its axis it is wider than the chord held).
            near = held_at + 0.007
            yield from self.move_line(
                model, step * across, 0.03, None, self.snap.gripper_width + 0.004, "across"
            )
            rest = yield from self.rest_forces()
            touch = TouchDetector(rest, params.touch_n)
            recentres, last_side = 0, 0.0
            progress_width, progress_time = self.snap.gripper_width, self.robot.time
        snap = self.snap
        z = float(tool_pose(self.robot.commanded_q, model.base_pose)[2, 3])
        if abs(z - grasp.grasp_z) > 1e-3:
            self.bb.plan = replace(grasp, grasp_z=z)
        tcp = tool_pose(self.robot.commanded_q, model.base_pose)[:3, 3]
        self.bb.grip = Grip(
            regulator.width,
            rest,
            haptic=True,
            grasp_tcp=(float(tcp[0]), float(tcp[1]), float(tcp[2])),
            settled_force_n=float(np.min(regulator.forces)),
            centroid=contact_centroid(snap.taxels),
            state=regulator.state.value,
            regulator=regulator,
        )
        self.log.note(snap.time, "grip settled", forces_n=[round(float(f), 2) for f in regulator.forces])
        self.feedback_message = (
            f"{regulator.state.value}: {np.round(regulator.forces, 1)} N at {regulator.width * 100:.2f} cm "
            f"after {recentres} re-centres"
        )


def _top_from_rows(taxels: np.ndarray, rest: np.ndarray, tcp_z: float) -> float | None:
    """Where the object's top is, from the highest pad row that feels it (tool pointing down).

    Row 0 is the pad's end nearest the gripper body, the highest point of the pad; the pad
    spans the TCP height plus and minus half its length.
    """
    rows = np.asarray(taxels, dtype=float).sum(axis=(0, 2))
    rows = rows - np.median(rows)
    pressed = np.flatnonzero(rows > 0.1 * max(float(rows.max()), 1e-6))
    if float(np.sum(rows.clip(0))) < 0.5 or len(pressed) == 0:
        return None
    n = len(rows)
    return tcp_z + PAD_HALF_LENGTH - (pressed[0] + 0.5) / n * 2 * PAD_HALF_LENGTH


def _one_finger_guard(rest: np.ndarray, finger: int, touch_n: float):
    touch = TouchDetector(rest, touch_n)

    def guard(snap: Snapshot) -> str | None:
        if touch.update(snap.taxels)[finger]:
            return f"the other finger touched ({touch.forces[finger]:.1f} N)"
        return None

    return guard


class LiftAndCheck(_GraspBehaviour):
    """Lift a little; haptic: check the weight on the wrist and that nothing slips.

    Slipping (the contact centroid drifting along the pads, or the force falling away)
    re-grips harder within the safe ceiling; no weight sets the object down, opens and
    fails. Blind: only the lift.
    """

    def steps(self) -> Steps:
        assert self.robot is not None
        params = self.params
        grasp: GraspPlan = self.bb.plan
        grip: Grip = self.bb.grip
        model = self.local_model(exclude=grasp.target.name)
        up = np.array([0.0, 0.0, params.lift_check_m])
        if not grip.haptic:
            yield from self.move_line(model, up, 0.1, None, self.snap.gripper_width + 0.01, "lift")
            grip.lifted_m = params.lift_check_m
            return
        before = []
        for _ in range(10):
            yield
            before.append(self.snap.wrench[:3].copy())
        c0 = contact_centroid(self.snap.taxels)
        yield from self.move_line(model, up, 0.06, None, self.snap.gripper_width + 0.01, "lift")
        lifted = grip.lifted_m = params.lift_check_m
        regulator = grip.regulator
        assert regulator is not None
        for attempt in range(params.max_regrip + 1):
            after = []
            for _ in range(15):
                yield
                snap = self.snap
                after.append(snap.wrench[:3].copy())
            weight = vertical_load(after)
            c1 = contact_centroid(snap.taxels)
            forces = finger_forces(snap.taxels, grip.rest)
            drift = 0.0 if c0 is None or c1 is None else c1 - c0
            lost = float(forces.min()) < 0.4 * max(grip.settled_force_n, params.touch_n)
            self.log.note(
                snap.time,
                "lift check",
                weight_n=round(weight, 2),
                drift_rows=round(drift, 2),
                forces_n=[round(float(f), 2) for f in forces],
            )
            if weight < params.min_weight_n and float(forces.max()) < params.touch_n:
                yield from self._set_down(model, grasp, lifted)
                raise StepFailedError(
                    f"no weight on the wrist ({weight:.2f} N) and no touch: nothing came up"
                )
            slipping = abs(drift) > params.slip_rows or lost or weight < params.min_weight_n
            if not slipping:
                grip.weight_n = weight
                grip.centroid = c1
                # The carry swings what hangs from the pinch: hold a heavier object harder, in
                # proportion to the weight felt, always under the excessive ceiling.
                low, high = regulator.band
                floor = min(CARRY_GRIP_PER_WEIGHT * weight, params.excessive_force_n - 3.5)
                if floor > low:
                    regulator.band = (floor, min(floor + (high - low), params.excessive_force_n - 1.0))
                    regulator.safe_run = 0
                self.feedback_message = f"weight {weight:.2f} N, drift {drift:.2f} rows"
                return
            if attempt == params.max_regrip:
                break
            # Re-grip harder, within the ceiling: raise the band and let the regulator squeeze.
            low, high = regulator.band
            regulator.band = (
                min(low + 2.0, params.excessive_force_n - 2.0),
                min(high + 2.0, params.excessive_force_n - 0.5),
            )
            regulator.safe_run = 0
            start = self.robot.time
            while not regulator.settled and self.robot.time - start < 2.0:
                yield
                _, w = regulator.update(self.snap)
                self.robot.set_gripper(w, GRIP_FORCE_FLOOR, 0.1)
            grip.width_cmd = regulator.width
            # Lift a little more: only a lift shows whether the harder grip holds.
            c0 = contact_centroid(self.snap.taxels)
            step = np.array([0.0, 0.0, REGRIP_LIFT_M])
            yield from self.move_line(model, step, 0.06, None, self.snap.gripper_width + 0.01, "lift")
            lifted += REGRIP_LIFT_M
            grip.lifted_m = lifted
        yield from self._set_down(model, grasp, lifted)
        raise StepFailedError("slipping after re-gripping: set down")

    def _set_down(self, model, grasp: GraspPlan, lifted: float) -> Steps:
        down = np.array([0.0, 0.0, -lifted + 0.003])
        yield from self.move_line(model, down, 0.04, None, self.snap.gripper_width + 0.01, "set down")
        grip: Grip = self.bb.grip
        grip.holding = False  # the force loop must not close the fingers again once open
        grip.lifted_m = 0.0
        yield from self.gripper(grasp.opening, GRIP_FORCE_FLOOR, 0.16)
        up = np.array([0.0, 0.0, self.params.pregrasp_clearance_m])
        yield from self.move_line(model, up, 0.1, None, grasp.opening, "back off")


def grasp_sequence(
    workcell: Workcell,
    params: GraspParams,
    keys: dict[str, str] | None = None,
    name: str = "Grasp",
) -> py_trees.behaviour.Behaviour:
    """Plan Grasp -> Approach Pregrasp -> Descend To Grasp -> Close (blind or haptic) -> Lift."""
    kw = keys or {}
    close = (
        CloseHaptic("Close Haptic", workcell, params, **kw)
        if params.haptic_feedback
        else CloseBlind("Close Blind", workcell, params, **kw)
    )
    return py_trees.composites.Sequence(
        name,
        memory=True,
        children=[
            PlanGrasp("Plan Grasp", workcell, params, **kw),
            ApproachPregrasp("Approach Pregrasp", workcell, params, **kw),
            DescendToGrasp("Descend To Grasp", workcell, params, **kw),
            close,
            LiftAndCheck("Lift And Check" if params.haptic_feedback else "Lift", workcell, params, **kw),
        ],
    )


__all__ = [
    "ApproachPregrasp",
    "CloseBlind",
    "CloseHaptic",
    "DescendToGrasp",
    "GraspLog",
    "GraspState",
    "Grip",
    "LetGo",
    "LiftAndCheck",
    "PlanGrasp",
    "Status",
    "grasp_sequence",
]

"""Arm motions as py_trees behaviours: to joints, to a tool pose, along a straight line.

Every motion is planned or solved when the behaviour starts (against the
collision model the robot knows: table, bin, hypotheses), timed with Ruckig
within the UR10e's limits, and handed to the robot's controller with its guard.
`update()` only polls the controller, which checks the guard every control
period, so a touch stops the arm within one period however the tree is shaped.
`terminate()` stops the arm when the behaviour is cancelled.

A motion that cannot start (no IK solution, no collision-free path, start in
collision) fails at once with the reason in `feedback_message` and the outcome.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import py_trees
from py_trees.common import Access, Status

from robots.robot import Robot
from robots.snapshot import MotionState, Snapshot
from skills.guards import GuardSpec, make_guard
from skills.motion.cartesian import straight_line
from skills.motion.collision import CollisionModel
from skills.motion.planner import plan, plan_to_pose
from skills.motion.timing import JointTrajectory, time_path

REST_SPEED = 0.02  # rad/s: below this on every joint the arm counts as at rest


def still_moving(snap: Snapshot, motion_id: int) -> Status | None:
    """Where motion `motion_id` stands, for a behaviour stepping through motions.

    RUNNING while it moves (or has not started, or a guard stop is still braking), FAILURE
    on a protective stop, None once it has ended with the arm at rest.
    """
    motion = snap.motion
    if motion.motion_id != motion_id or motion.state is MotionState.MOVING:
        return Status.RUNNING
    if motion.state is MotionState.PROTECTIVE_STOP:
        return Status.FAILURE
    if motion.state is MotionState.GUARD_STOP and np.max(np.abs(snap.qd)) > REST_SPEED:
        return Status.RUNNING
    return None


def motion_kind(what: str) -> str:
    """A stepping behaviour's motion kind from its label ("cane 0: lower" is a "lower"): what
    `tasks.time_ledger` charges robot time to."""
    return what.rsplit(": ", 1)[-1]


NOT_STARTED = "not_started"


@dataclass(frozen=True)
class MoveOutcome:
    """What a motion ended with; `touched` is true when a guard stopped it.

    state: a `MotionState` value, or "not_started" when no trajectory could be made.
    """

    state: str
    reason: str
    time: float
    q: tuple[float, ...]
    tracking_error: float

    @property
    def touched(self) -> bool:
        return self.state == MotionState.GUARD_STOP.value

    @property
    def reached(self) -> bool:
        return self.state == MotionState.DONE.value


class _Motion(py_trees.behaviour.Behaviour):
    """Shared life cycle: make a trajectory in initialise(), poll in update(), stop in terminate().

    SUCCESS when the target is reached, or when a guard stopped the arm and `touch_is_success`;
    FAILURE when no trajectory could be made, on a protective stop, or on a guard stop otherwise.
    """

    def __init__(
        self,
        name: str,
        goal: np.ndarray | None,
        goal_key: str | None,
        guard: GuardSpec | None,
        speed_scale: float,
        touch_is_success: bool,
        outcome_key: str,
        calibration_key: str,
    ) -> None:
        super().__init__(name)
        if (goal is None) == (goal_key is None):
            raise ValueError(f"{name}: give exactly one of a goal and a blackboard key to read it from")
        self.goal = None if goal is None else np.asarray(goal, dtype=float)
        self.guard_spec = guard if guard is not None else GuardSpec()
        self.speed_scale = speed_scale
        self.touch_is_success = touch_is_success
        self.bb = self.attach_blackboard_client(name)
        self.bb.register_key("outcome", Access.WRITE, remap_to=outcome_key)
        self.bb.register_key("calibration", Access.READ, remap_to=calibration_key)
        if goal_key is not None:
            self.bb.register_key("goal", Access.READ, remap_to=goal_key)
        self._robot: Robot | None = None
        self._world: CollisionModel | None = None
        self._motion_id = -1
        self._failed: str | None = None

    def setup(self, **kwargs) -> None:
        self._robot = kwargs["robot"]
        self._world = kwargs.get("world_model")

    def _goal(self) -> np.ndarray:
        return self.goal if self.goal is not None else np.asarray(self.bb.goal, dtype=float)

    def _make_trajectory(self, robot: Robot) -> tuple[JointTrajectory | None, str]:
        raise NotImplementedError

    def initialise(self) -> None:
        robot = self._robot
        assert robot is not None, "setup(robot=...) first"
        self._failed = None
        trajectory, reason = self._make_trajectory(robot)
        if trajectory is None:
            self._failed = reason
            return
        calibration = self.bb.get("calibration") if self.bb.exists("calibration") else None
        guard = make_guard(self.guard_spec, calibration, robot.sense())
        self._motion_id = robot.execute(trajectory, guard)

    def update(self) -> Status:
        assert self._robot is not None
        snap = self._robot.sense()
        if self._failed is not None:
            self.bb.outcome = MoveOutcome(NOT_STARTED, self._failed, snap.time, tuple(snap.q), 0.0)
            self.feedback_message = self._failed
            return Status.FAILURE
        motion = snap.motion
        if motion.motion_id != self._motion_id or motion.state is MotionState.MOVING:
            self.feedback_message = "moving"
            return Status.RUNNING
        if motion.state is not MotionState.DONE and np.max(np.abs(snap.qd)) > REST_SPEED:
            self.feedback_message = f"stopping: {motion.reason}"
            return Status.RUNNING
        self.bb.outcome = MoveOutcome(
            motion.state.value,
            motion.reason,
            motion.stop_time or snap.time,
            tuple(snap.q),
            motion.tracking_error,
        )
        if motion.state is MotionState.DONE:
            self.feedback_message = f"reached (tracking error {motion.tracking_error:.4f} rad)"
            return Status.SUCCESS
        self.feedback_message = f"{motion.state.value}: {motion.reason}"
        if motion.state is MotionState.GUARD_STOP and self.touch_is_success:
            return Status.SUCCESS
        return Status.FAILURE

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID and self._robot is not None:
            self._robot.stop(f"{self.name} cancelled")


class MoveJoints(_Motion):
    """Move to joint targets: the straight joint path if it is free, else an OMPL path.

    Reads: `goal_key` (6 joint angles) unless `goal` is given; the skin calibration when the
    guard watches pads. Writes: `outcome_key` (MoveOutcome). Without a world model (none
    given to setup) the straight joint path is used unchecked.
    """

    def __init__(
        self,
        name: str,
        goal: np.ndarray | None = None,
        goal_key: str | None = None,
        guard: GuardSpec | None = None,
        speed_scale: float = 1.0,
        touch_is_success: bool = False,
        planner: str = "RRTConnect",
        plan_budget_s: float = 1.0,
        outcome_key: str = "/motion/outcome",
        calibration_key: str = "/skin/calibration",
    ) -> None:
        super().__init__(
            name, goal, goal_key, guard, speed_scale, touch_is_success, outcome_key, calibration_key
        )
        self.planner, self.plan_budget_s = planner, plan_budget_s

    def _make_trajectory(self, robot: Robot) -> tuple[JointTrajectory | None, str]:
        goal = self._goal()
        start = robot.commanded_q
        if self._world is None:
            return time_path(np.vstack([start, goal]), speed_scale=self.speed_scale), ""
        width = robot.sense().gripper_width
        result = plan(self._world, start, goal, self.planner, self.plan_budget_s, seed=0, gripper_width=width)
        if not result.ok:
            return None, f"no path: {result.reason}"
        return time_path(result.path, speed_scale=self.speed_scale), ""


class MoveToPose(_Motion):
    """Move the tool (TCP) to a world pose, on the collision-free IK branch nearest the arm.

    Reads: `pose_key` (a 4x4 world pose) unless `pose` is given. Writes: `outcome_key`.
    """

    def __init__(
        self,
        name: str,
        pose: np.ndarray | None = None,
        pose_key: str | None = None,
        guard: GuardSpec | None = None,
        speed_scale: float = 1.0,
        touch_is_success: bool = False,
        planner: str = "RRTConnect",
        plan_budget_s: float = 1.0,
        outcome_key: str = "/motion/outcome",
        calibration_key: str = "/skin/calibration",
    ) -> None:
        super().__init__(
            name, pose, pose_key, guard, speed_scale, touch_is_success, outcome_key, calibration_key
        )
        self.planner, self.plan_budget_s = planner, plan_budget_s

    def _make_trajectory(self, robot: Robot) -> tuple[JointTrajectory | None, str]:
        if self._world is None:
            raise RuntimeError(f"{self.name}: setup(world_model=...) is needed to plan to a pose")
        pose = self._goal()
        width = robot.sense().gripper_width
        result = plan_to_pose(
            self._world, robot.commanded_q, pose, planner=self.planner, time_budget_s=self.plan_budget_s,
            seed=0, gripper_width=width,
        )  # fmt: skip
        if not result.ok:
            return None, f"no path: {result.reason}"
        return time_path(result.path, speed_scale=self.speed_scale), ""


class MoveStraight(_Motion):
    """Move the tool along a straight line (approach, lift, retreat, probe), orientation kept.

    Reads: `target_key` (a world displacement (3,) or a 4x4 pose) unless `target` is given.
    Writes: `outcome_key`. Each IK step is collision-checked and branch jumps are refused;
    `check_collisions=False` is for lines that are meant to touch (a probe into a hypothesis).
    """

    def __init__(
        self,
        name: str,
        target: np.ndarray | None = None,
        target_key: str | None = None,
        guard: GuardSpec | None = None,
        speed_scale: float = 0.2,
        touch_is_success: bool = False,
        check_collisions: bool = True,
        outcome_key: str = "/motion/outcome",
        calibration_key: str = "/skin/calibration",
    ) -> None:
        super().__init__(
            name, target, target_key, guard, speed_scale, touch_is_success, outcome_key, calibration_key
        )
        self.check_collisions = check_collisions
        self._robot_only: CollisionModel | None = None

    def _make_trajectory(self, robot: Robot) -> tuple[JointTrajectory | None, str]:
        if self._world is None:
            raise RuntimeError(f"{self.name}: setup(world_model=...) is needed for straight lines")
        target = self._goal()
        world = self._world
        if not self.check_collisions:
            if self._robot_only is None:  # the robot alone: self-collision only
                self._robot_only = CollisionModel(base_pose=world.base_pose)
            world = self._robot_only
        width = robot.sense().gripper_width
        result = straight_line(world, robot.commanded_q, target, gripper_width=width)
        if not result.ok:
            return None, f"no straight line: {result.reason}"
        return time_path(result.path, speed_scale=self.speed_scale), ""

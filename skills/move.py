"""Guarded joint moves as py_trees behaviours.

`update()` only polls the robot's controller; the controller itself checks the
guard every control period, so a touch stops the arm within one period however
the tree is shaped. `terminate()` stops the arm when the behaviour is cancelled.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import py_trees
from py_trees.common import Access, Status

from robots.robot import Robot
from robots.snapshot import MotionState
from skills.guards import GuardSpec, make_guard
from skills.motion.timing import time_path

REST_SPEED = 0.02  # rad/s: below this on every joint the arm counts as at rest


@dataclass(frozen=True)
class MoveOutcome:
    """What a guarded move ended with; `touched` is true when a guard stopped it."""

    state: str
    reason: str
    time: float
    q: tuple[float, ...]
    tracking_error: float

    @property
    def touched(self) -> bool:
        return self.state == MotionState.GUARD_STOP.value


class MoveJoints(py_trees.behaviour.Behaviour):
    """Move the arm to joint targets along a jerk-limited path, stopping on touch.

    Reads: `goal_key` (a sequence of 6 joint angles, or an (n, 6) path) unless `goal` is given,
    and the skin calibration at `calibration_key` when the guard watches pads.
    Writes: `outcome_key` (MoveOutcome).
    SUCCESS when the target is reached, or when a guard stopped it and `touch_is_success`;
    FAILURE on a protective stop, or a guard stop otherwise.
    """

    def __init__(
        self,
        name: str,
        goal: np.ndarray | None = None,
        goal_key: str | None = None,
        guard: GuardSpec | None = None,
        speed_scale: float = 1.0,
        touch_is_success: bool = False,
        outcome_key: str = "/motion/outcome",
        calibration_key: str = "/skin/calibration",
    ) -> None:
        super().__init__(name)
        if (goal is None) == (goal_key is None):
            raise ValueError("give exactly one of goal and goal_key")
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
        self._motion_id = -1

    def setup(self, **kwargs) -> None:
        self._robot = kwargs["robot"]

    def initialise(self) -> None:
        robot = self._robot
        assert robot is not None, "setup(robot=...) first"
        target = self.goal if self.goal is not None else np.asarray(self.bb.goal, dtype=float)
        path = np.vstack([robot.commanded_q, np.atleast_2d(target)])
        trajectory = time_path(path, speed_scale=self.speed_scale)
        calibration = self.bb.get("calibration") if self.bb.exists("calibration") else None
        guard = make_guard(self.guard_spec, calibration, robot.sense())
        self._motion_id = robot.execute(trajectory, guard)

    def update(self) -> Status:
        assert self._robot is not None
        snap = self._robot.sense()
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
            self.feedback_message = "reached"
            return Status.SUCCESS
        self.feedback_message = f"{motion.state.value}: {motion.reason}"
        if motion.state is MotionState.GUARD_STOP and self.touch_is_success:
            return Status.SUCCESS
        return Status.FAILURE

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID and self._robot is not None:
            self._robot.stop(f"{self.name} cancelled")

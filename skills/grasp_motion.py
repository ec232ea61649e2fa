"""Robot procedures: behaviours written as a sequence of steps that each tick advances once.

A grasp is a sequence with waits in it (open, move, wait for the fingers, check
the taxels, move again). Written as a generator, every `update()` advances it by
one step and returns at once: the generator yields whenever it waits for the
robot (a motion, the gripper, time), so no behaviour ever loops the physics.
`terminate()` stops the arm when the behaviour is cancelled.

A step that fails raises `StepFailedError` with the reason; the behaviour fails with it
as its feedback message (the failure reason the trial summary counts by node).
"""

from __future__ import annotations

from collections.abc import Generator
from typing import Any

import numpy as np
import py_trees
from py_trees.common import Access, Status

from robots.model import MAX_ACCELERATION, MAX_JERK
from robots.robot import Guard, Robot
from robots.snapshot import MotionState, Snapshot
from skills.guards import GuardSpec, make_guard
from skills.motion.cartesian import straight_line
from skills.motion.collision import CollisionModel
from skills.motion.path_timing import PathTrajectory, time_dense_path
from skills.motion.timing import JointTrajectory, time_path
from skills.move import REST_SPEED

Steps = Generator[None, None, Any]


class StepFailedError(Exception):
    """A step of a procedure could not be done; the message is the reason."""


class RobotProcedure(py_trees.behaviour.Behaviour):
    """Base of behaviours written as `steps()`: a generator that yields while it waits.

    Subclasses implement `steps()`; it returns normally for SUCCESS and raises
    `StepFailedError` for FAILURE. The skin calibration (for pad guards) is read from
    `calibration_key`.
    """

    def __init__(self, name: str, calibration_key: str = "/skin/calibration") -> None:
        super().__init__(name)
        self.bb = self.attach_blackboard_client(name)
        self.bb.register_key("calibration", Access.READ, remap_to=calibration_key)
        self.robot: Robot | None = None
        self._steps: Steps | None = None

    def servo(self) -> None:
        """Called on every tick the procedure waits on the robot: a held grip's force loop lives here."""

    def setup(self, **kwargs: Any) -> None:
        self.robot = kwargs["robot"]

    def steps(self) -> Steps:  # pragma: no cover - abstract
        raise NotImplementedError
        yield

    def initialise(self) -> None:
        assert self.robot is not None, "setup(robot=...) first"
        self.feedback_message = ""
        self._steps = self.steps()

    def update(self) -> Status:
        assert self._steps is not None
        try:
            next(self._steps)
        except StopIteration:
            self._steps = None
            return Status.SUCCESS
        except StepFailedError as exc:
            self._steps = None
            self.feedback_message = str(exc)
            return Status.FAILURE
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID:
            if self._steps is not None:
                self._steps.close()
                self._steps = None
            if self.robot is not None:
                self.robot.stop(f"{self.name} cancelled")

    # -- steps shared by the grasp and place skills -------------------------------------------
    @property
    def snap(self) -> Snapshot:
        assert self.robot is not None
        return self.robot.sense()

    def guard(self, spec: GuardSpec | None) -> Guard | None:
        if spec is None:
            return None
        calibration = self.bb.get("calibration") if self.bb.exists("calibration") else None
        return make_guard(spec, calibration, self.snap)

    def wait(self, seconds: float) -> Steps:
        """Yield until `seconds` of simulated time have passed."""
        assert self.robot is not None
        end = self.robot.time + seconds
        while self.robot.time < end - 1e-9:
            yield
            self.servo()

    def follow(self, trajectory: JointTrajectory, guard: Guard | None = None) -> Steps:
        """Follow a trajectory to its end or a guard stop; returns the final MotionStatus."""
        assert self.robot is not None
        motion_id = self.robot.execute(trajectory, guard)
        while True:
            yield
            self.servo()
            snap = self.snap
            motion = snap.motion
            if motion.motion_id != motion_id or motion.state is MotionState.MOVING:
                continue
            if motion.state is not MotionState.DONE and np.max(np.abs(snap.qd)) > REST_SPEED:
                continue  # still ramping down after a stop
            if motion.state is MotionState.PROTECTIVE_STOP:
                raise StepFailedError(f"protective stop: {motion.reason}")
            return motion

    def move_joints(
        self,
        path: np.ndarray,
        speed_scale: float = 1.0,
        guard: Guard | None = None,
        smoothness: float = 1.0,
    ) -> Steps:
        """Follow a joint path from where the arm is commanded to be.

        ``smoothness`` below 1 scales the acceleration and (squared) the jerk limits down
        while keeping the speed: gentler on what the fingers carry.
        """
        assert self.robot is not None
        path = np.vstack([self.robot.commanded_q, np.atleast_2d(path)])
        trajectory = time_path(
            path,
            speed_scale=speed_scale,
            max_acceleration=np.asarray(MAX_ACCELERATION) * smoothness,
            max_jerk=np.asarray(MAX_JERK) * smoothness**2,
        )
        return (yield from self.follow(trajectory, guard))

    def move_line(
        self,
        model: CollisionModel,
        target: np.ndarray,
        speed_m_s: float,
        guard: Guard | None = None,
        gripper_width: float | None = None,
        what: str = "line",
    ) -> Steps:
        """A straight tool move (a (3,) displacement or a 4x4 pose) at about `speed_m_s`."""
        assert self.robot is not None
        width = self.snap.gripper_width + 0.004 if gripper_width is None else gripper_width
        q0 = self.robot.commanded_q
        line = straight_line(model, q0, target, step_m=0.01, gripper_width=width)
        if not line.ok:
            raise StepFailedError(f"{what}: {line.reason}")
        return (yield from self.follow(timed_line(line.path, model, speed_m_s), guard))

    def gripper(self, width: float, force: float | None = None, speed: float | None = None) -> Steps:
        """Command the fingers and wait until they stop moving (at the width or on an object)."""
        assert self.robot is not None
        self.robot.set_gripper(width, force, speed)
        still, last = 0, self.snap.gripper_width
        start = self.robot.time
        while still < 6 and self.robot.time - start < 3.0:
            yield
            w = self.snap.gripper_width
            still = still + 1 if abs(w - last) < 2e-4 else 0
            last = w


def timed_line(path: np.ndarray, model: CollisionModel, speed_m_s: float) -> PathTrajectory:
    """Time a Cartesian joint path so the tool moves at about `speed_m_s`."""
    return time_dense_path(path, speed_m_s, model.base_pose)

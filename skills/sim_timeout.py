"""A Timeout decorator on the simulation clock.

py_trees' own `Timeout` reads the wall clock, which is wrong in a simulation
that runs 30x faster than real time: this one reads the robot's clock.
"""

from __future__ import annotations

import py_trees
from py_trees.common import Status

from robots.robot import Robot


class SimTimeout(py_trees.decorators.Decorator):
    """FAILURE when the child runs longer than `duration_s` simulated seconds."""

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, duration_s: float) -> None:
        super().__init__(name=name, child=child)
        self.duration_s = duration_s
        self._robot: Robot | None = None
        self._start = 0.0

    def setup(self, **kwargs) -> None:
        self._robot = kwargs["robot"]

    def initialise(self) -> None:
        assert self._robot is not None, "setup(robot=...) first"
        self._start = self._robot.time

    def update(self) -> Status:
        assert self._robot is not None
        elapsed = self._robot.time - self._start
        if elapsed > self.duration_s:
            self.feedback_message = f"timed out after {elapsed:.1f} s (limit {self.duration_s:.1f} s)"
            if self.decorated.status == Status.RUNNING:
                self.decorated.stop(Status.INVALID)
            return Status.FAILURE
        self.feedback_message = self.decorated.feedback_message
        return self.decorated.status

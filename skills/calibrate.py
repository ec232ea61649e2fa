"""The Calibrate Skin behaviour: a window of pad samples at rest becomes the thresholds."""

from __future__ import annotations

import numpy as np
import py_trees
from py_trees.common import Access, Status

from robots.robot import Robot
from skills.skin_calibration import CalibrationParams, SkinCalibration


class CalibrateSkin(py_trees.behaviour.Behaviour):
    """Collects `samples` distinct pad readings while the arm rests, then writes a SkinCalibration.

    Writes: `calibration_key` (SkinCalibration).
    """

    def __init__(
        self,
        name: str = "Calibrate Skin",
        calibration_key: str = "/skin/calibration",
        params: CalibrationParams | None = None,
        max_wait_s: float = 2.0,
    ) -> None:
        super().__init__(name)
        self.params = params or CalibrationParams()
        self.max_wait_s = max_wait_s
        self.bb = self.attach_blackboard_client(name)
        self.bb.register_key("calibration", Access.WRITE, remap_to=calibration_key)
        self._robot: Robot | None = None
        self._samples: list[np.ndarray] = []
        self._start = 0.0

    def setup(self, **kwargs) -> None:
        self._robot = kwargs["robot"]

    def initialise(self) -> None:
        assert self._robot is not None, "setup(robot=...) first"
        self._samples = []
        self._start = self._robot.time

    def update(self) -> Status:
        assert self._robot is not None
        snap = self._robot.sense()
        if np.max(np.abs(snap.qd)) > 0.01:
            self.feedback_message = "waiting for the arm to rest"
            return Status.RUNNING
        if not self._samples or not np.array_equal(snap.pad_pressure, self._samples[-1]):
            self._samples.append(snap.pad_pressure.copy())
        if len(self._samples) < self.params.samples:
            if snap.time - self._start > self.max_wait_s:
                self.feedback_message = f"only {len(self._samples)} samples in {self.max_wait_s} s"
                return Status.FAILURE
            self.feedback_message = f"{len(self._samples)}/{self.params.samples} samples"
            return Status.RUNNING
        calibration = SkinCalibration.from_samples(np.array(self._samples), self.params)
        calibration.update(snap.time, snap.pad_pressure)
        self.bb.calibration = calibration
        self.feedback_message = (
            f"thresholds {calibration.threshold.min():.1f}-{calibration.threshold.max():.1f} Pa"
        )
        return Status.SUCCESS

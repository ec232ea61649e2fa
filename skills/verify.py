"""Grasp verification without ground truth: is something between the fingers, and did it come up?

The evidence, all sensed: the gripper width (above the empty width: the fingers
stopped on something), the gripper's own grip-detected flag (closing stopped short
of the command), the pressure on both finger pads, and the weight on the wrist.
A blind grasp has only the first two; a haptic one needs all that it can read.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from py_trees.common import Access

from robots.snapshot import Snapshot
from skills.grasp import GraspLog, Grip, vertical_load
from skills.grasp_motion import RobotProcedure, StepFailedError, Steps
from skills.grasp_state import finger_forces

EMPTY_WIDTH_M = 0.004  # the fingers closed on nothing stop about here


@dataclass(frozen=True)
class Verdict:
    held: bool
    reason: str


def verify_grip(
    snaps: list[Snapshot], grip: Grip, touch_n: float = 0.5, min_weight_n: float = 0.5
) -> Verdict:
    """Whether the grip holds an object, from a few readings after lifting."""
    snap = snaps[-1]
    if snap.gripper_width < EMPTY_WIDTH_M:
        return Verdict(False, f"fingers closed to {snap.gripper_width * 1000:.1f} mm: nothing between them")
    if not grip.haptic:
        if not snap.grip_detected:
            return Verdict(False, "the gripper reports no grip")
        return Verdict(True, f"grip detected at {snap.gripper_width * 100:.1f} cm")
    forces = finger_forces(snap.taxels, grip.rest)
    if float(np.min(forces)) < touch_n:
        return Verdict(False, f"a finger pad feels nothing ({np.round(forces, 1)} N)")
    weight = vertical_load([s.wrench[:3] for s in snaps])
    # The lift check weighed it over a longer still window: a light object (1 N) read over a
    # short one can fall below the threshold on the F/T noise alone while both pads still press.
    if weight < min_weight_n and grip.weight_n < min_weight_n:
        return Verdict(False, f"no weight on the wrist ({weight:.2f} N)")
    return Verdict(True, f"held: pads {np.round(forces, 1)} N, weight {weight:.2f} N")


class VerifyGrasp(RobotProcedure):
    """Object Held? Reads the grip and a short window of readings; counts held grasps in the log.

    Reads: grip. Writes: log (``held`` += 1 on success).
    """

    def __init__(
        self,
        name: str = "Object Held?",
        grip_key: str = "/grasp/grip",
        log_key: str = "/grasp/log",
        touch_n: float = 0.5,
        min_weight_n: float = 0.5,
        window: int = 10,
        calibration_key: str = "/skin/calibration",
    ) -> None:
        super().__init__(name, calibration_key)
        self.bb.register_key("grip", Access.READ, remap_to=grip_key)
        self.bb.register_key("log", Access.WRITE, remap_to=log_key)
        self.touch_n = touch_n
        self.min_weight_n = min_weight_n
        self.window = window

    def servo(self) -> None:
        grip = self.bb.get("grip") if self.bb.exists("grip") else None
        if grip is not None and grip.regulator is not None and grip.holding and self.robot is not None:
            _, width = grip.regulator.update(self.snap)
            self.robot.set_gripper(width, 25.0, 0.1)

    def steps(self) -> Steps:
        grip: Grip | None = self.bb.get("grip") if self.bb.exists("grip") else None
        if grip is None:
            raise StepFailedError("no grip to verify")
        snaps = []
        for _ in range(self.window):
            yield
            self.servo()
            snaps.append(self.snap)
        verdict = verify_grip(snaps, grip, self.touch_n, self.min_weight_n)
        if not verdict.held:
            raise StepFailedError(verdict.reason)
        log: GraspLog = self.bb.log if self.bb.exists("log") else GraspLog()
        log.held += 1
        log.note(snaps[-1].time, "grasp verified", detail=verdict.reason)
        self.bb.log = log
        self.feedback_message = verdict.reason

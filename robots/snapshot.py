"""What the robot senses at one instant: the only input a skill ever decides from."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np


class MotionState(Enum):
    """Where the arm's controller is with the last commanded motion."""

    IDLE = "idle"  # nothing commanded yet, or holding
    MOVING = "moving"
    DONE = "done"  # reached the end of the trajectory
    GUARD_STOP = "guard_stop"  # a guard asked for the stop (expected contact)
    PROTECTIVE_STOP = "protective_stop"  # a force no skill asked for stopped the arm


@dataclass(frozen=True)
class MotionStatus:
    state: MotionState = MotionState.IDLE
    reason: str = ""  # what tripped a guard or a protective stop
    motion_id: int = 0  # increments with every command, so a behaviour knows the status is its own
    tracking_error: float = 0.0  # largest joint tracking error seen during the motion (rad)
    stop_time: float | None = None  # sim time of the stop


def _frozen(a: np.ndarray) -> np.ndarray:
    """A read-only float array with these values; one that already is (and owns its data) is kept."""
    if type(a) is np.ndarray and a.dtype == np.float64 and not a.flags.writeable and a.base is None:
        return a  # the robot hands over fresh read-only arrays: copying them would change nothing
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class Snapshot:
    """An immutable reading of every sensor.

    Attributes:
        time: simulation time (s), the only clock.
        q, qd: arm joint positions (rad) and velocities (rad/s).
        pad_pressure: AIRSKIN pad pressures (Pa), pad 0 at the shoulder.
        taxels: fingertip grids (N), shape (2, rows, cols): left finger, right finger.
        wrench: wrist F/T (N, N m) in the sensor frame, gripper weight compensated; the mean of
            the raw samples over the last control period, as the sensor's driver reports it.
        gripper_width: distance between the finger pads (m).
        gripper_force: the grip force the gripper applies now (N).
        grip_detected: the fingers stopped on something before the commanded width.
        motion: the arm controller's status.
    """

    time: float
    q: np.ndarray
    qd: np.ndarray
    pad_pressure: np.ndarray
    taxels: np.ndarray
    wrench: np.ndarray
    gripper_width: float
    gripper_force: float
    grip_detected: bool
    motion: MotionStatus = field(default_factory=MotionStatus)

    def __post_init__(self) -> None:
        for name in ("q", "qd", "pad_pressure", "taxels", "wrench"):
            value = getattr(self, name)
            frozen = _frozen(value)
            if frozen is not value:  # the robot's arrays are kept as they are
                object.__setattr__(self, name, frozen)

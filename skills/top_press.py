"""Where a top pressed up on the gripper's soft bottom (pad 10), from the wrist's wrench.

The F/T sensor sits at the flange, 19 cm above pad 10's bottom: a top pressing at r with
force F gives the torque r x F, and r's lever down to the bottom turns any sideways force
(friction of the soft shell on a rim, the sensor's noise) into torque as well. Leaving that
term out put a top pressing 4 cm off the centre 8 cm off (seed 110's box), past the bottom's
edge, so the landing point was kept and the fingers came down onto the top. The force must
also be firm against the noise: a pad's first touch (1-2 N) places it to a few cm only, so
the gripper presses a few mm more and averages the wrench while still.
"""

from __future__ import annotations

import numpy as np

from robots import model as rm

BOTTOM_BELOW_SENSOR = rm.FT_THICKNESS + rm.GRIPPER_BODY_LENGTH + rm.GRIPPER_BOTTOM_PAD
"""The sensor's origin (the flange) to pad 10's bottom face, along the tool's z (m)."""
FINGER_END_BELOW_SENSOR = rm.FT_THICKNESS + rm.GRIPPER_BODY_LENGTH + rm.FINGER_LENGTH
"""... to the fingers' lower ends (a finger, not the bottom, met the top)."""
MIN_FORCE_N = 2.0  # below this the noise places the press nowhere in particular
RIM_M = 0.02  # a top's rim may press this far beyond the bottom's edge (the soft shell's side)
SIDE_FORCE_N = 1.0  # a press this firm tells at least the side it pressed on
SIDE_M = 0.008  # ... where it pressed at least this far off the middle


def pressed_point(
    wrench: np.ndarray, tcp: np.ndarray, depth: float = BOTTOM_BELOW_SENSOR
) -> np.ndarray | None:
    """The world (x, y) where a top pushed up on pad 10's bottom, or None if it cannot say.

    Args:
        wrench: (6,) force and torque on the tool in the sensor frame (z down the tool).
        tcp: the 4x4 world pose of the TCP (its axes are the sensor's, pointing down).
        depth: how far below the sensor the top pressed (the bottom's face, or a finger's end).
    """
    if -float(wrench[2]) < MIN_FORCE_N:
        return None
    local = _local(wrench, depth)
    half = np.array(rm.GRIPPER_BODY_SIZE[:2]) / 2 + rm.PAD_THICKNESS + RIM_M
    if np.any(np.abs(local) > half):
        return None
    return tcp[:2, 3] + tcp[:2, :2] @ local


def pressed_side(wrench: np.ndarray, depth: float = BOTTOM_BELOW_SENSOR) -> float | None:
    """To which side along the tool's x (across the finger pads) a top pressed: +1, -1, or None.

    The side holds where the place does not: a rim under the bottom's edge, pressed lightly
    (1.4 N) or with its friction levered by the depth, puts the point 3-7 cm short of the
    edge, on the right side (measured: a can 7 and 8 cm off the landing across the pads).
    """
    if -float(wrench[2]) < SIDE_FORCE_N:
        return None
    across = float(_local(wrench, depth)[0])
    return None if abs(across) < SIDE_M else float(np.sign(across))


def _local(wrench: np.ndarray, depth: float) -> np.ndarray:
    """Where on a plane `depth` below the sensor a push up produces the wrench (tool x, y)."""
    fx, fy, fz, tx, ty = (float(v) for v in np.asarray(wrench, dtype=float)[:5])
    # tau = r x F with r = (x, y, d): tau_x = y fz - d fy, tau_y = d fx - x fz.
    return np.array([(depth * fx - ty) / fz, (tx + depth * fy) / fz])

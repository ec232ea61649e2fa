"""Tool poses the skills ask for by name."""

from __future__ import annotations

import math

import numpy as np

from robots.kinematics import ik


def down_pose(xyz: tuple[float, float, float] | np.ndarray, closing_yaw: float) -> np.ndarray:
    """The tool (TCP) pose pointing down, the fingers closing along world yaw `closing_yaw`."""
    y = np.array([math.cos(closing_yaw), math.sin(closing_yaw), 0.0])
    z = np.array([0.0, 0.0, -1.0])
    pose = np.eye(4)
    pose[:3, 0] = np.cross(y, z)
    pose[:3, 1] = y
    pose[:3, 2] = z
    pose[:3, 3] = xyz
    return pose


def least_turn_yaw(
    xyz: tuple[float, float, float] | np.ndarray, closing_yaw: float, near: np.ndarray, base: np.ndarray
) -> float:
    """closing_yaw or its half turn, whichever the IK branch nearest `near` reaches with joint 6
    nearer near's: the two fingers are alike, so a straddle or a grasp along a line may have
    either one ahead, and need never turn the wrist by more than a quarter turn."""
    branches = ik(down_pose(xyz, closing_yaw), near, base=base)
    if len(branches) and abs(branches[0][5] - near[5]) > math.pi / 2:
        return math.remainder(closing_yaw + math.pi, 2 * math.pi)
    return closing_yaw

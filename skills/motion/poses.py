"""Tool poses the skills ask for by name."""

from __future__ import annotations

import math

import numpy as np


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

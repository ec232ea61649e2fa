"""World poses of the robot's links and skin pads from joint angles (no simulator).

Used where a skill needs to know where its own body is: for instance where on
the arm a pad that fired sits, to estimate the contact point.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from robots import model as rm
from robots.kinematics import dh_frames


def shape_pose(shape: rm.Shape) -> np.ndarray:
    """The 4x4 pose of a primitive in its link's frame (URDF rpy: fixed-axis x, y, z)."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", shape.rpy).as_matrix()
    T[:3, 3] = shape.xyz
    return T


_IDENTITY = np.eye(4)
_IDENTITY.setflags(write=False)


def _rz(angle: float) -> np.ndarray:
    """Rotation about z by `angle` (4x4), filled into a copy of the identity: building it from
    nested lists of numpy scalars cost more than the matrix product it feeds."""
    c, s = np.cos(angle), np.sin(angle)
    rz = _IDENTITY.copy()
    rz[0, 0], rz[0, 1] = c, -s
    rz[1, 0], rz[1, 1] = s, c
    return rz


def link_poses(q: np.ndarray, base: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """World frames of the arm links, the flange and the gripper body."""
    frames = dh_frames(q, base)
    poses = {name: frames[k] @ _rz(q[k]) for k, name in enumerate(rm.ARM_LINKS)}
    poses["flange"] = frames[6]
    body = frames[6].copy()
    body[:3, 3] += body[:3, 2] * rm.FT_THICKNESS
    poses["gripper_body"] = body
    return poses


_PAD_SHAPES = [(p.parent, shape_pose(p.shape)) for p in rm.MODEL.pads]  # fixed on their links


def pad_poses(q: np.ndarray, base: np.ndarray | None = None) -> list[np.ndarray]:
    """World pose of every pad's shape (for cylinders, z runs along the pad's axis)."""
    links = link_poses(q, base)
    return [links[parent] @ local for parent, local in _PAD_SHAPES]

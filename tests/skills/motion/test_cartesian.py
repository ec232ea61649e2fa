"""Straight-line tool moves: orientation held, target reached, stops with a reason."""

from __future__ import annotations

import numpy as np

from robots.kinematics import ik, tool_pose
from robots.model import HOME
from skills.motion.cartesian import linear_offset, straight_line
from skills.motion.collision import CollisionModel
from skills.motion.obstacles import BoxObstacle, default_workcell


def _down(x: float, y: float, z: float) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = np.diag([1.0, -1.0, -1.0])
    pose[:3, 3] = (x, y, z)
    return pose


def _above(model: CollisionModel, x: float, y: float, z: float) -> np.ndarray:
    return next(q for q in ik(_down(x, y, z), np.array(HOME)) if model.is_valid(q))


def test_descent_keeps_orientation_and_lands_on_target() -> None:
    model = CollisionModel(default_workcell())
    q = _above(model, 0.7, 0.1, 0.3)
    result = straight_line(model, q, (0.0, 0.0, -0.2))
    assert result.ok and result.reason is None and result.fraction == 1.0
    poses = np.array([tool_pose(p) for p in result.path])
    assert np.allclose(poses[:, :3, :3], poses[0, :3, :3], atol=1e-9)
    assert np.linalg.norm(poses[-1, :3, 3] - (0.7, 0.1, 0.1)) < 1e-4
    # on the line, 5 mm apart
    assert np.allclose(poses[:, 0, 3], 0.7, atol=1e-6) and np.allclose(poses[:, 1, 3], 0.1, atol=1e-6)
    assert len(result.path) == 41
    assert np.max(np.abs(np.diff(result.path, axis=0))) < 0.2


def test_pose_target_with_slerp() -> None:
    model = CollisionModel(default_workcell())
    q = _above(model, 0.6, -0.1, 0.3)
    target = _down(0.65, -0.1, 0.25)
    turn = np.array([[np.cos(0.4), -np.sin(0.4), 0], [np.sin(0.4), np.cos(0.4), 0], [0, 0, 1]])
    target[:3, :3] = turn @ target[:3, :3]
    result = straight_line(model, q, target, keep_orientation=False)
    assert result.ok
    assert np.allclose(tool_pose(result.path[-1]), target, atol=1e-6)


def test_line_through_an_obstacle_stops_with_a_reason() -> None:
    model = CollisionModel([*default_workcell(), BoxObstacle("cup", (0.7, 0.1, 0.05), (0.25, 0.25, 0.1))])
    q = _above(model, 0.7, 0.1, 0.35)
    result = linear_offset(model, q, (0.0, 0.0, -0.3))
    assert not result.ok
    assert result.reason.startswith("collision at ") and result.reason.endswith(" - cup")
    assert 0.3 < result.fraction < 0.9
    assert all(model.is_valid(p) for p in result.path)


def test_unreachable_line_stops() -> None:
    model = CollisionModel(default_workcell())
    q = _above(model, 0.9, 0.0, 0.3)
    result = linear_offset(model, q, (1.0, 0.0, 0.0))
    assert not result.ok and "of the line" in result.reason
    assert result.reason.startswith(("unreachable at", "IK branch jump at"))
    reached = tool_pose(result.path[-1])[0, 3]
    assert 1.0 < reached < 1.9

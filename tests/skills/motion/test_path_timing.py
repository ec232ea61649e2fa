"""Dense tool lines are timed at the speed asked for, within the joint limits, on the line."""

import numpy as np
import pytest

from robots.kinematics import ik_closest, tool_pose
from robots.model import MAX_ACCELERATION, MAX_VELOCITY
from skills.grasp_plan import down_pose, reference_q
from skills.motion.cartesian import straight_line
from skills.motion.collision import CollisionModel
from skills.motion.path_timing import time_dense_path
from skills.motion.timing import time_path


def _line(xy, z, drop):
    q = ik_closest(down_pose((*xy, z), 0.3), reference_q(xy))
    line = straight_line(CollisionModel([]), q, np.array([0.0, 0.0, -drop]), step_m=0.01)
    assert line.ok
    return line.path


@pytest.mark.parametrize(("xy", "drop", "speed"), [((-0.1, 0.8), 0.3, 0.3), ((0.7, 0.0), 0.15, 0.08)])
def test_a_tool_line_takes_about_its_length_over_the_speed(xy, drop, speed):
    path = _line(xy, 0.5, drop)
    trajectory = time_dense_path(path, speed)
    ideal = drop / speed
    assert ideal < trajectory.duration < ideal + 0.5  # the ramps: under half a second
    assert trajectory.duration < 0.6 * time_path(path).duration or speed < 0.1  # the old cap


@pytest.mark.parametrize(
    ("xy", "z", "drop", "speed"),
    [
        ((0.5, -0.3), 0.45, 0.3, 0.4),
        # Out of the bin, up, as fast as the ramps allow: its shoulder's bend is the limit.
        ((-0.1, 0.865), 0.3, -0.3, 1.0),
        ((0.67, -0.15), 0.448, -0.35, 0.35),  # a lift to the carry height
        ((0.9, 0.35), 0.5, 0.1, 0.05),
    ],
)
def test_the_timed_line_stays_on_the_line_within_the_limits_and_ends_at_rest(xy, z, drop, speed):
    path = _line(xy, z, drop)
    trajectory = time_dense_path(path, speed)
    times = np.linspace(0.0, trajectory.duration, 600)
    qs, qds = trajectory.sample_many(times)
    assert np.allclose(qs[0], path[0]) and np.allclose(qs[-1], path[-1], atol=1e-9)
    assert np.allclose(qds[0], 0.0) and np.allclose(qds[-1], 0.0)
    assert np.all(np.abs(qds) <= np.asarray(MAX_VELOCITY) + 1e-9)
    accelerations = np.diff(qds, axis=0) / np.diff(times)[:, None]
    assert np.all(np.abs(accelerations) <= 1.05 * np.asarray(MAX_ACCELERATION))
    start, end = tool_pose(path[0])[:3, 3], tool_pose(path[-1])[:3, 3]
    axis = (end - start) / np.linalg.norm(end - start)
    for q in qs:
        p = tool_pose(q)[:3, 3] - start
        assert np.linalg.norm(p - axis * (p @ axis)) < 0.001  # off the line by under a millimetre
    speeds = np.linalg.norm(np.diff([tool_pose(q)[:3, 3] for q in qs], axis=0), axis=1) / np.diff(times)
    assert speeds.max() < speed * 1.05


def test_a_path_that_does_not_move_is_a_hold():
    q = np.array([0.1, -1.2, 1.5, -1.9, -1.57, 0.0])
    trajectory = time_dense_path(np.array([q, q]), 0.2)
    assert trajectory.duration == 0.0
    held, rate = trajectory.sample(1.0)
    assert np.allclose(held, q) and np.allclose(rate, 0.0)

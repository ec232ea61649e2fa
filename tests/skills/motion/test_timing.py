"""Ruckig timing: limits, rest at the ends, time optimality, via points that do not stop."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from robots.model import HOME, MAX_ACCELERATION, MAX_VELOCITY
from skills.motion.timing import JointTrajectory, time_optimal_duration, time_path

VMAX = np.array(MAX_VELOCITY)
EPS = 1e-9


def _random_paths(seed: int, count: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    paths = []
    for k in range(count):
        n = int(rng.integers(2, 12))
        step = float(rng.choice([0.02, 0.2, 0.8]))
        if k % 2:  # straight-ish with noise: the case where vias should not stop
            pts = np.linspace(0, 1, n)[:, None] * rng.uniform(-2, 2, 6) + rng.normal(0, step * 0.1, (n, 6))
        else:
            pts = np.cumsum(rng.normal(0, step, (n, 6)), axis=0)
        paths.append(np.asarray(HOME) + pts)
    return paths


def _dense(traj: JointTrajectory, count: int = 1500) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    times = np.linspace(0.0, traj.duration, count)
    pos, vel = traj.sample_many(times)
    return times, pos, vel


@pytest.mark.parametrize("scale", [1.0, 0.3])
def test_within_velocity_and_acceleration_limits(scale: float) -> None:
    for path in _random_paths(1, 60):
        traj = time_path(path, speed_scale=scale)
        times, _, vel = _dense(traj)
        assert np.all(np.abs(vel) <= VMAX * scale + EPS)
        # finite differences of the velocity: acceleration within limits (plus sampling slack)
        acc = np.diff(vel, axis=0) / np.diff(times)[:, None]
        assert np.all(np.abs(acc) <= np.array(MAX_ACCELERATION) * scale * 1.01 + 1e-6)


def test_rest_at_the_ends_and_through_every_waypoint() -> None:
    for path in _random_paths(2, 40):
        traj = time_path(path)
        q0, v0 = traj.sample(0.0)
        q1, v1 = traj.sample(traj.duration)
        assert np.allclose(q0, path[0], atol=1e-9) and np.allclose(v0, 0.0, atol=1e-9)
        assert np.allclose(q1, path[-1], atol=1e-9) and np.allclose(v1, 0.0, atol=1e-9)
        # clamped outside [0, duration]
        assert np.allclose(traj.sample(-1.0)[0], path[0]) and np.allclose(traj.sample(1e3)[0], path[-1])
        for t, w in zip(traj.waypoint_times, traj.waypoints, strict=True):
            assert np.allclose(traj.sample(t)[0], w, atol=1e-7)


def test_no_overshoot_each_joint_stays_between_its_waypoints() -> None:
    for path in _random_paths(3, 40):
        traj = time_path(path)
        times, pos, _ = _dense(traj, 3000)
        ends = np.asarray(traj.waypoint_times)
        wp = traj.waypoints
        seg = np.clip(np.searchsorted(ends, times, side="right") - 1, 0, len(wp) - 2)
        lo = np.minimum(wp[seg], wp[seg + 1]) - 1e-7
        hi = np.maximum(wp[seg], wp[seg + 1]) + 1e-7
        assert np.all((pos >= lo) & (pos <= hi))


def test_each_segment_keeps_within_its_own_limits() -> None:
    rng = np.random.default_rng(7)
    for path in _random_paths(4, 40):
        n = len(path) - 1
        rows = rng.choice([0.1, 0.4, 1.0], size=n)[:, None]
        traj = time_path(path, max_velocity=VMAX * rows, max_acceleration=np.array(MAX_ACCELERATION) * rows)
        times, _, vel = _dense(traj, 3000)
        # Each kept segment spans given ones (waypoints on a straight line are dropped): the
        # least of their limits holds all along it.
        kept = [int(np.flatnonzero(np.all(np.isclose(path, w, atol=0.0), axis=1))[0]) for w in traj.waypoints]
        ends = np.asarray(traj.waypoint_times)
        seg = np.clip(np.searchsorted(ends, times, side="right") - 1, 0, len(kept) - 2)
        least = np.array([rows[a:b].min() for a, b in itertools.pairwise(kept)])
        assert np.all(np.abs(vel) <= VMAX * least[seg][:, None] + EPS)
        q1, v1 = traj.sample(traj.duration)
        assert np.allclose(q1, path[-1], atol=1e-9) and np.allclose(v1, 0.0, atol=1e-9)
        # Never slower than the whole path at its slowest segment's pace, never faster than at
        # the fastest's.
        slowest = time_path(
            path, max_velocity=VMAX * rows.min(), max_acceleration=np.array(MAX_ACCELERATION) * rows.min()
        )
        fastest = time_path(
            path, max_velocity=VMAX * rows.max(), max_acceleration=np.array(MAX_ACCELERATION) * rows.max()
        )
        assert fastest.duration - 1e-9 <= traj.duration <= slowest.duration + 1e-9


def test_the_same_limits_on_every_segment_time_a_path_as_one_row_does() -> None:
    for path in _random_paths(5, 20):
        rows = np.tile(VMAX * 0.5, (len(path) - 1, 1))
        assert (
            time_path(path, max_velocity=rows).duration == time_path(path, max_velocity=VMAX * 0.5).duration
        )


def test_straight_move_duration_is_the_analytic_time_optimum() -> None:
    rng = np.random.default_rng(4)
    for _ in range(50):
        a = rng.uniform(-3, 3, 6)
        b = a + rng.uniform(-3, 3, 6) * rng.choice([0.001, 0.05, 1.0])
        traj = time_path(np.array([a, b]))
        assert traj.duration == pytest.approx(time_optimal_duration(a, b), rel=1e-6, abs=1e-9)


def test_slow_move_takes_longer() -> None:
    a, b = np.zeros(6), np.full(6, 1.0)
    slow = time_path([a, b], speed_scale=0.25)
    assert slow.duration > 2 * time_path([a, b]).duration
    assert slow.duration == pytest.approx(time_optimal_duration(a, b, speed_scale=0.25))


def test_via_points_do_not_stop() -> None:
    a = np.asarray(HOME)
    direction = np.array([1.0, 0.3, -0.5, 0.2, 0.1, -0.4])
    bend = np.array([0.05, -0.03, 0.02, 0.0, 0.04, 0.01])
    path = np.array([a, a + 0.5 * direction + bend, a + direction - bend, a + 1.5 * direction])
    traj = time_path(path)
    for t in traj.waypoint_times[1:-1]:
        _, vel = traj.sample(t)
        assert np.linalg.norm(vel) > 0.3
    stop_everywhere = sum(time_optimal_duration(p, q) for p, q in itertools.pairwise(path))
    assert traj.duration < 0.8 * stop_everywhere
    # an interpolated straight path is timed as the one straight move
    line = np.linspace(0, 1, 30)[:, None] * direction + a
    assert time_path(line).duration == pytest.approx(time_optimal_duration(a, a + direction))


def test_immutable() -> None:
    traj = time_path([np.zeros(6), np.ones(6)])
    with pytest.raises(ValueError):
        traj.waypoints[0, 0] = 1.0
    with pytest.raises(AttributeError):
        traj.duration = 3.0  # type: ignore[misc]
    assert np.allclose(traj.start, 0.0) and np.allclose(traj.end, 1.0)


def test_degenerate_paths() -> None:
    q = np.asarray(HOME)
    for path in ([q], [q, q], [q, q, q]):
        traj = time_path(path)
        assert traj.duration == 0.0
        assert np.allclose(traj.sample(0.5)[0], q)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"max_velocity": (1.0, -1.0, 1.0, 1.0, 1.0, 1.0)},
        {"max_acceleration": (1.0,) * 5},
        {"max_jerk": (float("nan"),) * 6},
        {"max_velocity": np.ones((3, 6))},  # a row per segment: the path has one
        {"speed_scale": 0.0},
        {"speed_scale": 1.5},
    ],
)
def test_bad_limits_raise_clearly(kwargs: dict) -> None:
    with pytest.raises(ValueError, match=r"max_|speed_scale"):
        time_path([np.zeros(6), np.ones(6)], **kwargs)


def test_bad_waypoints_raise() -> None:
    with pytest.raises(ValueError, match="waypoints"):
        time_path(np.zeros((3, 5)))

"""Jerk-limited time parameterization of joint paths with Ruckig (community version).

The community Ruckig has no offline intermediate waypoints, so a path of n waypoints is
timed as n - 1 chained Ruckig segments: rest at the two ends, and at every interior
waypoint a via velocity chosen here so the arm does not stop there.

The via velocity of a joint is zero where that joint reverses (its displacement changes
sign), otherwise the smaller of the two neighbouring segments' velocity-limited slopes,
scaled down so that every joint can reach it from the previous via and slow down to
the next one within the segment between (forward and backward passes with
jerk-limited speed changes, at zero acceleration at every via). Where a timed segment
still overshoots (a joint leaves the interval between the segment's two waypoints,
read from Ruckig's exact position extrema), the via velocities at its ends are
halved, and finally zeroed, and the touched segments re-timed; the same happens to a
segment that synchronization stretched far beyond what its slowest joint needs. The
result is never slower than stopping at every waypoint. So every joint is
monotonic between waypoints: the timed motion passes exactly through every waypoint
and stays inside the axis-aligned joint box of every path segment; corners are
rounded only within that box. Callers that checked the polyline for collisions and care about corners
should sample the trajectory (`JointTrajectory.sample_many`).
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections.abc import Sequence

import numpy as np
from ruckig import InputParameter, Result, Ruckig, RuckigError, Trajectory

from robots.model import MAX_ACCELERATION, MAX_JERK, MAX_VELOCITY

DOF = 6
_OTG = Ruckig(DOF)  # stateless for offline calculation; reusing it saves an allocation per call
_OVERSHOOT_TOL = 1e-9  # rad
_SAME_TOL = 1e-9  # rad: waypoints closer than this to a straight segment lie on it
_OVERSHOOT_ROUNDS = 6  # halvings of the via velocities before stopping at a waypoint
# A synchronized segment much longer than its slowest joint alone needs means some joint
# could not take that duration monotonically (a blocked interval): its vias are too fast.
_BLOCKED_RATIO = 1.1


class TimedPath:
    """What every timed joint path has: its waypoints, read-only, and where it starts and ends."""

    __slots__ = ("_waypoints",)

    def __init__(self, waypoints: np.ndarray) -> None:
        self._waypoints = waypoints
        self._waypoints.setflags(write=False)

    @property
    def waypoints(self) -> np.ndarray:
        """The waypoints the trajectory passes through, (n, 6), read-only."""
        return self._waypoints

    @property
    def start(self) -> np.ndarray:
        """Joint positions at t = 0 (rad)."""
        return self._waypoints[0]

    @property
    def end(self) -> np.ndarray:
        """Joint positions at t = duration (rad)."""
        return self._waypoints[-1]


class JointTrajectory(TimedPath):
    """A timed joint trajectory: chained Ruckig segments through the waypoints.

    Immutable: the waypoints are a read-only array and nothing changes after timing.
    """

    __slots__ = ("_durations", "_segments", "_starts")

    def __init__(self, waypoints: np.ndarray, segments: Sequence[Trajectory]) -> None:
        super().__init__(waypoints)
        self._segments = tuple(segments)
        self._durations = tuple(float(s.duration) for s in self._segments)
        starts = [0.0]
        for d in self._durations:
            starts.append(starts[-1] + d)
        self._starts = tuple(starts)

    @property
    def duration(self) -> float:
        """Total duration (s)."""
        return self._starts[-1]

    @property
    def waypoint_times(self) -> tuple[float, ...]:
        """The time (s) at which the trajectory passes each waypoint."""
        return self._starts

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions (rad) and velocities (rad/s) at time t, clamped to [0, duration]."""
        if not self._segments:
            return self._waypoints[0].copy(), np.zeros(DOF)
        t = min(max(t, 0.0), self.duration)
        k = min(bisect.bisect_right(self._starts, t) - 1, len(self._segments) - 1)
        pos, vel, _ = self._segments[k].at_time(t - self._starts[k])
        return np.array(pos), np.array(vel)

    def sample_many(self, times: Sequence[float] | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions and velocities at many times: two (len(times), 6) arrays."""
        samples = [self.sample(float(t)) for t in times]
        return np.array([s[0] for s in samples]), np.array([s[1] for s in samples])

    def __repr__(self) -> str:
        return f"JointTrajectory(waypoints={len(self._waypoints)}, duration={self.duration:.3f} s)"


def _limits(name: str, values: Sequence[float] | np.ndarray, segments: int | None = None) -> np.ndarray:
    """Limits as given: (6,), or with `segments`, also one row per segment, (segments, 6)."""
    arr = np.asarray(values, dtype=float)
    shapes = [(DOF,)] if segments is None else [(DOF,), (segments, DOF)]
    if arr.shape not in shapes or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        rows = "" if segments is None else f" or ({segments}, {DOF}) of them"
        what = f"{DOF} positive finite values{rows}"
        raise ValueError(f"{name} must be {what}, got {values!r}")
    return arr


def _reachable_speed(v0: np.ndarray, distance: np.ndarray, acc: np.ndarray, jerk: np.ndarray) -> np.ndarray:
    """Per joint: the highest speed reachable from speed v0 within distance, both at zero acceleration.

    A jerk-limited speed change by dv averages (v0 + v1) / 2 over dv/a + a/j when dv
    reaches the acceleration limit (dv >= a^2/j), else over 2 sqrt(dv/j). By symmetry
    it is also the highest speed from which the joint can slow to v0 within distance.
    """
    knee = acc**2 / jerk
    # dv >= knee: (2 v0 + dv)(dv/a + a/j) = 2 d, a quadratic in dv.
    b = 2 * v0 / acc + acc / jerk
    c = 2 * v0 * acc / jerk - 2 * distance
    dv_long = acc / 2 * (-b + np.sqrt(np.maximum(b * b - 4 * c / acc, 0.0)))
    # dv < knee: with x = sqrt(dv/j), j x^3 + 2 v0 x - d = 0, a depressed cubic (Cardano).
    p, q = 2 * v0 / jerk, -distance / jerk
    root = np.sqrt(q * q / 4 + p**3 / 27)
    x = np.cbrt(-q / 2 + root) + np.cbrt(-q / 2 - root)
    dv_short = jerk * x * x
    long = distance >= (2 * v0 + knee) * acc / jerk
    return v0 + np.where(long, dv_long, dv_short)


def _via_velocities(points: np.ndarray, vmax: np.ndarray, amax: np.ndarray, jmax: np.ndarray) -> np.ndarray:
    """Via velocities (n, 6), zero at both ends; the limits are per segment, (n - 1, 6).

    Direction: per joint the smaller of the two neighbouring velocity-limited slopes,
    zero where the joint reverses. Magnitude: that vector scaled down at each via so
    every joint can reach it from the previous via and slow to the next one within
    the segment between (forward and backward passes, as in time-optimal path
    parameterization, with jerk-limited speed changes).
    """
    deltas = np.diff(points, axis=0)  # (n-1, 6)
    seg_time = np.max(np.abs(deltas) / vmax, axis=1, keepdims=True)
    slopes = deltas / np.maximum(seg_time, 1e-12)
    before, after = slopes[:-1], slopes[1:]
    same_sign = np.sign(before) * np.sign(after) > 0
    speed = np.minimum(np.minimum(np.abs(before), np.abs(after)), np.minimum(vmax[:-1], vmax[1:]))
    direction = np.zeros_like(points)
    direction[1:-1] = np.where(same_sign, speed, 0.0)
    dist = np.abs(deltas)
    scale = np.ones(len(points))
    moving = direction > 0

    def limit(i: int, neighbour: int, segment: int) -> None:
        if not moving[i].any():
            return
        v0 = scale[neighbour] * direction[neighbour]
        reach = _reachable_speed(v0, dist[segment], amax[segment], jmax[segment])
        scale[i] = min(scale[i], float(np.min(reach[moving[i]] / direction[i][moving[i]])))

    for _ in range(2):  # a second sweep settles what the backward pass changed
        for i in range(1, len(points) - 1):
            limit(i, i - 1, i - 1)
        for i in range(len(points) - 2, 0, -1):
            limit(i, i + 1, i)
    direction[1:-1] *= np.sign(before)
    return direction * scale[:, None]


def _blocked(traj: Trajectory) -> bool:
    return traj.duration > _BLOCKED_RATIO * max(traj.independent_min_durations)


def _overshoots(traj: Trajectory, a: np.ndarray, b: np.ndarray) -> bool:
    """Does any joint leave the interval between the segment's two waypoints?"""
    lo, hi = np.minimum(a, b) - _OVERSHOOT_TOL, np.maximum(a, b) + _OVERSHOOT_TOL
    ext = traj.position_extrema
    return any(ext[j].min < lo[j] or ext[j].max > hi[j] for j in range(DOF))


def _drop_redundant(points: np.ndarray) -> np.ndarray:
    """The indices of the waypoints to keep: not repeated, nor on the straight segment between
    their neighbours.

    Both change nothing geometrically, and every via costs time (the acceleration is
    zero there), so an interpolated straight path is timed as one straight move.
    """
    moved = np.flatnonzero(np.any(np.abs(np.diff(points, axis=0)) > _SAME_TOL, axis=1)) + 1
    index = np.concatenate(([0], moved))
    if len(index) == 1:
        return index
    kept = [0]
    for k in range(1, len(index) - 1):
        chord = points[index[k + 1]] - points[index[kept[-1]]]
        offset = points[index[k]] - points[index[kept[-1]]]
        length2 = float(chord @ chord)
        t = float(offset @ chord) / length2 if length2 > 0.0 else -1.0
        if not (0.0 < t < 1.0 and np.max(np.abs(offset - t * chord)) < _SAME_TOL):
            kept.append(k)
    kept.append(len(index) - 1)
    return index[kept]


def _per_kept_segment(limits: np.ndarray, kept: np.ndarray) -> np.ndarray:
    """A kept segment spans the given ones between its waypoints: the least of their limits."""
    if limits.ndim == 1:
        return np.tile(limits, (max(len(kept) - 1, 1), 1))
    if len(kept) == 1:
        return limits[:1]
    return np.array([limits[a:b].min(axis=0) for a, b in itertools.pairwise(kept)])


def time_path(
    waypoints: np.ndarray | Sequence[Sequence[float]],
    speed_scale: float = 1.0,
    max_velocity: Sequence[float] | np.ndarray = MAX_VELOCITY,
    max_acceleration: Sequence[float] | np.ndarray = MAX_ACCELERATION,
    max_jerk: Sequence[float] | np.ndarray = MAX_JERK,
) -> JointTrajectory:
    """Time a joint path rest to rest, through every waypoint, within the limits.

    Args:
        waypoints: (n, 6) joint positions (rad), n >= 1; repeated waypoints and those
            on the straight segment between their neighbours are dropped (the
            trajectory's ``waypoints`` are the ones kept).
        speed_scale: in (0, 1]; scales the velocity, acceleration and jerk limits alike,
            so a slow move keeps the full-speed ramp times (v/a, a/j) and its stopping
            distance shrinks in proportion to the scale.
        max_velocity: rad/s per joint (the UR10e datasheet by default), or a row per path
            segment, (n - 1, 6): each segment within its own (a path whose pieces differ in
            what limits them, such as a wrist turn that swings the tool, need not cross all
            of them at its slowest piece's pace). A via velocity stays within both segments'.
        max_acceleration: rad/s^2 per joint, or a row per segment.
        max_jerk: rad/s^3 per joint, or a row per segment.

    Returns:
        The trajectory; two waypoints give the time-optimal synchronized Ruckig move.

    Raises:
        ValueError: bad waypoints, limits or speed scale.
    """
    if not 0.0 < float(speed_scale) <= 1.0:
        raise ValueError(f"speed_scale must be in (0, 1], got {speed_scale!r}")
    points = np.array(waypoints, dtype=float)
    if points.ndim != 2 or points.shape[1] != DOF or len(points) < 1 or not np.all(np.isfinite(points)):
        raise ValueError(f"waypoints must be a finite (n, {DOF}) array with n >= 1, got shape {points.shape}")
    segments = max(len(points) - 1, 1)
    limits = [
        _limits(name, values, segments) * speed_scale
        for name, values in (
            ("max_velocity", max_velocity),
            ("max_acceleration", max_acceleration),
            ("max_jerk", max_jerk),
        )
    ]
    kept = _drop_redundant(points) if len(points) > 2 else np.arange(len(points))
    points = points[kept]
    vmax, amax, jmax = (_per_kept_segment(limit, kept) for limit in limits)
    if len(points) == 1:
        points = np.vstack([points, points])

    inp = InputParameter(DOF)

    def calculate(k: int, v0: np.ndarray, v1: np.ndarray) -> Trajectory:
        inp.max_velocity = vmax[k].tolist()
        inp.max_acceleration = amax[k].tolist()
        inp.max_jerk = jmax[k].tolist()
        inp.current_position = points[k].tolist()
        inp.current_velocity = v0.tolist()
        inp.target_position = points[k + 1].tolist()
        inp.target_velocity = v1.tolist()
        traj = Trajectory(DOF)
        try:
            result = _OTG.calculate(inp, traj)
        except RuckigError as err:  # limits were checked: this is a genuine failure
            raise ValueError(f"ruckig failed on segment {k}: {err}") from err
        if result not in (Result.Working, Result.Finished):
            raise ValueError(f"ruckig failed on segment {k}: {result}")
        return traj

    if len(points) == 2:
        return JointTrajectory(points, [calculate(0, np.zeros(DOF), np.zeros(DOF))])

    # The via velocities make a monotonic profile possible joint by joint, but Ruckig's
    # synchronization can still make a joint overshoot a waypoint or stretch a segment
    # (a blocked interval). Halve the via velocities at the ends of any such segment
    # and re-time what changed; after a few rounds stop at its waypoints.
    velocities = _via_velocities(points, vmax, amax, jmax)
    segments = [calculate(k, velocities[k], velocities[k + 1]) for k in range(len(points) - 1)]
    for attempt in range(_OVERSHOOT_ROUNDS + 1):
        dirty = set()
        for k, traj in enumerate(segments):
            if _overshoots(traj, points[k], points[k + 1]) or _blocked(traj):
                factor = 0.0 if attempt >= _OVERSHOOT_ROUNDS - 1 else 0.5
                velocities[k] *= factor
                velocities[k + 1] *= factor
                dirty.update((k - 1, k, k + 1))
        if not dirty:
            break
        for k in sorted(dirty):
            if 0 <= k < len(segments):
                segments[k] = calculate(k, velocities[k], velocities[k + 1])
    total = sum(traj.duration for traj in segments)
    stop_everywhere = sum(
        time_optimal_duration(points[k], points[k + 1], 1.0, vmax[k], amax[k], jmax[k])
        for k in range(len(segments))
    )
    if total > stop_everywhere:  # rare: never be slower than stopping at every waypoint
        zero = np.zeros(DOF)
        segments = [calculate(k, zero, zero) for k in range(len(segments))]
    return JointTrajectory(points, segments)


def time_optimal_duration(
    start: Sequence[float],
    end: Sequence[float],
    speed_scale: float = 1.0,
    max_velocity: Sequence[float] = MAX_VELOCITY,
    max_acceleration: Sequence[float] = MAX_ACCELERATION,
    max_jerk: Sequence[float] = MAX_JERK,
) -> float:
    """Analytic time-optimal rest-to-rest duration (s) of the straight joint move start -> end.

    The slowest joint sets it: per joint the jerk-limited profile with or without an
    acceleration plateau and with or without a cruise at full speed.
    """
    vmax = _limits("max_velocity", max_velocity) * speed_scale
    amax = _limits("max_acceleration", max_acceleration) * speed_scale
    jmax = _limits("max_jerk", max_jerk) * speed_scale
    best = 0.0
    for d, v, a, j in zip(np.abs(np.subtract(end, start, dtype=float)), vmax, amax, jmax, strict=True):
        if d == 0.0:
            continue
        knee = a * a / j  # the speed at which the acceleration limit is first reached
        if v >= knee and d >= v * (v / a + a / j):  # full speed with acceleration plateaus
            t = d / v + v / a + a / j
        elif v < knee and d >= 2 * v * math.sqrt(v / j):  # full speed, no plateau
            t = d / v + 2 * math.sqrt(v / j)
        else:  # a triangle in velocity: peak speed below v
            peak = (-knee + math.sqrt(knee * knee + 4 * a * d)) / 2  # with acceleration plateaus
            t = 2 * (peak / a + a / j) if peak >= knee else 4 * (d / (2 * j)) ** (1 / 3)
        best = max(best, t)
    return best

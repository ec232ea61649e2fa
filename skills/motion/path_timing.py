"""Timing a dense joint path (a straight tool line) at a wanted tool speed.

`time_path` times a path through its waypoints with chained Ruckig segments that
keep every joint monotonic between waypoints: right for a few waypoints, but a
Cartesian line sampled every centimetre has joints that turn back along it, and
those segments stop at their waypoints, which caps a line at a few cm/s whatever
the speed asked for (a 30 cm line at 0.3 m/s took 4.2 s). Here the path is one
smooth curve instead: a cubic spline through the waypoints over their arc length,
followed with a speed profile that ramps up and down with raised-cosine
accelerations (no jumps in acceleration) and cruises at the wanted tool speed,
limited so that no joint exceeds its velocity or acceleration limit anywhere.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.interpolate import CubicSpline

from robots.kinematics import fk
from robots.model import MAX_ACCELERATION, MAX_VELOCITY, TOOL_OFFSET
from skills.motion.timing import TimedPath

MIN_RAMP_S = 0.08  # the shortest speed-up or slow-down (s)
PROFILE_CANDIDATES = 40  # cruise speeds tried, up to the limit


class PathTrajectory(TimedPath):
    """A joint path followed along its arc length: ``sample(t)`` -> (q, qd), like `JointTrajectory`."""

    __slots__ = ("_length", "_ramp", "_speed", "_spline", "duration")

    def __init__(self, waypoints: np.ndarray, spline: CubicSpline | None, speed: float, ramp: float) -> None:
        super().__init__(waypoints)
        self._spline = spline
        self._length = float(spline.x[-1]) if spline is not None else 0.0
        self._speed, self._ramp = speed, ramp
        self.duration = self._length / speed + ramp if spline is not None and speed > 0 else 0.0

    def _progress(self, t: float) -> tuple[float, float]:
        """Arc length and its rate at time t: raised-cosine ramps around a cruise."""
        v, ramp, total = self._speed, self._ramp, self.duration
        t = min(max(t, 0.0), total)
        if t < ramp:
            return 0.5 * v * (t - ramp / math.pi * math.sin(math.pi * t / ramp)), 0.5 * v * (
                1 - math.cos(math.pi * t / ramp)
            )
        if t > total - ramp:
            r = total - t
            s = self._length - 0.5 * v * (r - ramp / math.pi * math.sin(math.pi * r / ramp))
            return s, 0.5 * v * (1 - math.cos(math.pi * r / ramp))
        return 0.5 * v * ramp + v * (t - ramp), v

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        if self._spline is None:
            return self._waypoints[-1].copy(), np.zeros(self._waypoints.shape[1])
        s, rate = self._progress(t)
        return self._spline(s), self._spline(s, 1) * rate

    def sample_many(self, times: Sequence[float] | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        samples = [self.sample(float(t)) for t in times]
        return np.array([q for q, _ in samples]), np.array([qd for _, qd in samples])


def time_dense_path(
    path: np.ndarray,
    tool_speed_m_s: float,
    base: np.ndarray | None = None,
    tool_offset: float = TOOL_OFFSET,
    max_velocity: Sequence[float] = MAX_VELOCITY,
    max_acceleration: Sequence[float] = MAX_ACCELERATION,
) -> PathTrajectory:
    """Follow a dense joint path (rest to rest) with the tool at about `tool_speed_m_s`.

    Raises ValueError for a speed that is not positive or a path that is not (n, 6).
    """
    if tool_speed_m_s <= 0:
        raise ValueError(f"tool speed must be positive, got {tool_speed_m_s!r}")
    points = np.array(path, dtype=float)
    if points.ndim != 2 or points.shape[1] != 6 or len(points) < 1:
        raise ValueError(f"path must be an (n, 6) array, got shape {points.shape}")
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    keep = np.concatenate([[True], steps > 1e-9])
    points = points[keep]
    if len(points) < 2:
        return PathTrajectory(points, None, 0.0, 0.0)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    spline = CubicSpline(s, points, bc_type="natural")  # two points: a straight joint line
    # Tool metres per unit of arc length, from the waypoints' tool positions.
    tool = np.array([fk(q, tool_offset, base)[:3, 3] for q in points])
    tool_rate = np.linalg.norm(np.diff(tool, axis=0), axis=1) / np.diff(s)
    dense = np.linspace(0.0, s[-1], max(8, 4 * len(points)))
    slope = np.abs(spline(dense, 1))  # rad per unit arc length, per joint
    bend = np.abs(spline(dense, 2))
    vmax, amax = np.asarray(max_velocity, float), np.asarray(max_acceleration, float)
    speed = min(
        tool_speed_m_s / max(float(tool_rate.max()), 1e-9),
        float(np.min(vmax / np.maximum(slope.max(axis=0), 1e-9))),
    )
    speed, ramp = _fastest_profile(float(s[-1]), speed, slope.max(axis=0), bend.max(axis=0), amax)
    return PathTrajectory(points, spline, speed, ramp)


def _fastest_profile(
    length: float, v_max: float, slope: np.ndarray, bend: np.ndarray, amax: np.ndarray
) -> tuple[float, float]:
    """The cruise speed and ramp time (arc length units) that follow the path soonest.

    A joint's acceleration is q'' v^2 on the path's bends plus q' s'' on the ramps: what the
    cruise speed leaves of each joint's limit the ramps may take. Split half and half, a
    retreat out of the bin (its shoulder's bend the limit) cruised at a third of what its
    ramps allowed, and spent most of its time ramping.
    """

    def timed(v: float) -> tuple[float, float, float] | None:
        room = amax - v * v * bend
        if np.any(room <= 0.0):
            return None
        accel = float(np.min(room / np.maximum(slope, 1e-9)))
        # A raised-cosine ramp to speed v over time T peaks at pi v / (2 T).
        ramp = max(MIN_RAMP_S, math.pi * v / (2 * accel))
        if v * ramp > length:  # too short to cruise: slower, so both ramps fit
            v = length / ramp
            ramp = max(MIN_RAMP_S, math.pi * v / (2 * accel))
            v = min(v, length / ramp)
        return length / v + ramp, v, ramp

    options = [timed(v) for v in np.linspace(v_max / PROFILE_CANDIDATES, v_max, PROFILE_CANDIDATES)]
    best = min((o for o in options if o is not None), default=None)
    if best is None:  # bends too sharp for any of them: the slowest candidate's bends
        v = float(np.min(np.sqrt(0.5 * amax / np.maximum(bend, 1e-9))))
        best = timed(min(v, v_max))
    assert best is not None
    return best[1], best[2]

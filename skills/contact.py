"""Where on its body the robot was touched: a pad that fired becomes a contact.

A pad is one taxel, so it says *that* it was pressed, not where. The object must
touch the pad's *leading* surface (the part moving towards it): for a pad moving
sideways, the leading line of its side face, anywhere along the pad; for a pad
moving along its axis, its leading end cap; and an end cap that no neighbouring
pad covers can lead too when the pad swings about the base (the upper arm's tip
at the elbow, offset 0.13 m from the forearm, pushes outward as well as
sideways). A contact is therefore a set of candidate points (`candidates`) at
the pad's mid-height, with `point` the most likely one (the middle of the side
line, or of the cap) and `axis`/`half_length` the segment along the pad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from robots import model as rm
from robots.frames import pad_poses

SAMPLE_M = 0.01  # spacing of candidate points
LEADING_CAP = 0.25  # a cap leads when the motion along the axis is at least this fraction
LEADING_SIDE = 0.15  # a side point leads when the motion across the axis is at least this fraction
SIDE_ANGLES = (-math.radians(60), 0.0, math.radians(60))  # where on the round pad a corner can press


@dataclass(frozen=True)
class Contact:
    """One felt contact, in the world frame.

    Attributes:
        pad: the pad that fired.
        time: sim time of the stop (s).
        q: the arm configuration when it stopped.
        point: the most likely contact point (middle of the pad's leading side line or cap).
        axis: unit vector of the segment through `point` the touch lies on.
        half_length: half the segment's length (m).
        sigma_across: uncertainty across the segment (m): compression and stopping distance.
        direction: unit vector of the pad's motion when it touched.
        source: what the robot was doing ("sweep", "lower", "transit", "probe").
        shape: the sweep shape the arm was in ("cane 0.10/0.10", "tip 0.86", ...).
        candidates: (k, 3) points of the whole leading surface where the touch may have been.
        normals: (k, 3) the pad's outward surface normal at each candidate: an object touched
            there lies on that side of it.
    """

    pad: int
    time: float
    q: tuple[float, ...]
    point: tuple[float, float, float]
    axis: tuple[float, float, float]
    half_length: float
    sigma_across: float
    direction: tuple[float, float, float]
    source: str = "sweep"
    shape: str = ""
    candidates: tuple[tuple[float, float, float], ...] = field(default=())
    normals: tuple[tuple[float, float, float], ...] = field(default=())

    @property
    def ends(self) -> tuple[np.ndarray, np.ndarray]:
        """The two ends of the segment through `point`."""
        p, a = np.asarray(self.point), np.asarray(self.axis)
        return p - self.half_length * a, p + self.half_length * a

    def candidate_points(self) -> np.ndarray:
        """Where the touch may have been, (k, 3); the segment's samples when none were given."""
        if self.candidates:
            return np.asarray(self.candidates, dtype=float)
        a, b = self.ends
        return a + np.linspace(0.0, 1.0, 9)[:, None] * (b - a)

    def candidate_normals(self) -> np.ndarray:
        """The pad's outward normal at each candidate, (k, 3); the motion direction when none were given."""
        if self.normals and len(self.normals) == len(self.candidate_points()):
            return np.asarray(self.normals, dtype=float)
        return np.tile(np.asarray(self.direction, dtype=float), (len(self.candidate_points()), 1))

    def occupied(self, depth: float, step: float = 0.02) -> np.ndarray:
        """Points where the touched object's body may be, (k, 3): the candidates, pushed along
        the pad's horizontal motion up to `depth` (the object lies beyond the face it pressed)."""
        points = self.candidate_points()
        d = np.array([self.direction[0], self.direction[1], 0.0])
        n = float(np.linalg.norm(d))
        if n < 0.3:  # pressed from above: the object is under the candidates
            return points
        shifts = np.arange(0.0, depth + 1e-9, step)
        body = (points[None, :, :] + shifts[:, None, None] * (d / n)).reshape(-1, 3)
        return np.unique(np.round(body / step) * step, axis=0)

    def as_dict(self) -> dict:
        return {
            "pad": self.pad,
            "time_s": round(self.time, 4),
            "source": self.source,
            "shape": self.shape,
            "direction": [round(v, 4) for v in self.direction],
            "point": [round(v, 4) for v in self.point],
            "segment": [[round(float(v), 4) for v in end] for end in self.ends],
            "candidates": [[round(float(v), 4) for v in p] for p in self.candidate_points()],
            "half_length_m": round(self.half_length, 4),
            "q": [round(v, 5) for v in self.q],
        }


def _cap_covered(cap: np.ndarray, pad: int, poses: list[np.ndarray]) -> bool:
    """Whether a neighbouring pad on the same link ends right at this cap (the pads in a row)."""
    parent = rm.MODEL.pads[pad].parent
    for other, T in zip(rm.MODEL.pads, poses, strict=True):
        if other.index == pad or other.parent != parent or other.shape.kind != "cylinder":
            continue
        half = other.shape.size[1] / 2 * T[:3, 2]
        if min(np.linalg.norm(T[:3, 3] + half - cap), np.linalg.norm(T[:3, 3] - half - cap)) < 0.02:
            return True
    return False


def _velocity(
    pad: int, local: np.ndarray, q: np.ndarray, qd: np.ndarray, base: np.ndarray | None
) -> np.ndarray:
    """World velocities of points given in the pad's frame, (k, 3), for joint velocities qd."""
    dt = 1e-3
    T0 = pad_poses(q, base)[pad]
    T1 = pad_poses(q + qd * dt, base)[pad]
    return ((local @ T1[:3, :3].T + T1[:3, 3]) - (local @ T0[:3, :3].T + T0[:3, 3])) / dt


def estimate_contact(
    pad: int,
    time: float,
    q: np.ndarray,
    motion: np.ndarray,
    base: np.ndarray | None = None,
    source: str = "sweep",
    shape_name: str = "",
    qd: np.ndarray | None = None,
) -> Contact:
    """The contact of `pad` at configuration `q`, moving in world direction `motion`.

    Args:
        motion: the pad centre's direction of travel (any length) when it touched.
        qd: the joint velocity direction; when given, every candidate point's own velocity
            decides whether it leads (a base rotation moves a pad's ends differently).
    """
    q = np.asarray(q, dtype=float)
    shape = rm.MODEL.pads[pad].shape
    poses = pad_poses(q, base)
    T = poses[pad]
    centre = T[:3, 3]
    direction = np.asarray(motion, dtype=float)
    direction = direction / max(np.linalg.norm(direction), 1e-12)
    candidates: list[np.ndarray] = []
    normals: list[np.ndarray] = []
    if shape.kind == "cylinder":
        axis = T[:3, 2]
        radius, length = shape.size
        along = float(direction.dot(axis))
        across = direction - along * axis
        n = float(np.linalg.norm(across))
        ts = np.linspace(-length / 2, length / 2, max(2, math.ceil(length / SAMPLE_M) + 1))
        if qd is not None:
            local = np.stack([np.zeros_like(ts), np.zeros_like(ts), ts], axis=1)
            velocity = _velocity(pad, local, q, np.asarray(qd, float), base)
        else:
            velocity = np.tile(direction, (len(ts), 1))
        for t, v in zip(ts, velocity, strict=True):  # the side face's leading half, point by point
            side = v - v.dot(axis) * axis
            if np.linalg.norm(side) > LEADING_SIDE * np.linalg.norm(v):
                side /= np.linalg.norm(side)
                normal = np.cross(axis, side)
                for angle in SIDE_ANGLES:  # the leading line and the surface either side of it
                    face = math.cos(angle) * side + math.sin(angle) * normal
                    candidates.append(centre + t * axis + radius * face)
                    normals.append(face)
        for end in (-1.0, 1.0):  # an exposed end cap that moves outward along the axis leads too
            v = velocity[0] if end < 0 else velocity[-1]
            lead = float(v.dot(end * axis)) / max(float(np.linalg.norm(v)), 1e-12)
            cap = centre + end * (length / 2) * axis
            if lead < LEADING_CAP or _cap_covered(cap, pad, poses):
                continue
            across_cap = np.cross(axis, (0.0, 0.0, 1.0))
            if np.linalg.norm(across_cap) < 1e-6:
                across_cap = np.array([1.0, 0.0, 0.0])
            across_cap /= np.linalg.norm(across_cap)
            for s in np.linspace(-radius, radius, max(2, math.ceil(2 * radius / SAMPLE_M) + 1)):
                candidates.append(cap + s * across_cap)
                normals.append(end * axis)
        if n > 0.6:
            point = centre + radius * across / n
            seg_axis, half = axis, length / 2
        else:  # moving mostly along the pad: its leading end cap met the object
            cap = centre + np.sign(along) * (length / 2) * axis
            across_cap = np.cross(axis, (0.0, 0.0, 1.0))
            n_cap = np.linalg.norm(across_cap)
            seg_axis = across_cap / n_cap if n_cap > 1e-6 else np.array([1.0, 0.0, 0.0])
            point, half = cap, radius
    else:  # the gripper pad is a box: the face whose normal is closest to the motion
        local = T[:3, :3].T @ direction
        k = int(np.argmax(np.abs(local)))
        face = T[:3, k] * np.sign(local[k])
        point = centre + face * shape.size[k] / 2
        others = [j for j in range(3) if j != k]
        # The face's horizontal-most edge direction carries the uncertainty.
        j = min(others, key=lambda j: abs(T[2, j]))
        seg_axis = T[:3, j]
        half = shape.size[j] / 2
        for s in np.linspace(-half, half, max(2, math.ceil(2 * half / SAMPLE_M) + 1)):
            candidates.append(point + s * seg_axis)
            normals.append(face)
    if not candidates:
        candidates, normals = [point], [direction]
    return Contact(
        pad=pad,
        time=time,
        q=tuple(float(v) for v in q),
        point=tuple(float(v) for v in point),
        axis=tuple(float(v) for v in seg_axis),
        half_length=float(half),
        sigma_across=0.008,
        direction=tuple(float(v) for v in direction),
        source=source,
        shape=shape_name,
        candidates=tuple(tuple(round(float(v), 5) for v in p) for p in candidates),
        normals=tuple(tuple(round(float(v), 4) for v in n) for n in normals),
    )


def pad_motion(
    pad: int, q: np.ndarray, qd: np.ndarray, base: np.ndarray | None = None, dt: float = 1e-3
) -> np.ndarray:
    """World velocity direction of a pad's centre for joint velocities qd (finite difference)."""
    q = np.asarray(q, dtype=float)
    a = pad_poses(q, base)[pad][:3, 3]
    b = pad_poses(q + np.asarray(qd, dtype=float) * dt, base)[pad][:3, 3]
    return (b - a) / dt

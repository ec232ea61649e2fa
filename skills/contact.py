"""Where on its body the robot was touched: a pad that fired becomes a contact point.

A pad is one taxel, so it says *that* it was pressed, not where along its
length. The object must be on the pad's leading face (the side moving towards
it), somewhere along the pad: the estimate is the middle of that face line,
with the pad's half-length as the uncertainty along it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robots import model as rm
from robots.frames import pad_poses


@dataclass(frozen=True)
class Contact:
    """One felt contact, in the world frame.

    Attributes:
        pad: the pad that fired.
        time: sim time of the stop (s).
        q: the arm configuration when it stopped.
        point: the estimated contact point (middle of the pad's leading face).
        axis: unit vector along the pad; the true point lies within `half_length` along it.
        half_length: half the pad's length (m).
        sigma_across: uncertainty across the pad (m): compression and stopping distance.
        direction: unit vector of the pad's motion when it touched.
        source: what the robot was doing ("sweep", "lower", ...).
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

    def as_dict(self) -> dict:
        return {
            "pad": self.pad,
            "time_s": round(self.time, 4),
            "source": self.source,
            "point": [round(v, 4) for v in self.point],
            "segment": [
                [round(p + s * self.half_length * a, 4) for p, a in zip(self.point, self.axis, strict=True)]
                for s in (-1.0, 1.0)
            ],
            "half_length_m": round(self.half_length, 4),
            "q": [round(v, 5) for v in self.q],
        }


def estimate_contact(
    pad: int,
    time: float,
    q: np.ndarray,
    motion: np.ndarray,
    base: np.ndarray | None = None,
    source: str = "sweep",
) -> Contact:
    """The contact point of `pad` at configuration `q`, moving in world direction `motion`.

    Args:
        motion: the pad centre's direction of travel (any length) when it touched.
    """
    shape = rm.MODEL.pads[pad].shape
    T = pad_poses(np.asarray(q, dtype=float), base)[pad]
    centre = T[:3, 3]
    direction = np.asarray(motion, dtype=float)
    direction = direction / max(np.linalg.norm(direction), 1e-12)
    if shape.kind == "cylinder":
        axis = T[:3, 2]
        radius, length = shape.size
        across = direction - direction.dot(axis) * axis
        n = np.linalg.norm(across)
        face = across / n if n > 1e-9 else direction
        point = centre + radius * face
        half = length / 2
    else:  # the gripper pad is a box: the face whose normal is closest to the motion
        local = T[:3, :3].T @ direction
        k = int(np.argmax(np.abs(local)))
        face = T[:3, k] * np.sign(local[k])
        point = centre + face * shape.size[k] / 2
        axis = T[:3, (k + 1) % 3]
        half = max(shape.size[j] for j in range(3) if j != k) / 2
    return Contact(
        pad=pad,
        time=time,
        q=tuple(float(v) for v in q),
        point=tuple(float(v) for v in point),
        axis=tuple(float(v) for v in axis),
        half_length=float(half),
        sigma_across=0.008,
        direction=tuple(float(v) for v in direction),
        source=source,
    )


def pad_motion(
    pad: int, q: np.ndarray, qd: np.ndarray, base: np.ndarray | None = None, dt: float = 1e-3
) -> np.ndarray:
    """World velocity direction of a pad's centre for joint velocities qd (finite difference)."""
    q = np.asarray(q, dtype=float)
    a = pad_poses(q, base)[pad][:3, 3]
    b = pad_poses(q + np.asarray(qd, dtype=float) * dt, base)[pad][:3, 3]
    return (b - a) / dt

"""The geometry of what the probes felt: centres from the sides, the axes felt, doubts across."""

from __future__ import annotations

import itertools
import math

import numpy as np

from skills.hypothesis import Hypothesis
from skills.probe import FootprintFit, Support, Touch


def _pads_in(reason: str) -> list[int]:
    """The pads a guard stop names ("pad 7 (+2.7 Pa),9 (...)" -> [7, 9])."""
    if not reason.startswith("pad "):
        return []
    return [int(part.strip().split(" ")[0]) for part in reason[4:].split(",") if part.strip()]


def _centre_from(supports: list[Support], guess: np.ndarray, half: float) -> np.ndarray:
    """The centre of a disc touching every support line (its radius too, given three or more)."""
    normals = np.array([s.normal for s in supports], dtype=float)
    offsets = np.array([s.offset for s in supports], dtype=float)
    if len(supports) >= 3:
        a = np.hstack([normals, -np.ones((len(supports), 1))])
        sol, *_ = np.linalg.lstsq(a, offsets, rcond=None)
        if half * 0.5 < sol[2] < half * 2.5:
            return sol[:2]
    sol, *_ = np.linalg.lstsq(normals, offsets + half, rcond=None)
    if len(supports) < 2:  # one line: keep the guess along it
        n = normals[0]
        return guess + (offsets[0] + half - float(guess @ n)) * n
    return sol


ROUND_DOUBT_RMS_M = 0.0008  # a circle fitting worse than this (cylinders: 0.3-1.0 mm) ...
ROUND_DOUBT_RATIO = 1.25  # ... and a rectangle fitting about as well may be a box


def _one_axis(touches: list[Touch]) -> np.ndarray | None:
    """The closing axis when there are touches from both sides along it and along no other."""
    if len(touches) < 2:
        return None
    a = np.array(touches[0].direction, dtype=float)
    dots = [float(np.dot(t.direction, a)) for t in touches]
    if any(abs(d) < 0.99 for d in dots) or min(dots) > 0:
        return None
    return a


def _round_in_doubt(fit: FootprintFit | None) -> bool:
    """Whether a circle was chosen that fits the touches about as well as a rectangle does.

    Boxes at 41-44 deg to the closing directions (seeds 12, 31) fitted 1.3-3.3 mm as circles
    and within 0.8 times that as rectangles, cylinders 0.3-1.0 mm and at least 1.6 times
    worse as rectangles; the boxes were taken for 8.5 cm cylinders, the grasp closed on
    two corners and the box slipped out on the carry.
    """
    return (
        fit is not None
        and fit.shape == "cylinder"
        and fit.rms > ROUND_DOUBT_RMS_M
        and fit.rms_other < ROUND_DOUBT_RATIO * fit.rms
    )


def _widest_gap(turns: list[float]) -> float:
    """The closing direction halfway across the widest gap between those tried (mod 180 deg)."""
    angles = sorted(t % math.pi for t in turns)
    gaps = [(b - a, a) for a, b in itertools.pairwise([*angles, angles[0] + math.pi])]
    width, start = max(gaps)
    return start + width / 2


def _doubt_across(h: Hypothesis, v: np.ndarray) -> float:
    """How far (two sigma) the hypothesis' centre may be off along the direction v."""
    axis = np.array(h.axis, dtype=float)
    axis /= max(float(np.linalg.norm(axis)), 1e-9)
    major, minor = float(abs(axis @ v)), float(abs(axis[0] * v[1] - axis[1] * v[0]))
    return math.hypot(major * h.uncertainty[0], minor * h.uncertainty[1])


def explained_at(point: tuple[float, float], hypotheses: list, margin: float) -> bool:
    """Whether a point lies within the outline (grown by margin) of a hypothesis localized
    surely enough to explain what was felt near it: that object, not another."""
    return any(getattr(h, "explains", False) and _inside(point, h, margin) for h in hypotheses)


def _inside(point: tuple[float, float], h: Hypothesis, margin: float) -> bool:
    """Whether a point lies within h's footprint grown by margin."""
    c, s = math.cos(h.yaw), math.sin(h.yaw)
    dx, dy = point[0] - h.position[0], point[1] - h.position[1]
    along, across = abs(dx * c + dy * s), abs(-dx * s + dy * c)
    return along <= h.size[0] / 2 + margin and across <= h.size[1] / 2 + margin

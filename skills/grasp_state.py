"""Grasp state from the fingertip taxels, and force regulation by commanded width (seed 003).

Seed 003 classifies a grasp as *sliding*, *safe* or *excessive* from a short
sequence of tactile frames and regulates the grip by the gripper's width: wider
while excessive, until ten consecutive frames read safe. Here the same states come
from a rule on the two 13 x 6 pads (N per taxel):

- excessive: either finger presses harder than ``excessive_force_n``, a ceiling set
  below any fragile object's break force (the robot is not told which are fragile);
- sliding: the weaker finger presses less than the safe band's floor, or the
  contact centroid drifts along the pads, or the force falls away;
- safe: otherwise.

The RG6 cannot close below 25 N of force limit, far above a 15 N glass, so the force
is regulated by the commanded width: the fingers are position-controlled, and a
width commanded a fraction of a millimetre inside the object's width presses with a
force that grows with that fraction (about 13 N per 0.5 mm per finger here).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from enum import Enum

import numpy as np

from robots.snapshot import Snapshot


class GraspState(Enum):
    NO_CONTACT = "no_contact"
    SLIDING = "sliding"
    SAFE = "safe"
    EXCESSIVE = "excessive"


def finger_forces(taxels: np.ndarray, rest: np.ndarray | None = None) -> np.ndarray:
    """Summed force on each finger pad (N), less its rest reading when given: shape (2,)."""
    forces = np.asarray(taxels, dtype=float).sum(axis=(1, 2))
    return forces if rest is None else forces - rest


def contact_centroid(taxels: np.ndarray) -> float | None:
    """Force-weighted mean row of both pads together (0 at the gripper body), None without contact.

    Both pads are pooled: a round object meets each pad along a line whose force the
    simulation shares unevenly between a few points, so one pad's centroid jumps about
    while the pair's stays put unless the object really moves.
    """
    grid = np.asarray(taxels, dtype=float)
    per_row = grid.sum(axis=(0, 2))
    per_row = np.clip(per_row - np.median(per_row), 0.0, None)  # rest noise off
    total = per_row.sum()
    if total < 1e-6:
        return None
    return float((np.arange(len(per_row)) * per_row).sum() / total)


class TouchDetector:
    """Which finger pads touch: above ``touch_n`` on two taxel frames in a row, or twice it on one.

    A pad's sum over its 78 taxels carries about 0.15 N of noise against a rest reading,
    so one frame above 0.5 N happens by chance every few hundred frames: enough to send a
    re-centre the wrong way or stop a descent for nothing. A real touch only grows.
    """

    def __init__(self, rest: np.ndarray, touch_n: float) -> None:
        self.rest = np.asarray(rest, dtype=float)
        self.touch_n = touch_n
        self._frame: np.ndarray | None = None
        self._above = np.zeros(2, dtype=bool)
        self.touching = np.zeros(2, dtype=bool)
        self.forces = np.zeros(2)

    def update(self, taxels: np.ndarray) -> np.ndarray:
        """The touching flags (2,) after this reading; a frame already seen changes nothing."""
        if taxels is self._frame:
            return self.touching
        self._frame = taxels
        self.forces = finger_forces(taxels, self.rest)
        above = self.forces > self.touch_n
        self.touching = (above & self._above) | (self.forces > 2 * self.touch_n)
        self._above = above
        return self.touching


def lateral_offset(taxels: np.ndarray, rest_grid: np.ndarray, pad_width_m: float) -> float | None:
    """Where across the pads (along the tool's x axis, m from their centre line) the grip presses.

    A round object presses each pad where the pad is nearest its axis: this is how far its
    centre stands off the fingers' centre line (within the pad's half width; beyond it the
    contact sits at the pad's edge). None without a clear contact.
    """
    grid = np.asarray(taxels, dtype=float) - np.asarray(rest_grid, dtype=float)
    per_col = np.clip(grid.sum(axis=(0, 1)), 0.0, None)
    total = float(per_col.sum())
    if total < 1.0:
        return None
    cols = len(per_col)
    centres = (np.arange(cols) + 0.5) / cols * pad_width_m - pad_width_m / 2
    return float((centres * per_col).sum() / total)


@dataclass(frozen=True)
class StateRule:
    """The thresholds of the rule-based classifier (N, taxel rows)."""

    touch_n: float = 0.5
    hold_floor_n: float = 4.0
    excessive_n: float = 11.0
    slip_rows: float = 1.5
    drop_fraction: float = 0.4  # force falling below this fraction of the settled force is a slip


def classify(
    forces: np.ndarray, rule: StateRule, drift_rows: float = 0.0, settled_n: float | None = None
) -> GraspState:
    """The grasp state of one reading: finger forces (N, rest subtracted) and centroid drift."""
    weak, strong = float(np.min(forces)), float(np.max(forces))
    if strong > rule.excessive_n:
        return GraspState.EXCESSIVE
    if weak < rule.touch_n:
        return GraspState.NO_CONTACT
    if abs(drift_rows) > rule.slip_rows:
        return GraspState.SLIDING
    if settled_n is not None and weak < rule.drop_fraction * settled_n:
        return GraspState.SLIDING
    if weak < rule.hold_floor_n:
        return GraspState.SLIDING
    return GraspState.SAFE


class GripRegulator:
    """Holds the grip in the safe band by nudging the commanded width every control period.

    ``update`` returns the state and the width to command: wider while excessive,
    narrower while sliding, unchanged while safe. ``settled`` is true after
    ``settle_periods`` consecutive safe readings.
    """

    def __init__(
        self,
        width: float,
        rest: np.ndarray,
        rule: StateRule,
        band: tuple[float, float],
        step_m: float,
        settle_periods: int = 10,
        min_width: float = 0.0,
    ) -> None:
        self.width = float(width)
        self.rest = np.asarray(rest, dtype=float)
        self.rule = rule
        self.band = band
        self.step_m = step_m
        self.settle_periods = settle_periods
        self.min_width = min_width
        self.state = GraspState.NO_CONTACT
        self.safe_run = 0
        self.forces = np.zeros(2)
        self.history: deque[GraspState] = deque(maxlen=50)

    @property
    def settled(self) -> bool:
        return self.safe_run >= self.settle_periods

    def update(self, snap: Snapshot) -> tuple[GraspState, float]:
        self.forces = finger_forces(snap.taxels, self.rest)
        state = classify(self.forces, self.rule)
        weak, strong = float(np.min(self.forces)), float(np.max(self.forces))
        low, high = self.band
        if state is GraspState.EXCESSIVE or strong > high + 0.5 * (self.rule.excessive_n - high):
            self.width += self.step_m * (3 if state is GraspState.EXCESSIVE else 1)
        elif weak < low:
            # Far below the band (no contact yet) close faster; near it, in small steps.
            self.width -= self.step_m * (4 if weak < 0.5 * low else 1)
        self.width = max(self.width, self.min_width)
        self.safe_run = self.safe_run + 1 if state is GraspState.SAFE else 0
        self.state = state
        self.history.append(state)
        return state, self.width

"""Grasp verification from sensed readings alone (no simulator)."""

from __future__ import annotations

import numpy as np

from robots.snapshot import Snapshot
from skills.grasp import Grip
from skills.verify import verify_grip


def _snap(t: float, pad_n: float, weight_n: float, width: float = 0.06) -> Snapshot:
    taxels = np.zeros((2, 13, 6))
    taxels[:, 5, 2] = pad_n
    wrench = np.array([0.0, 0.0, weight_n, 0.0, 0.0, 0.0])
    return Snapshot(t, np.zeros(6), np.zeros(6), np.zeros(11), taxels, wrench, width, 25.0, True)


def test_a_light_object_weighed_by_the_lift_check_is_held_though_a_short_window_reads_low() -> None:
    """A 0.1 kg bottle weighs 1 N; ten noisy readings may average below the 0.5 N threshold while
    both pads still press: the lift check's longer window had weighed it."""
    snaps = [_snap(0.01 * k, 4.0, 0.4) for k in range(10)]
    weighed = Grip(0.06, np.zeros(2), haptic=True, weight_n=0.95)
    assert verify_grip(snaps, weighed).held
    never_weighed = Grip(0.06, np.zeros(2), haptic=True, weight_n=0.0)
    assert not verify_grip(snaps, never_weighed).held
    empty = [_snap(0.01 * k, 0.0, 0.95) for k in range(10)]
    assert not verify_grip(empty, weighed).held  # the pads feel nothing: not held, whatever it weighed

"""Guards: the touch conditions that stop a motion within one control period.

A guard is built once per motion from what the robot felt when the motion
started (calibrated pad thresholds, the wrench at rest) and is then checked by
the robot's controller on every control period.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robots.robot import Guard
from robots.snapshot import Snapshot
from skills.skin_calibration import SkinCalibration


@dataclass(frozen=True)
class GuardSpec:
    """Which senses stop the motion; None switches a sense off."""

    pads: tuple[int, ...] | None = tuple(range(11))  # pads whose touch stops the arm
    taxel_force_n: float | None = None  # summed force on either finger pad
    wrench_force_n: float | None = None  # change of the wrist force since the start

    @classmethod
    def none(cls) -> GuardSpec:
        return cls(pads=None)


def make_guard(spec: GuardSpec, calibration: SkinCalibration | None, start: Snapshot) -> Guard | None:
    """A guard function for the robot's controller, or None when nothing is guarded."""
    checks = []
    if spec.pads is not None and calibration is not None:
        watched = np.array(spec.pads, dtype=int)
        # A pad pressed when the motion starts stops it only if pressed harder (by a threshold's
        # margin again): a motion that leaves a touch is let go, one that presses on is not.
        already = np.full(len(start.pad_pressure), -np.inf)
        pressed = calibration.touched(start.pad_pressure)
        already[pressed] = calibration.excess(start.pad_pressure)[pressed]

        last: list = [None, None, None]  # the reading, the baseline it was judged on, the verdict

        def pads(snap: Snapshot) -> str | None:
            pressure = snap.pad_pressure
            # The pads sample at 25 Hz, the guard runs at 60: the same reading (the same read-only
            # array) against an unchanged baseline gives the same verdict; the update skips it too.
            if pressure is last[0] and calibration.baseline is last[1]:
                return last[2]
            calibration.update(snap.time, pressure)
            excess = calibration.excess(pressure)
            over = [
                int(i)
                for i in calibration.touched(pressure)
                if i in watched and excess[i] > already[i] + calibration.margin[i]
            ]
            verdict = "pad " + ",".join(f"{i} (+{excess[i]:.1f} Pa)" for i in over) if over else None
            # Kept only for a reading whose values cannot change (read-only, owning its data).
            if isinstance(pressure, np.ndarray) and not pressure.flags.writeable and pressure.base is None:
                last[:] = pressure, calibration.baseline, verdict
            return verdict

        checks.append(pads)
    if spec.taxel_force_n is not None:
        limit_t = spec.taxel_force_n
        rest = start.taxels.sum(axis=(1, 2))

        def taxels(snap: Snapshot) -> str | None:
            load = snap.taxels.sum(axis=(1, 2)) - rest
            hit = [side for side, f in zip(("left", "right"), load, strict=True) if f > limit_t]
            return f"taxels {'+'.join(hit)} ({load.max():.1f} N)" if hit else None

        checks.append(taxels)
    if spec.wrench_force_n is not None:
        limit_w = spec.wrench_force_n
        rest_force = start.wrench[:3].copy()
        pressing = float(np.linalg.norm(rest_force))
        if pressing <= limit_w:

            def wrench(snap: Snapshot) -> str | None:
                f = float(np.linalg.norm(snap.wrench[:3] - rest_force))
                return f"wrench {f:.1f} N" if f > limit_w else None

        else:  # started pressing on something: only pressing harder stops it, leaving does not

            def wrench(snap: Snapshot) -> str | None:
                f = float(np.linalg.norm(snap.wrench[:3]))
                return f"wrench {f:.1f} N (from {pressing:.1f} N)" if f > pressing + limit_w else None

        checks.append(wrench)
    if not checks:
        return None

    def guard(snap: Snapshot) -> str | None:
        for check in checks:
            reason = check(snap)
            if reason:
                return reason
        return None

    return guard

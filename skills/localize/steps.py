"""What a localization is made of: motion steps (a move, a grip, a hold), their timing, and the
sensor delays and pad geometry the probes' arithmetic uses.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from robots import model as rm
from robots.kinematics import fk
from robots.snapshot import Snapshot
from skills.guards import GuardSpec
from skills.sweep import speed_scale

FINGER_HANG = rm.FINGER_LENGTH - rm.FINGERTIP_PAD_SIZE[2] / 2  # TCP to the gripper body's bottom (m)
TIP_BELOW_TCP = rm.FINGERTIP_PAD_SIZE[2] / 2  # TCP to the fingertips' lower end (m)
BODY_ABOVE_TCP = FINGER_HANG - rm.GRIPPER_BOTTOM_PAD  # TCP up to pad 10's bottom (m)
TAXEL_DELAY_S = 0.023  # a touch is felt in two taxel frames (100 Hz) running, then a control period
PAD_DELAY_S = 0.0  # a pad's 25 Hz sampling and lag, less the soft shell's give: about nothing (measured)
TOP_DELAY_S = 0.03  # a pad lowered onto a top: its delay less what the soft shell gives
PAD8 = 8
PAD8_LATERAL = rm.MODEL.pads[PAD8].shape.xyz[2]  # pad 8's centre along the wrist axis (m)
PAD8_RADIUS = rm.MODEL.pads[PAD8].shape.size[0]
PAD9_LATERAL = 0.174  # pad 9's axis beside the arm's line in the cane-tip shape (m)
PAD9_RADIUS = rm.MODEL.pads[9].shape.size[0]
PAD7_RIGHT = 0.045 - rm.MODEL.pads[7].shape.size[0]  # the forearm pad's right side beside the arm's line
ALL_PADS = tuple(range(11))
PRESS_M = 0.006  # pad 10 pressed at most this much further onto a top, for a firm wrench
PRESS_N = 3.0  # ... until the wrench grew by this much (a glass takes 15 N)
PRESS_SPEED_M_S = 0.01
HOLD_S = 0.15  # the wrench averaged this long, still (9 control periods)
BLIP_RETRIES = 1  # a pad 10 reading that holding or pressing does not bear out: on down, once


@dataclass
class _Move:
    """A motion step: a joint path to follow at a speed of its fastest point, and its guard.

    `tool` True: the speed is the tool's (straight tool lines); False: the pads'. `paced`
    True: each path segment at its own fastest pace within the speed (a planned move above
    everything: its wrist turn swings the pads fastest and need not slow the rest); False:
    the whole path at its fastest piece's (a guarded move meets what it touches no faster
    than the settings were measured at).
    """

    what: str
    path: np.ndarray
    speed_m_s: float
    guard: GuardSpec | None
    tool: bool = True
    taxel_n: float | None = None  # also stop when a finger pad feels this much (debounced)
    against: np.ndarray | None = None  # world direction of travel: stop when held back along it
    paced: bool = False


@dataclass
class _Grip:
    what: str
    width: float


@dataclass
class _Hold:
    """Keep still for a while, averaging the wrist's wrench (a firm press, read against noise)."""

    what: str
    seconds: float


_Step = _Move | _Grip | _Hold
_Stage = tuple[float, float, str, float | None]  # TCP z, speed, what, taxel limit (None: no taxels)


@dataclass
class _Result:
    """What the last step ended with."""

    touched: bool
    reason: str
    snap: Snapshot
    speed: float


def _tool_speed_scales(path: np.ndarray, speed_m_s: float, base: np.ndarray) -> np.ndarray:
    """Per path segment, the `timed` scale at which the tool and the flange cruise at no more
    than speed_m_s.

    Geometric: at scale 1 the limiting joint of each piece runs at its top speed, and the
    tool moves in proportion; each segment's fastest half sets its scale.
    """
    vmax = np.array(rm.MAX_VELOCITY)
    scales = []
    for a, b in itertools.pairwise(path):
        fastest = 1e-9
        for s0, s1 in ((0.0, 0.5), (0.5, 1.0)):
            qa, qb = a + s0 * (b - a), a + s1 * (b - a)
            t = float(np.max(np.abs(qb - qa) / vmax))
            if t <= 0.0:
                continue
            for offset in (rm.TOOL_OFFSET, 0.0):
                d = np.linalg.norm(fk(qb, offset, base)[:3, 3] - fk(qa, offset, base)[:3, 3])
                fastest = max(fastest, float(d) / t)
        scales.append(min(1.0, max(1e-3, speed_m_s / fastest)))
    return np.array(scales) if scales else np.ones(1)


def _decimate(path: np.ndarray, base: np.ndarray, tol_m: float = 0.002) -> np.ndarray:
    """Fewer waypoints for a straight tool line: the joint-space chord between kept waypoints
    keeps the tool within tol_m of the line (every waypoint would make the timing stop and go)."""
    if len(path) <= 2:
        return path
    tips = np.array([fk(q, rm.TOOL_OFFSET, base)[:3, 3] for q in path])
    kept = [0]
    for j in range(2, len(path)):
        a, b = tips[kept[-1]], tips[j]
        ab = b - a
        t = np.clip(((tips[kept[-1] + 1 : j] - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
        off = np.linalg.norm(tips[kept[-1] + 1 : j] - (a + t[:, None] * ab), axis=1)
        chord = np.array(
            [
                fk(path[kept[-1]] + s * (path[j] - path[kept[-1]]), rm.TOOL_OFFSET, base)[:3, 3]
                for s in (0.25, 0.5, 0.75)
            ]
        )
        tc = np.clip(((chord - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
        off_chord = np.linalg.norm(chord - (a + tc[:, None] * ab), axis=1)
        if max(off.max(initial=0.0), off_chord.max()) > tol_m:
            kept.append(j - 1)
    kept.append(len(path) - 1)
    return path[kept]


def _pad_speed_scales(path: np.ndarray, speed_m_s: float) -> np.ndarray:
    """Per path segment, the `timed` scale that keeps every pad below speed_m_s on it: each
    segment at its own pace (a planned move's wrist turn swings the pads fastest, at a tenth
    of the pace its base turn alone could go)."""
    scales = [max(1e-3, speed_scale(a, b, speed_m_s)) for a, b in itertools.pairwise(path)]
    return np.array(scales) if scales else np.ones(1)

"""Localization by touch: `LocalizeHypotheses` pins each hypothesis down (see `behaviour`).

Its parts: `cane_tip` (the soft pads from the cane tip), `from_above` (the gripper's soft
bottom), `fingers` (the fingertip straddles and the fit), `outline` (the geometry of what
was felt), `steps` (the motion steps and their timing), `params` (the settings).
"""

from skills.localize.behaviour import LocalizeHypotheses
from skills.localize.params import LocalizeParams

__all__ = ["LocalizeHypotheses", "LocalizeParams"]

"""The localization's settings: speeds, forces and the size class (scenario: `skills: {localize: ...}`)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field


class LocalizeParams(BaseModel):
    """Probing settings (scenario: `skills: {localize: {...}}`)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    open_width_m: float = Field(0.15, gt=0.0, le=0.16)
    directions: int = Field(3, ge=1, le=8)  # closing-axis directions: along, across, then diagonals
    # ... for a hypothesis probed round already (a retry's): any turn leaves it as it was, so
    # fewer may do. None: `directions`.
    round_directions: int | None = Field(None, ge=1, le=8)
    max_half_width: float = Field(0.06, gt=0.0)  # the size class
    min_half_width: float = Field(0.02, gt=0.0)
    # Planned moves above everything expected, at the pads' fastest point (a path's slowest piece
    # sets it: cane tip to gripper down turns the wrist, once 8.5 s at 0.5 m/s).
    approach_speed_m_s: float = Field(1.0, gt=0.0)
    pad_speed_m_s: float = Field(0.07, gt=0.0)  # a soft pad towards an object (the sweep's speed)
    lower_speed_m_s: float = Field(0.15, gt=0.0)  # landing the cane tip beside an object
    free_lower_speed_m_s: float = Field(0.5, gt=0.0)  # ... where the sweeps found the ground free
    top_speed_m_s: float = Field(0.04, gt=0.0)  # a soft pad onto a top: gentle enough for a glass
    # Fingertips down beside a known object, from 2 cm above its top. 0.2 m/s and 0.12 alike on
    # fragile seeds 21-32: no glass broken (the fingers come down beside it, the taxels guard).
    descend_speed_m_s: float = Field(0.2, gt=0.0)
    # A finger pad towards a side: slower tips light ones. At 0.05, three_objects seeds 7-26
    # (haptic) took 1.7 s less per episode, but on seeds 7-56 the 0.1 kg can toppled in seed 41.
    probe_speed_m_s: float = Field(0.04, gt=0.0)
    approach_probe_speed_m_s: float = Field(0.08, gt=0.0)  # up to 2 cm short of where a side may be
    # Back along a way just travelled, across just above a top, a turn with the fingers open. At
    # 0.3 m/s a can 11 cm across the line from its guess ended of unknown shape (test_localize).
    return_speed_m_s: float = Field(0.2, gt=0.0)
    # Straight up off what was touched, where nothing stands: the cane tip's rises and the fingers';
    # and down to just above a top that was felt. The TCP's 1 m/s (three_objects seeds 7-26, with
    # the other speeds raised with it at 22b6df7: 63.5 -> 61.2 s per object).
    rise_speed_m_s: float = Field(1.0, gt=0.0)
    taxel_force_n: float = Field(0.22, gt=0.0)  # on the strongest 3 x 3 block of taxels
    wrench_force_n: float = Field(5.0, gt=0.0)
    probe_below_top_m: float = Field(0.045, gt=0.0)  # fingertip pads this far below the top
    table_clearance_m: float = Field(0.006, gt=0.0)  # lowest fingertip above the table
    tip_wrist_z: float = Field(0.085, gt=0.05)  # the cane tip's wrist height (m)
    hypothesis_margin_m: float = Field(0.02, ge=0.0)  # others are grown by this for planning
    budget_s: float = Field(80.0, gt=0.0)  # sim time per hypothesis
    crowding_tolerance_m: float = Field(0.005, ge=0.0)  # into the 1 cm margin kept around others
    max_crowding_m: float = Field(0.05, ge=0.0)  # into a hypothesis not localized yet (its extent is a guess)
    # The gripper's soft bottom onto a top: fragile seed 24's glass felt 6 N at 3 cm/s, broke (16 N) at 5.
    tip_top_speed_m_s: float = Field(0.03, gt=0.0)
    landing_step_m: float = Field(0.05, gt=0.0)  # apart along the doubtful line, looking for a top
    min_top_m: float = Field(0.1, gt=0.0)  # the shortest object expected (the size class)
    duplicate_m: float = Field(0.02, ge=0.0)  # a hypothesis centred this near a localized outline is it
    side_probe_doubt_m: float = Field(0.012, ge=0.0)  # pads feel the sides when the centre is less sure
    # How many of those sides (none by default). The straddles' slides across the line and the
    # landings along it find the object without one; one puts the middle across the line within
    # the size class's spread of half widths (2 cm) of the truth before the fingers come down,
    # two to the width felt, each at a cane-tip landing's cost. Three_objects seeds 7-56 at
    # 30e62bc, on session 21's machine: with none, haptic 149/150 binned in 149 grasp attempts,
    # 75.3 s per object (blind 149/150, 70.3 s); with one, at ee9c6c7, 149/150 in 149, 81.4 s.
    # None used to lose boxes from the haptic grip: a square box met by the pads' edges was
    # taken for a cylinder and grasped by its corners (seeds 34, 40, 44, 45 and 47; ee9c6c7
    # and 63c959e read those touches as the box's points).
    side_probes: int = Field(0, ge=0, le=2)
    # How a hypothesis is first met. "cane_tip": the cane tip's pads feel its near side along the
    # arm's line (and a side where the centre is in doubt across it), then the fingers straddle.
    # "from_above": the gripper's soft bottom lands on its top, along the line the sweep left in
    # doubt, 5 cm apart, and where the top pressed on the bottom the fingers straddle: quicker
    # (each low cane-tip landing costs a rise, a move above everything and a slow lowering;
    # three_objects seeds 7-16, haptic: 77.8 s per object against 81.2 s), but not for fragile
    # things: a guess 6 cm off puts a fingertip, 9 cm below the bottom and rigid, onto a
    # top, and fragile seed 22's glass broke under it at 24 N. The cane tip's near side keeps the
    # fingertips off every top.
    approach: Literal["cane_tip", "from_above"] = "cane_tip"
    top_by_gripper: bool = True  # the gripper's bottom finds the top (else pad 8 from the cane tip)

"""Localization with the fingertips: straddles, slides along the closing axis, the landing on
a top between the open fingers, and the fit of what they felt.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np

from robots import model as rm
from robots.snapshot import Snapshot
from skills.grasp_plan import as_estimate, closing_candidates
from skills.guards import GuardSpec
from skills.hypothesis import UNSURE_CONFIDENCE, Hypothesis
from skills.localize.outline import (
    _one_axis,
    _round_in_doubt,
    _widest_gap,
)
from skills.localize.steps import (
    ALL_PADS,
    BLIP_RETRIES,
    BODY_ABOVE_TCP,
    HOLD_S,
    TAXEL_DELAY_S,
    TIP_BELOW_TCP,
    TOP_DELAY_S,
    _Grip,
    _Hold,
    _Result,
    _Stage,
    _Step,
)
from skills.motion.poses import down_pose
from skills.probe import EDGE_ACROSS_M, FootprintFit, Support, Touch, fit_footprint, taxel_offset
from skills.probe_guards import window_load
from skills.top_press import MIN_FORCE_N, pressed_side

EDGE_SHIFT_M = 0.018  # the next straddle this far towards where the taxels felt the pad's edge touched


class FingerProbes:
    """The fingertip probes of `LocalizeHypotheses` (it provides the motion steps they yield)."""

    def _fingers(
        self,
        h: Hypothesis,
        centre: np.ndarray,
        supports: list[Support],
        top: float | None,
        yaw0: float,
        find_top: bool = False,
        follow_finger: bool = True,
        over_top: float | None = None,
    ) -> Iterator[_Step]:
        """Taxel straddles around centre in up to `directions` closing directions, then the fit.

        `top`: the top's z if something felt it; unknown, the fingers come down from above the
        tallest object expected and probe low. `find_top`: the first descent lands the gripper's
        soft bottom (pad 10) on the top between the open fingers (`_land_on_top`); None if it
        found none, and if it landed on a rim the straddles then miss, the wrench's side leads
        them to it (`_rim_side`). `follow_finger`: where the first straddle's fingers come down
        onto a top, the straddles start again half way to that finger (once). `over_top`: the
        gripper has just risen off this top, at `top`: it moves over from there (`_shift_over`)
        and turns the wrist to yaw0 where the turns between directions do.
        """
        p = self.params
        z0 = self.workcell.table_height
        low = z0 + p.table_clearance_m + TIP_BELOW_TCP + 0.004
        z_probe = max(top - p.probe_below_top_m, low) if top is not None else low + 0.02
        height = top - z0 if top is not None else None
        if top is None:
            top = z0 + self.workcell.max_object_height
        yield _Grip("open", p.open_width_m)
        touches: list[Touch] = []
        # Along the line first: the near side and the size class put the object between the fingers.
        directions = p.directions
        if h.shape == "cylinder" and p.round_directions is not None:
            directions = p.round_directions
        between = [math.pi / 2 + k * math.pi / directions for k in range(1, directions - 1)]
        order = [0.0, math.pi / 2, *between][:directions]
        # The first straddle, along the line, is safe wherever the object is across it; slide
        # across until the taxels say the fingers' strip runs through the middle of the outline.
        arrived = over_top is not None and (yield from self._over_top_to(centre, over_top, yaw0))
        if not arrived and not (yield from self._move_above(centre, yaw0)):  # no path, or stopped
            return self._refined(h, None, centre, height, [], supports)
        landed_at = centre  # where a top under pad 10 was met, if find_top
        if find_top:
            felt = yield from self._land_on_top(centre, low + 0.02)
            if felt is None:  # nothing under the gripper's bottom: no straddles low down, they
                # would sweep the table blindly (what the near side met may be another's edge)
                yield from self._rise_clear()
                return None
            top, height = felt, felt - z0
            z_probe = max(top - p.probe_below_top_m, low)
            # Up off the top: pad 10 still presses on it, and its lagging reading rises on.
            off = GuardSpec(tuple(x for x in ALL_PADS if x != 10), wrench_force_n=15.0)
            yield from self._line_to(
                np.array([*centre, z_probe]), p.return_speed_m_s, "off the top", off, check=False
            )

        def turns() -> Iterator[float]:
            yield from order
            # A box near 45 deg to every closing direction so far offers the fingers its corners
            # only, as a circle would: one more direction, into the widest gap, meets a face.
            if directions >= 3 and _round_in_doubt(fit_footprint(touches, tuple(centre), supports)):
                yield _widest_gap(order)

        for k, turn in enumerate(turns()):
            if self._over_budget():
                break
            yaw = yaw0 + turn
            w = np.array([math.cos(yaw), math.sin(yaw)])
            x_dir = np.array([-w[1], w[0]])  # the tool's x axis: across the finger pads
            if k > 0:
                if not self._fingers_clear(touches, supports, centre, yaw):
                    continue  # the outline so far might reach under a finger: not this direction
                if self._turn_clear(touches, supports, centre):
                    # The outline felt so far lies well inside the fingers' circle: turn down there.
                    yield from self._turn_to(down_pose((*centre, z_probe), yaw), p.taxel_force_n)
                    if self._result is not None and self._result.touched:
                        yield from self._rise(top + 0.02 + TIP_BELOW_TCP)
                        continue
                else:
                    yield from self._rise(top + 0.02 + TIP_BELOW_TCP)
                    yield from self._turn_to(
                        down_pose((centre[0], centre[1], top + 0.02 + TIP_BELOW_TCP), yaw)
                    )
            # Where the straddles go next, from the centre: across the strip, or towards a finger.
            shifts = [np.zeros(2), 0.02 * x_dir, -0.04 * x_dir] if k == 0 else [np.zeros(2)]
            followed = False  # a finger came down onto a top and the straddles moved towards it
            for n_try, shift in enumerate(shifts):
                if self._over_budget():
                    break
                if np.any(shift):
                    yield from self._rise(top + 0.02 + TIP_BELOW_TCP)
                    centre = centre + shift
                    # Across the strip the fingers' edges lead, where no taxel is: stopped when
                    # the wrist feels them held back (seed 115: a finger left resting on a box's
                    # top edge pushed it over at 160 N under the default 15 N guard).
                    yield from self._line_to(
                        np.array([*centre, top + 0.02 + TIP_BELOW_TCP]),
                        p.return_speed_m_s,
                        "across",
                        GuardSpec(ALL_PADS, wrench_force_n=p.wrench_force_n),
                        against=True,
                    )
                    if self._result is not None and self._result.touched:
                        break  # something stands higher than the top there: no straddle under it
                # Along the line the centre is a guess towards the far side: slide past it.
                found = yield from self._straddle(
                    centre,
                    yaw,
                    z_probe,
                    top,
                    touches,
                    0.02 if k == 0 else -0.005,
                    known_top=height is not None,
                )
                if follow_finger and k == 0 and self._finger_on_top is not None:
                    # A finger's end came down onto a top: the bottom had landed on its rim
                    # (seed 159: a can 5.5 cm along the closing axis), so its centre lies between
                    # there and that finger, within the top's reach of the finger. The straddles
                    # start again half way, where the slides along the axis find both sides (the
                    # finger itself would be as far off the other way; the wrench's pressed point
                    # wanders by 2-3 cm from landing to landing).
                    midway = centre + 0.5 * (self._finger_on_top - centre)
                    return (yield from self._fingers(h, midway, supports, top, yaw0, follow_finger=False))
                if k == 0 and self._finger_on_top is not None and not followed and n_try + 1 < len(shifts):
                    # The same where the straddles stand where the top was landed on (they may not
                    # start again): the next goes half way to that finger instead of across the
                    # strip, once (a can 11 cm across the line from its guess: the bottom met its
                    # rim, three straddles across the strip each put a finger on its top, and the
                    # can was left unknown).
                    followed = True
                    shifts[n_try + 1] = 0.5 * (self._finger_on_top - centre)
                    continue
                held = self._held_ahead if follow_finger and k == 0 and not found else None
                if held is not None and not self._duplicate(held, 0.01):
                    # Neither finger's taxels felt a side, but a finger's outer face, where no
                    # taxel is, was held back: something stands just beyond the fingers (seed
                    # 149: a box 14 cm past a guess that the near side of another had placed;
                    # the top felt was that other's, and a finger came down onto the box's top
                    # at 167 N). The straddles start again past that face, at the size class's
                    # middle half-width, where the gripper's bottom lands on its top; the near
                    # side and the top felt were not this object's.
                    away = np.asarray(held) - centre
                    past = np.asarray(held) + self._mid_half() * away / np.linalg.norm(away)
                    beyond = yield from self._fingers(
                        h, past, [], None, yaw0, find_top=True, follow_finger=False
                    )
                    self._nothing_below = False  # what the landing past the face met: not the centre's
                    if beyond is not None:
                        return beyond
                    # No top past the face: what held it back was near the strip, not beyond it
                    # (explore_four seed 222: a box's corner 6 cm across the line brushed the
                    # finger's side edge). The straddles here once more, felt as they come, and
                    # the top felt under the bottom is looked for along the line across.
                    return (yield from self._fingers(h, centre, supports, top, yaw0, follow_finger=False))
                touches += found
                if len(found) == 2:  # re-centre along this direction
                    mid = 0.5 * (np.dot(found[0].point, w) + np.dot(found[1].point, w))
                    centre = centre + (mid - float(centre @ w)) * w
                offsets = [t.across for t in found if t.across is not None]
                if k == 0 and offsets:
                    across = float(np.mean(offsets))
                    if abs(across) < EDGE_ACROSS_M or n_try >= 2:
                        # The strip runs through it, and the taxels say how far off its middle.
                        centre = centre + across * x_dir
                        break
                    # At the pad's edge: the middle lies at least that far off, maybe more. Once
                    # 1.2 cm there and 1 cm more, the straddles swung from side to side about a can
                    # 1.2 cm off (three_objects seed 10: three straddles before the turn).
                    shifts[n_try + 1 : n_try + 2] = [math.copysign(EDGE_SHIFT_M, across) * x_dir]
                elif found:
                    break
        fit = fit_footprint(touches, tuple(centre), supports)
        if find_top and fit is None and not self._over_budget():
            # A top under pad 10, and too few sides between the fingers for an outline: the
            # bottom's edge landed on a rim (seed 138: a can's, 9 cm across the line).
            beside = yield from self._rim_side(h, landed_at, yaw0)
            if beside is not None:
                rim_top, rim_centre = beside
                return (yield from self._fingers(h, rim_centre, supports, rim_top, yaw0, follow_finger=False))
        refined = self._refined(h, fit, centre, height, touches, supports)
        if self.hand_off and self._last_one:
            yield from self._face_for_grasp(refined, touches, supports, z_probe)
        else:
            yield from self._rise_clear()  # in one go: whatever comes next starts from above it all
        return refined

    def _face_for_grasp(
        self, h: Hypothesis, touches: list[Touch], supports: list[Support], z_probe: float
    ) -> Iterator[_Step]:
        """A box the grasp takes from here: the open fingers turn about it to the faces it closes
        on, as between the probing directions. The last direction probed is rarely one (seed 7's
        box: 40 deg off), and from a direction more than 3 deg off the grasp rises, turns above
        the box and comes down again (6 s)."""
        if h.shape != "box" or not self._turn_clear(touches, supports, np.asarray(h.position)):
            return
        assert self._robot is not None
        tool = self._tcp(self._robot.sense())
        here = math.atan2(tool[1, 1], tool[0, 1])
        yaw, _ = closing_candidates(as_estimate(h), here, stay=True)[0]
        if abs(math.remainder(yaw - here, math.pi)) <= math.radians(1.0):
            return
        yield from self._turn_to(down_pose((*h.position, z_probe), yaw), self.params.taxel_force_n)
        if self._result is not None and self._result.touched:
            yield from self._rise_clear()  # it met something: the grasp comes from above

    def _rim_side(self, h: Hypothesis, at: np.ndarray, yaw: float) -> Iterator[_Step]:
        """Pad 10 landed on a top at `at` that the fingers' strip missed: landed again and
        pressed, the wrench says to which side across the line it lies. (top z, the centre to
        straddle from), or None if it cannot say.

        Only the side is taken (`pressed_side`). The near side still holds along the line;
        across it the top's rim lay under the bottom's edge, so the object's centre lies beyond
        that edge by about the narrowest half-width, and the first straddle's taxels centre it.
        """
        landed = yield from self._body_top(at, yaw, h)
        if landed is None or landed.top is None or landed.wrench is None:
            return None
        side = pressed_side(landed.wrench)
        if side is None:
            return None
        assert self._robot is not None
        x_dir = self._tcp(self._robot.sense())[:2, 0]  # the tool's x: across the finger pads
        beyond = rm.GRIPPER_BODY_SIZE[0] / 2 + rm.PAD_THICKNESS + self.params.min_half_width
        return landed.top, at + side * beyond * x_dir

    def _over_top_to(self, centre: np.ndarray, top: float, yaw: float) -> Iterator[_Step]:
        """From just off a top to over centre, the fingertips 2 cm above that top, closing along
        yaw: whether it got there (a touch on the way: no)."""
        if not (yield from self._shift_over(centre, top)):
            return False
        yield from self._turn_to(down_pose((centre[0], centre[1], top + 0.02 + TIP_BELOW_TCP), yaw))
        return self._result is not None and not self._result.touched

    def _straddle(
        self,
        centre: np.ndarray,
        yaw: float,
        z_probe: float,
        top: float,
        known: list[Touch],
        beyond: float = -0.005,
        known_top: bool = True,
    ) -> Iterator[_Step]:
        """Down to the probe height around centre, then a slide each way; the touches found.

        `known_top` False: the gripper's bottom may land on a top on the way down, as slowly as
        when it looks for one."""
        p = self.params
        guard = GuardSpec(ALL_PADS, wrench_force_n=p.wrench_force_n)
        assert self._robot is not None
        above = top + 0.02 + TIP_BELOW_TCP
        here = self._tcp(self._robot.sense())[:3, 3]
        if here[2] > above + 0.01:  # down to just above the top, quickly
            yield from self._line_to(np.array([*centre, above]), p.rise_speed_m_s, "down", guard)
        if np.linalg.norm(here - np.array([*centre, z_probe])) < 1e-3:  # there already (off a top)
            self._result = _Result(False, "", self._robot.sense(), 0.0)
        else:
            speed = p.descend_speed_m_s if known_top else p.tip_top_speed_m_s
            yield from self._line_to(
                np.array([*centre, z_probe]), speed, "descend", guard, taxel_n=p.taxel_force_n
            )
        self._finger_on_top = None
        self._held_ahead = None
        if self._result is not None and self._result.touched:  # brushed something going down
            if self._result.reason.startswith("taxels"):
                self._finger_on_top = self._stopped_finger(self._result)
            yield from self._rise(top + 0.02 + TIP_BELOW_TCP)
            return []
        found = []
        for sign in (1.0, -1.0):
            touch = yield from self._slide(centre, yaw, sign, z_probe, [*known, *found], beyond)
            if touch is not None:
                found.append(touch)
        return found

    def _land_on_top(self, centre: np.ndarray, z_lowest: float) -> Iterator[_Step]:
        """From above everything, the open gripper down around centre until its soft bottom
        (pad 10) meets the top between the fingers; the top's z, or None (nothing felt).

        Quickly while the fingertips are above the tallest object expected, at the fingers'
        descending speed while only they could meet something, slowly (`tip_top_speed_m_s`)
        once pad 10 is below the tallest top; the taxels guard the fingers all the way. A
        soft pad landing straight down on a top cannot tip, push or break anything. Where
        the gripper ends when nothing was felt: the TCP at z_lowest (`_nothing_below` True:
        no object stands between the open fingers).
        """
        z_max = self.workcell.table_height + self.workcell.max_object_height + 0.01
        guard = GuardSpec(ALL_PADS, wrench_force_n=self.params.wrench_force_n)
        assert self._robot is not None
        self._nothing_below = False
        blips = 0
        stages = list(self._top_stages(z_max, z_lowest))
        while stages:
            z, speed, what, taxels = stages.pop(0)
            if self._tcp(self._robot.sense())[2, 3] <= z + 1e-3:
                continue
            yield from self._line_to(np.array([*centre, z]), speed, what, guard, taxel_n=taxels)
            result = self._result
            assert result is not None
            if result.reason.startswith("no line"):
                return None
            if not result.touched:
                continue
            felt = result.reason.startswith("wrench") or result.reason.startswith("pad 10")
            if what != "top" or not felt:  # a finger or the arm met something: no top here
                yield from self._rise(z_max + TIP_BELOW_TCP)
                return None
            # Stopped by pad 10's reading with the wrist unloaded: held still, a top keeps
            # pressing pad 10; one sample of noise over the threshold (explore seed 115's +3 Pa)
            # is gone, and the way down goes on.
            unloaded = -float(result.snap.wrench[2]) < MIN_FORCE_N
            pad_only = result.reason.startswith("pad 10") and unloaded and blips < BLIP_RETRIES
            if pad_only and not (yield from self._bottom_still_pressed()):
                blips += 1
                stages.insert(0, (z, speed, what, taxels))
                continue
            return float(self._tcp(result.snap)[2, 3]) + BODY_ABOVE_TCP + result.speed * TOP_DELAY_S
        self._nothing_below = True
        return None

    def _bottom_still_pressed(self) -> Iterator[_Step]:
        """Whether pad 10, stopped by its reading, still feels what stopped it once held still
        for a few of its samples (a real top stays pressed; a blip of noise has passed)."""
        assert self._robot is not None
        yield _Hold("hold", HOLD_S)
        return self._bottom_pressed(self._robot.sense())

    def _bottom_pressed(self, snap: Snapshot) -> bool:
        """Whether pad 10, the gripper's soft bottom, reads over its calibrated threshold."""
        calibration = self.bb.get("calibration") if self.bb.exists("calibration") else None
        return calibration is None or 10 in set(int(x) for x in calibration.touched(snap.pad_pressure))

    def _top_stages(self, highest: float, z_lowest: float) -> tuple[_Stage, ...]:
        """The open gripper's way down onto a top no higher than `highest`: (TCP z, speed, what,
        taxel limit) per stage, down to the TCP at z_lowest.

        Quickly while the fingertips are above the highest top, at the fingers' descending
        speed while only they could meet something, slowly once pad 10 is below it. Twice the
        probing threshold on the taxels: over seconds of descent the noise of 156 taxels now
        and then passes the probing one with nothing there (a finger meeting a top edge at
        these speeds still stops well before it presses hard).
        """
        p = self.params
        taxel_n = 2 * p.taxel_force_n
        return (
            (highest + TIP_BELOW_TCP, p.rise_speed_m_s, "down", None),
            (highest - BODY_ABOVE_TCP, p.descend_speed_m_s, "descend", taxel_n),
            (z_lowest, p.tip_top_speed_m_s, "top", taxel_n),
        )

    def _turn_clear(self, touches: list[Touch], supports: list[Support], centre: np.ndarray) -> bool:
        """Whether the open fingers can turn about the vertical through centre, and move there
        from where the tool is, at the probing height: the fitted outline, grown by its doubt and
        a margin, lies inside the circle the finger pads' faces sweep, from both."""
        assert self._robot is not None
        snap = self._robot.sense()
        fit = fit_footprint(touches, tuple(centre), supports)
        if fit is None:
            return False
        c = np.array(fit.center)
        if fit.shape == "cylinder":
            outline = c[None, :] + fit.size[0] / 2 * np.array(
                [[math.cos(a), math.sin(a)] for a in np.linspace(0.0, math.tau, 16, endpoint=False)]
            )
        else:
            cy, sy = math.cos(fit.yaw), math.sin(fit.yaw)
            corners = [(sa * fit.size[0] / 2, sb * fit.size[1] / 2) for sa in (-1, 1) for sb in (-1, 1)]
            outline = c + np.array([(a * cy - b * sy, a * sy + b * cy) for a, b in corners])
        margin = 2 * fit.rms + 0.012
        for axis in (centre, self._tcp(snap)[:2, 3]):
            if float(np.max(np.linalg.norm(outline - axis, axis=1))) + margin >= snap.gripper_width / 2:
                return False
        return True

    def _fingers_clear(
        self, touches: list[Touch], supports: list[Support], centre: np.ndarray, yaw: float
    ) -> bool:
        """Whether fingers opened around centre along yaw stay clear of the outline felt so far.

        The outline is what fits the touches so far, grown by the fit's doubt; with too few
        touches for a fit, the widest object of the size class around the centre.
        """
        p = self.params
        assert self._robot is not None
        w = np.array([math.cos(yaw), math.sin(yaw)])
        half = self._robot.sense().gripper_width / 2
        fit = fit_footprint(touches, tuple(centre), supports)
        if fit is None and len(supports) >= 3:  # a disc touching the sides felt with the pads
            normals = np.array([x.normal for x in supports])
            a = np.hstack([normals, -np.ones((len(supports), 1))])
            sol, *_ = np.linalg.lstsq(a, np.array([x.offset for x in supports]), rcond=None)
            reach = float(sol[2]) * math.sqrt(2) + 0.006  # a box as wide would reach this far
            offset = float((sol[:2] - centre) @ w)
        elif fit is None and (a := _one_axis(touches)) is not None:
            # Both sides along one closing axis a only (from above, no pads felt a side): the
            # object lies in that strip and, no wider than the size class, within max_half_width
            # across it (a box with sides at most 2 max_half_width, as narrow as felt along a).
            along = np.array([t.point for t in touches]) @ a
            c, s = abs(float(a @ w)), abs(float(a[0] * w[1] - a[1] * w[0]))
            reach = float(np.ptp(along)) / 2 * c + p.max_half_width * s + 0.004
            offset = (float(along.max() + along.min()) / 2 - float(centre @ a)) * float(a @ w)
        elif fit is None:
            reach = p.max_half_width * math.sqrt(2)
            offset = 0.0
        else:
            c = np.array(fit.center)
            if fit.shape == "cylinder":
                reach = fit.size[0] / 2
            else:
                a, b = fit.size[0] / 2, fit.size[1] / 2
                rel = yaw - fit.yaw
                reach = a * abs(math.cos(rel)) + b * abs(math.sin(rel))
            reach += 2 * fit.rms + 0.004
            offset = float((c - centre) @ w)
        return reach + abs(offset) + 0.008 < half

    def _refined(
        self,
        h: Hypothesis,
        fit: FootprintFit | None,
        centre: np.ndarray,
        height: float | None,
        touches: list[Touch],
        supports: list[Support],
    ) -> Hypothesis:
        n = len(touches) + len(supports)
        height = float(height) if height is not None else h.height
        if fit is not None and max(fit.size) > 2 * self.params.max_half_width + 0.02:
            fit = None  # beyond the size class: touches no one outline explains (one a blip)
        if fit is None:
            # Too few touches for a shape. Sides felt from two ways (the near side and a side
            # across the line, or the pads' sides) pin the centre down; sides all along one
            # line, or one at most (a top felt and no side, or only the near one: pad 8 is 22
            # cm long across the line), leave it a guess across that line (seed 143: the
            # bottom's corner on a rim 10 cm off; 138: a top at the bottom's edge, 9 cm across
            # the line; three_objects seed 39 without a side probe: the near side and one
            # finger's edge, both along the line, and the can 4.9 cm across it), so it explains
            # no contact (`Hypothesis.explains`): the top is looked for along the line across
            # (`_outline_along`), and the next clustering takes its contacts up again.
            unsure = not _two_ways([t.direction for t in touches] + [s.normal for s in supports])
            return h.with_(
                position=(float(centre[0]), float(centre[1])),
                height=height,
                localized=True,
                probes=n,
                confidence=min(h.confidence, UNSURE_CONFIDENCE) if unsure else max(h.confidence, 0.6),
                uncertainty=(0.05, 0.05) if unsure else (0.02, 0.02),
            )
        spread = 2 * fit.rms + 0.002
        return h.with_(
            position=fit.center,
            size=fit.size,
            yaw=fit.yaw,
            height=height,
            shape=fit.shape,
            localized=True,
            probes=n,
            confidence=float(min(1.0, 0.7 + 0.03 * n)),
            uncertainty=(spread, spread),
        )

    def _slide(
        self,
        centre: np.ndarray,
        yaw: float,
        sign: float,
        z: float,
        known: list[Touch],
        beyond: float = -0.005,
    ) -> Iterator[_Step]:
        """Slide along sign * (closing axis) until a finger pad meets the object; the touch, or None.

        Quickly up to where the object could start (the widest of the size class, or a little
        short of the outline felt so far), then at the probing speed.
        """
        p = self.params
        assert self._robot is not None
        u = sign * np.array([math.cos(yaw), math.sin(yaw)])
        width = self._robot.sense().gripper_width
        guard = GuardSpec(ALL_PADS, wrench_force_n=p.wrench_force_n)
        taxel_n = p.taxel_force_n
        # The trailing finger's face starts width/2 behind the TCP; the object's side along -u:
        reach_side = p.max_half_width
        if len(known) >= 2:
            pts = np.array([t.point for t in known])
            reach_side = float(np.max((centre - pts) @ u)) + 0.01
        free = max(0.0, width / 2 - reach_side - 0.02)
        if free > 0.005:
            quick = np.array([*(centre + free * u), z])
            yield from self._line_to(
                quick, p.approach_probe_speed_m_s, "probe", guard, check=False, taxel_n=taxel_n, against=True
            )
            if self._result is not None and self._result.touched:
                pass  # touched early: handled below as the touch
        end = np.array([*(centre + (width / 2 + beyond) * u), z])
        if self._result is None or not self._result.touched or free <= 0.005:
            yield from self._line_to(
                end, p.probe_speed_m_s, "probe", guard, check=False, taxel_n=taxel_n, against=True
            )
        # Only the finger ahead felt something, barely: most often its rest reading had drifted
        # over a long slow slide (nothing stands beyond it where it came from). Once, from a
        # fresh rest: a real touch there presses harder at once and stops it again.
        ahead = "left" if sign > 0 else "right"
        result = self._result
        if (
            result is not None
            and result.touched
            and result.reason.startswith(f"taxels {ahead} ")
            and float(window_load(result.snap.taxels, self._rest_taxels()).max()) < 2 * taxel_n
        ):
            self._taxel_history.clear()
            yield from self._line_to(
                end, p.probe_speed_m_s, "probe", guard, check=False, taxel_n=taxel_n, against=True
            )
        result = self._result
        assert result is not None
        touch = None
        if result.touched and result.reason.startswith("held back") and self._held_ahead is None:
            # The finger ahead met something with its outer face: beyond the fingers.
            held = self._tcp(result.snap)[:2, 3] + (result.snap.gripper_width / 2 + rm.FINGER_THICKNESS) * u
            self._held_ahead = (float(held[0]), float(held[1]))
        if result.touched and result.reason.startswith("taxels"):
            snap = result.snap
            tcp = self._tcp(snap)
            correction = result.speed * (TAXEL_DELAY_S + self._stop_time() / 2)
            y_tool = tcp[:3, 1]
            # The finger behind the motion meets the object: the left one (+y) when sliding along -y.
            # The one ahead pressed from outside is no side of this object (something else).
            finger = 0 if sign < 0 else 1
        if (
            result.touched
            and result.reason.startswith("taxels")
            and ("left", "right")[finger] in result.reason
        ):
            face = tcp[:3, 3] + (1 if finger == 0 else -1) * y_tool * snap.gripper_width / 2
            face[:2] -= correction * u
            across = taxel_offset(snap.taxels[finger])
            if across is not None:
                face += across * tcp[:3, 0]
            x_tool = tcp[:2, 0] / max(float(np.linalg.norm(tcp[:2, 0])), 1e-9)
            touch = Touch(
                (float(face[0]), float(face[1])),
                (float(u[0]), float(u[1])),
                float(face[2]),
                across,
                (float(x_tool[0]), float(x_tool[1])),
            )
            self.bb.touches = [*self.bb.touches, touch]
        yield from self._line_to(np.array([*centre, z]), p.return_speed_m_s, "back", None, check=False)
        return touch


def _two_ways(directions: list[tuple[float, float]]) -> bool:
    """Whether sides were felt from two ways at least 30 deg apart (not all along one line)."""
    if len(directions) < 2:
        return False
    a = np.asarray(directions[0], dtype=float)
    return any(abs(a[0] * d[1] - a[1] * d[0]) > 0.5 for d in np.asarray(directions[1:], dtype=float))

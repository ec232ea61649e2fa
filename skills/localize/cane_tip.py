"""Localization from the cane tip: wrist pad 8 extended to an object's near side, pads 9 and 7
turned against its sides, pad 8 lowered onto its top; the tip's shapes and landings.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np

from robots import model as rm
from robots.frames import link_poses, pad_poses
from skills.guards import GuardSpec
from skills.hypothesis import Hypothesis
from skills.localize.outline import (
    _pads_in,
)
from skills.localize.steps import (
    ALL_PADS,
    PAD7_RIGHT,
    PAD8,
    PAD8_LATERAL,
    PAD8_RADIUS,
    PAD9_LATERAL,
    PAD9_RADIUS,
    PAD_DELAY_S,
    TOP_DELAY_S,
    _Move,
    _Result,
    _Step,
)
from skills.probe import Support
from skills.sweep_plan import TOP_BRUSH_M, ArmShape, footprint, heading, hover_shape, pan_for


class CaneTipProbes:
    """The cane-tip probes of `LocalizeHypotheses` (it provides the motion steps they yield)."""

    def _near_side(self, h: Hypothesis) -> Iterator[_Step]:
        """Extend the cane tip along the line through h until pad 8 meets it.

        Returns (line direction u, the near side's offset along u, the pan), or None.
        """
        p = self.params
        lines = self._lines(h)
        if not lines:
            self.feedback_message = f"{h.name}: other hypotheses stand in the way of every approach"
            return "blocked"
        for _crowded, arm, u, start, end in lines[:3]:
            if self._over_budget():
                break
            pan = pan_for(arm)
            landed = yield from self._tip_land(ArmShape("tip", start, p.tip_wrist_z), pan)
            if not landed:
                continue
            reaches = np.arange(start, end, 0.01)
            path = np.array([ArmShape("tip", R, p.tip_wrist_z).pose(pan) for R in [*reaches, end]])
            yield _Move("extend", path, p.pad_speed_m_s, GuardSpec(ALL_PADS), tool=False)
            result = self._result
            assert result is not None
            self._mark_travelled(reaches, end, result, pan)
            if result.touched and result.reason.startswith(f"pad {PAD8} "):
                pad = pad_poses(result.snap.q, self._base())[PAD8]
                s_in = (
                    float(pad[:2, 3] @ u) + PAD8_RADIUS - result.speed * (PAD_DELAY_S + self._stop_time() / 2)
                )
                yield from self._back_off(pan, s_in - PAD8_RADIUS)
                return u, s_in, pan
            if result.touched:
                # Another pad stopped it (a side pad, 7 or 9): something beside the line, pressed
                # by that pad, which a rise straight up drags along (explore seed 159: pad 7 at
                # +3.8 Pa, and the rise pushed a box 1.3 cm; pad 9 later, 0.7 cm more). Back along
                # the way just come first, off it.
                shape = self._tip_at(self._robot_q())
                if shape is not None:
                    yield from self._back_off(pan, shape.a)
            yield from self._tip_rise(pan)
        return None

    def _back_off(self, pan: float, reach: float) -> Iterator[_Step]:
        """Back along the cane tip's line to 3 cm short of `reach` (the wrist's, m), unguarded:
        the way just come."""
        p = self.params
        retreat = ArmShape("tip", max(0.3, reach - 0.03), p.tip_wrist_z).pose(pan)
        yield _Move("back off", np.array([self._robot_q(), retreat]), p.pad_speed_m_s * 2, None, tool=False)

    def _lines(self, h: Hypothesis) -> list[tuple[float, float, np.ndarray, float, float]]:
        """The approach lines to try: (crowding, arm heading, direction, start and end reach).

        The arm must land and extend clear of the objects localized so far (they would be
        touched first); hypotheses not yet localized may be nearer or further than believed,
        so a line may reach into their believed extent, up to `max_crowding_m`. The clear
        lines first, in order of preference, then the least crowded.
        """
        p = self.params
        c = np.array(h.position, dtype=float)
        r = float(np.linalg.norm(c))
        unc = max(h.uncertainty) + 0.01
        lines = []
        for rank, lateral in enumerate((PAD8_LATERAL, 0.06, 0.16, 0.035, 0.185)):
            if r <= lateral:
                continue
            arm = math.atan2(c[1], c[0]) - math.asin(lateral / r)
            u = np.array([math.cos(arm), math.sin(arm)])
            along = float(c @ u)
            start = max(0.3, along - unc - p.max_half_width - PAD8_RADIUS - 0.02)
            end = min(1.15, along + unc + 0.02)
            poses = [
                ArmShape("tip", R, p.tip_wrist_z).pose(pan_for(arm)) for R in np.arange(start, along, 0.02)
            ]
            if self._crowding(poses, h.name, localized_only=True) > p.crowding_tolerance_m:
                continue
            crowded = self._crowding(poses, h.name)
            if crowded <= p.max_crowding_m:
                lines.append((rank, crowded, arm, u, start, end))
        clear = [line for line in lines if line[1] <= p.crowding_tolerance_m]
        rest = sorted((line for line in lines if line[1] > p.crowding_tolerance_m), key=lambda line: line[1])
        return [line[1:] for line in clear + rest]

    def _mark_travelled(self, reaches: np.ndarray, end: float, result: _Result, pan: float) -> None:
        """The stretch the cane tip extended over freely is ground the sweeps now know (negative
        evidence for the clustering: no object centre there)."""
        coverage = self.bb.get("coverage") if self._coverage_key and self.bb.exists("coverage") else None
        if coverage is None:
            return
        stop = end
        if result.touched:
            shape = self._tip_at(result.snap.q)
            if shape is None:
                return
            stop = shape.a
        travelled = [float(r) for r in reaches if r <= stop] + ([stop] if not result.touched else [])
        if travelled:
            coverage.mark_reaches([ArmShape("tip", R, self.params.tip_wrist_z) for R in travelled], pan)

    def _mid_half(self) -> float:
        return 0.5 * (self.params.min_half_width + self.params.max_half_width)

    def _side(self, u: np.ndarray, s_in: float, guess: np.ndarray, turn: float) -> Iterator[_Step]:
        """Feel one side of the object across the line u with a small base turn.

        turn +1 (counter-clockwise): wrist pad 9, which lies along the arm 0.17 m to its left,
        meets the object's right-hand side; -1 (clockwise): the forearm's pad 7 (or pad 8's
        end cap), at the arm's right, meets its left-hand side. Returns the side as a
        Support, or None.
        """
        p = self.params
        reach = s_in + (0.09 if turn > 0 else 0.05)
        shape = ArmShape("tip", reach, p.tip_wrist_z)
        r = float(np.linalg.norm(guess))
        phi = math.atan2(guess[1], guess[0])
        clear = p.max_half_width + 0.03
        # Where the object's middle sits across the arm: left of pad 9, or right of pad 7.
        if turn > 0:
            lateral_start, lateral_end = PAD9_LATERAL + PAD9_RADIUS + clear, PAD9_LATERAL
        else:
            lateral_start, lateral_end = PAD7_RIGHT - clear, PAD7_RIGHT + PAD9_RADIUS
        if abs(lateral_start) >= r or abs(lateral_end) >= r:
            return None
        start = phi - math.asin(lateral_start / r)
        end = phi - math.asin(lateral_end / r)
        if not (yield from self._tip_land(shape, pan_for(start))):
            return None
        steps = np.linspace(start, end, max(2, int(abs(end - start) / 0.02) + 2))
        path = np.array([shape.pose(pan_for(a)) for a in steps])
        yield _Move("side", path, p.pad_speed_m_s, GuardSpec(ALL_PADS), tool=False)
        result = self._result
        assert result is not None
        support = None
        pads = (9,) if turn > 0 else (7, PAD8)
        felt = _pads_in(result.reason)
        if result.touched and felt and felt[0] in pads:
            arm = float(result.snap.q[0]) - math.pi
            left = np.array([-math.sin(arm), math.cos(arm)])  # the arm's left, in the table plane
            poses = pad_poses(result.snap.q, self._base())
            if turn > 0:  # pad 9's left surface line
                offset, normal = float(poses[9][:2, 3] @ left) + PAD9_RADIUS, left
            elif felt[0] == 7:  # the forearm pad's right surface line
                offset, normal = float(poses[7][:2, 3] @ -left) + rm.MODEL.pads[7].shape.size[0], -left
            else:  # pad 8's right end cap, a flat disc facing right
                cap = poses[PAD8][:2, 3] - poses[PAD8][:2, 2] * rm.MODEL.pads[PAD8].shape.size[1] / 2
                offset, normal = float(cap @ -left), -left
            offset -= result.speed * (PAD_DELAY_S + self._stop_time() / 2)
            support = Support((float(normal[0]), float(normal[1])), offset)
            back = shape.pose(float(result.snap.q[0]) - turn * 0.02 / max(r, 0.3))
            yield _Move("back off", np.array([self._robot_q(), back]), p.pad_speed_m_s * 2, None, tool=False)
        yield from self._tip_rise(float(self._robot_q()[0]))
        return support

    def _crowding(self, poses: list[np.ndarray], exclude: str, localized_only: bool = False) -> float:
        """How far the low pads of these poses would reach into the other hypotheses (m; 0: clear)."""
        others = [x for x in self._hypotheses() if x.name != exclude and (x.localized or not localized_only)]
        if not others or not poses:
            return 0.0
        centres = np.array([x.position for x in others])
        radii = np.array([0.5 * math.hypot(*x.size) + 0.25 * max(x.uncertainty) + 0.01 for x in others])
        tops = np.array(
            [x.height if x.height is not None else self.workcell.max_object_height for x in others]
        )
        worst = 0.0
        for q in poses:
            for pad, T in zip(rm.MODEL.pads, pad_poses(q, self._base()), strict=True):
                bottom = T[2, 3] - self.workcell.table_height - pad.shape.size[0]
                if pad.shape.kind != "cylinder" or bottom > min(tops.max(), self._z_clear):
                    continue
                half = pad.shape.size[1] / 2
                points = T[:2, 3] + np.array([[-half], [0.0], [half]]) * T[:2, 2]  # its ends and middle
                gap = np.linalg.norm(centres - points[:, None, :], axis=2) - radii - pad.shape.size[0]
                gap[:, tops < bottom - 0.01] = np.inf  # this pad passes over that one
                worst = max(worst, float(-gap.min()))
        return worst

    def _top(self, h: Hypothesis, u: np.ndarray, s_in: float, pan: float) -> Iterator[_Step]:
        """Lower pad 8 onto the top just beyond the near side; (the top's z, pad 8's axis ends in
        the table plane: the top lies somewhere under it), or None."""
        p = self.params
        shape = ArmShape("tip", s_in + p.min_half_width, p.tip_wrist_z)
        yield from self._tip_rise(pan)
        hover = self._tip_hover(shape).pose(pan)
        if not (yield from self._joints_to(hover, "over")):
            return None
        low = shape.pose(pan)
        yield _Move(
            "lower", np.array([self._robot_q(), low]), p.top_speed_m_s, GuardSpec(ALL_PADS), tool=False
        )
        result = self._result
        assert result is not None
        top = None
        if result.touched and result.reason.startswith(f"pad {PAD8} "):
            pad = pad_poses(result.snap.q, self._base())[PAD8]
            z = float(pad[2, 3]) - PAD8_RADIUS + result.speed * TOP_DELAY_S
            half = rm.MODEL.pads[PAD8].shape.size[1] / 2
            top = z, pad[:2, 3] - half * pad[:2, 2], pad[:2, 3] + half * pad[:2, 2]
        yield from self._tip_rise(pan)
        return top

    def _tip_land(self, shape: ArmShape, pan: float) -> Iterator[_Step]:
        """Over the tip shape's hover twin at pan, then lower into it; False if it landed on something."""
        hover = self._tip_hover(shape).pose(pan)
        if not (yield from self._joints_to(hover, "over")):
            return False
        low = shape.pose(pan)
        guard = GuardSpec(ALL_PADS)
        # Onto ground the sweeps passed over freely, and clear of every hypothesis: briskly.
        speed = self.params.lower_speed_m_s
        if self._free_under(shape, pan) and self._crowding([low], exclude="") <= 0.0:
            speed = self.params.free_lower_speed_m_s
        start = self._robot_q()
        yield _Move("lower", np.array([start, low]), speed, guard, tool=False)
        assert self._result is not None
        if self._result.touched:
            self._note_landing_stop(start)
            yield from self._tip_rise(pan)
            return False
        return True

    def _free_under(self, shape: ArmShape, pan: float) -> bool:
        """Whether every low pad of the shape at pan lands where the sweeps found no object."""
        if self._coverage_key is None or not self.bb.exists("coverage"):
            return False
        coverage = self.bb.get("coverage")
        if coverage is None:
            return False
        fp = footprint(
            shape, self.workcell.max_object_height + TOP_BRUSH_M, 0.0, tuple(range(11)), inset=False
        )
        # Covered: an object standing there would have been felt (the hypotheses are checked apart).
        # Only a cell neither covered nor explained can spoil it.
        unknown = np.flatnonzero(~(coverage.covered | coverage.explained))
        return not coverage.near_discs(unknown, fp, heading(pan)).any()

    def _tip_rise(self, pan: float) -> Iterator[_Step]:
        """Straight up from a cane-tip pose into its hover twin (the reach kept)."""
        q = self._robot_q()
        shape = self._tip_at(q)
        if shape is None:
            return
        up = self._tip_hover(shape).pose(pan)
        yield _Move("rise", np.array([q, up]), self.params.rise_speed_m_s, None, tool=False)

    def _tip_at(self, q: np.ndarray) -> ArmShape | None:
        """The cane-tip shape the arm is in (its wrist's reach), or None if it is not in one."""
        if abs(q[4] + math.pi / 2) > 1e-3 or link_poses(q)["flange"][2, 2] < 0.9:
            return None
        wrist = link_poses(q)["wrist_1_link"][:3, 3]
        return ArmShape("tip", float(math.hypot(wrist[0], wrist[1])), self.params.tip_wrist_z)

    def _tip_hover(self, shape: ArmShape) -> ArmShape:
        return hover_shape(shape, self._z_clear - self.workcell.table_height, 0.3)

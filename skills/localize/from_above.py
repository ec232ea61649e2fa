"""Localization from above, where the arm cannot come low along any line: the gripper's soft
bottom pressed onto the top, the wrench telling where on the bottom it pressed.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import NamedTuple

import numpy as np

from skills.guards import GuardSpec
from skills.hypothesis import Hypothesis
from skills.localize.outline import (
    _inside,
)
from skills.localize.steps import (
    ALL_PADS,
    BLIP_RETRIES,
    BODY_ABOVE_TCP,
    HOLD_S,
    PRESS_M,
    PRESS_N,
    PRESS_SPEED_M_S,
    TIP_BELOW_TCP,
    _Grip,
    _Hold,
    _Result,
    _Step,
)
from skills.top_press import BOTTOM_BELOW_SENSOR, FINGER_END_BELOW_SENSOR, MIN_FORCE_N, pressed_point


class _Landed(NamedTuple):
    """What a landing of the open gripper met: a top under pad 10 (its z, where it pressed, and
    the wrench held pressing), or a finger's end stopped on something (top None, the finger's xy)."""

    top: float | None
    at: np.ndarray
    wrench: np.ndarray | None = None


class FromAbove:
    """The from-above probes of `LocalizeHypotheses` (it provides the motion steps they yield)."""

    def _from_above(self, h: Hypothesis) -> Iterator[_Step]:
        """Localize h with the gripper alone: the `approach` "from_above", and for an object the
        low arm cannot reach along any line.

        The gripper comes down slowly with its fingers wide open and closing across the line
        the centre is least sure of, at points along that line (the middle first, then out
        to the doubt), until pad 10 on the body's bottom lands on the top between the
        fingers: a soft landing straight down, felt at once by the wrist, that cannot tip,
        push or break anything (closed fingertips are rigid: they broke a glass at 290 N).
        The body's bottom is 10 cm long along the line, so landings 5 cm apart leave no gap;
        then the taxel straddles as for any other. Returns the refined hypothesis, None if
        no landing met a top, h if no point could be tried.
        """
        p = self.params
        self._sync_obstacles(exclude=h.name)  # the moves come down onto it
        axis = np.array(h.axis, dtype=float)
        axis /= max(float(np.linalg.norm(axis)), 1e-9)
        line_yaw = float(math.atan2(axis[1], axis[0]))
        yaw = line_yaw + math.pi / 2  # the fingers close across the doubtful line
        guess = np.array(h.position, dtype=float)
        reach = max(h.uncertainty[0], p.landing_step_m)
        offsets = [0.0]
        for k in range(1, int(reach / p.landing_step_m + 0.5) + 1):
            offsets += [k * p.landing_step_m, -k * p.landing_step_m]
        points = [guess + along * axis for along in offsets]
        landed, tried = yield from self._first_top(h, points, yaw, shift=True)
        if landed is None:
            yield from self._rise_clear()
            return None if tried else h
        return (yield from self._fingers(h, landed.at, [], landed.top, line_yaw, over_top=landed.top))

    def _first_top(
        self,
        h: Hypothesis,
        points: list[np.ndarray],
        yaw: float,
        near: float | None = None,
        shift: bool = False,
    ) -> Iterator[_Step]:
        """Land at each point in turn (but on another hypothesis' top) until a landing meets a
        top: (that `_Landed`, or None; how many points were tried). `shift`: see `_landing_from`."""
        tried = 0
        for point in points:
            if self._over_budget():
                break
            if any(_inside(tuple(point), x, 0.03) for x in self._hypotheses() if x.name != h.name):
                continue  # that is another object's top
            tried += 1
            landed = yield from self._landing_from(point, yaw, h, near, shift)
            if landed is not None:
                return landed, tried
        return None, tried

    def _top_along(
        self, h: Hypothesis, span: tuple[np.ndarray, np.ndarray], top: float, tried: np.ndarray
    ) -> Iterator[_Step]:
        """Land the gripper's bottom at points along span, where a top at about `top` was felt
        somewhere (under pad 8, or the bottom's edge), nearest `tried` first (tried already); the
        fingers close along the span, so the bottom's 10 cm lie along it and landings
        `landing_step_m` apart leave no gap. (Where the top's landings led, its z), or None.
        """
        p = self.params
        a, b = span
        length = float(np.linalg.norm(b - a))
        n = max(1, int(length / p.landing_step_m + 0.5))
        points = [a + (b - a) * k / n for k in range(n + 1)]
        points.sort(key=lambda x: float(np.linalg.norm(x - tried)))
        points = [x for x in points if np.linalg.norm(x - tried) >= 0.03]
        yaw = math.atan2(b[1] - a[1], b[0] - a[0]) + math.pi / 2
        self._sync_obstacles(exclude=h.name)  # the moves come down onto it
        landed, _ = yield from self._first_top(h, points, yaw, top)
        return None if landed is None else (landed.at, landed.top)

    def _landing_from(
        self, point: np.ndarray, yaw: float, h: Hypothesis, near: float | None = None, shift: bool = False
    ) -> Iterator[_Step]:
        """Pad 10 landed on a top at point, or where the landings there lead (`at`: its centre),
        or None if none met a top.

        Pressed near the bottom's edge, the top reaches out beyond it: land again over where it
        pressed, until the top presses near the middle (its centre). A finger stopped on
        something: a top stands under that finger; the bottom lands there (unless the bottom
        has felt a top already: a finger then met its rim). `near`: the top's z, if felt already.
        `shift`: the landings again move over from just off the top (`_body_top`'s `over_top`);
        from above only: the cane tip's search along the line across keeps landing from above
        everything (there a shifted landing put a fingertip onto a can's top at 96 N, in
        `test_a_top_felt_beside_the_fingers_strip_is_looked_for_along_the_line_across`).
        """
        landed = yield from self._body_top(point, yaw, h, near)
        for _ in range(2):
            if landed is None or np.linalg.norm(landed.at - point) < 0.02 or self._over_budget():
                break
            point = landed.at
            again = yield from self._body_top(point, yaw, h, near, over_top=landed.top if shift else None)
            if again is not None and (again.top is not None or landed.top is None):
                landed = again
            elif landed.top is None:
                landed = None
        return landed if landed is not None and landed.top is not None else None

    def _body_top(
        self,
        point: np.ndarray,
        yaw: float,
        h: Hypothesis,
        near: float | None = None,
        over_top: float | None = None,
    ) -> Iterator[_Step]:
        """The open gripper lowered at point until pad 10's bottom meets a top (`at`: its centre).

        Quickly until the fingertips are at the highest top there can be, at the fingers'
        descending speed until pad 10 is, then slowly to the lowest; the wrist's wrench (pad 10
        hangs on the gripper, beyond the sensor) stops it at the first touch, and the taxels at
        a finger's (a finger on a top is no top under the bottom: the top's height would be a
        finger too high, and the fingers would come down onto it again). Pressed a little
        firmer and held still, the wrench says where under the flat bottom the top pressed
        (`skills.top_press`): its centre, to a few mm, so the fingers then come down clear of
        its rim. None: no top there; (None, the finger's xy): a finger's end stopped on
        something below the tallest top, where the bottom may land instead. No guard stops a
        rigid finger end gently (the arm's stiffness: 365, 118 and 65 N on a can's top at 3, 1
        and 0.5 cm/s, in the first physics step), so the next landing puts the soft bottom there.
        A pad 10 reading that pressing does not bear out was a blip: the way down goes on.
        `near`: the top's z, felt already elsewhere: the bottom goes no lower than 3 cm below it.
        `over_top`: the z of the top the bottom has just risen off, its edge pressed: the gripper
        moves over from there (`_shift_over`) and comes down slowly from 2 cm above that top
        only (from above everything, a landing again took 5.5 s; the top stays where it was).
        """
        p = self.params
        z0 = self.workcell.table_height
        yield _Grip("open", p.open_width_m)
        highest = z0 + self.workcell.max_object_height + 0.01
        if over_top is not None and (yield from self._shift_over(point, over_top)):
            highest = min(highest, over_top + 0.02)
            near = over_top if near is None else near
        elif not (yield from self._move_above(point, yaw)):
            return None
        least = h.min_height if h.min_height is not None else 0.0
        lowest = z0 + max(least, p.min_top_m) - 0.01
        if near is not None:
            lowest = max(lowest, near - 0.03)
        guard = GuardSpec(ALL_PADS, wrench_force_n=p.wrench_force_n)
        assert self._robot is not None
        for _ in range(1 + BLIP_RETRIES):
            result = None
            # Stages the TCP is below already are passed: after a blip the way down goes on.
            for z, speed, what, taxels in self._top_stages(highest, lowest - BODY_ABOVE_TCP):
                if self._tcp(self._robot.sense())[2, 3] <= z + 1e-3:
                    continue
                yield from self._line_to(np.array([*point, z]), speed, what, guard, taxel_n=taxels)
                result = self._result
                assert result is not None
                if result.touched:
                    break
            if result is None:
                return None
            # Above the tallest object expected (a blip, or a start), or a finger: no top here.
            high = what != "top"
            landed, blip = None, False
            felt = result.reason.startswith("wrench") or result.reason.startswith("pad 10")
            if result.touched and result.reason.startswith("taxels") and what in ("descend", "top"):
                landed = _Landed(None, self._stopped_finger(result))
            if result.touched and felt and not high:
                z_tcp = float(self._tcp(result.snap)[2, 3])
                wrench, bottom = yield from self._firm_wrench()
                tcp = self._tcp(self._robot.sense())
                if bottom:
                    top, depth = z_tcp + BODY_ABOVE_TCP, BOTTOM_BELOW_SENSOR
                elif -float(wrench[2]) >= MIN_FORCE_N:  # a finger's rigid end met a top: under it
                    top, depth = z_tcp - TIP_BELOW_TCP, FINGER_END_BELOW_SENSOR
                else:  # nothing firm: pad 10 untouched and the wrist unloaded once pressed, its
                    # first reading was a blip (seed 115: +3 Pa; taken for a finger on a top 13 cm
                    # too low, the fingers came down fast onto the box standing there): on down
                    top, blip = None, True
                if top is not None:
                    at = pressed_point(wrench, tcp, depth)
                    landed = _Landed(top, point if at is None else at, wrench)
            if not blip:
                break
        if result.touched and felt and not high:
            # Off the top first: a guard started while pressing lets the rise go.
            up = self._tcp(self._robot.sense())[:3, 3] + np.array([0.0, 0.0, 0.02 + PRESS_M])
            yield from self._line_to(up, p.return_speed_m_s, "off the top", GuardSpec(ALL_PADS), check=False)
        self.feedback_message = f"top: {result.reason or 'nothing'}"
        return landed

    def _shift_over(self, xy: np.ndarray, top: float) -> Iterator[_Step]:
        """From just off a top felt here to over xy, the fingertips 2 cm above that top: straight
        up, then a line across, guarded (a finger's outer face held back: False, and nothing
        moved across). No planned move above everything: the fingers pass over that top only."""
        p = self.params
        z = top + 0.02 + TIP_BELOW_TCP
        yield from self._rise(z)
        yield from self._line_to(
            np.array([xy[0], xy[1], z]),
            p.return_speed_m_s,
            "across",
            GuardSpec(ALL_PADS, wrench_force_n=p.wrench_force_n),
            against=True,
        )
        result = self._result
        return result is not None and not result.touched and not result.reason.startswith("no line")

    def _stopped_finger(self, result: _Result) -> np.ndarray:
        """The xy of the finger whose taxels stopped a move (the left finger is the tool's +y)."""
        tcp = self._tcp(result.snap)
        side = -1.0 if result.reason.startswith("taxels right") else 1.0
        return tcp[:2, 3] + side * tcp[:2, 1] * result.snap.gripper_width / 2

    def _firm_wrench(self) -> Iterator[_Step]:
        """Pad 10 pressed a few mm further onto the top it met, then the wrench held still.

        Returns (the mean wrench, whether pad 10 is pressed: else a finger met the top, and a
        rigid finger is pressed no further)."""
        assert self._robot is not None
        snap = self._robot.sense()
        if -float(snap.wrench[2]) < PRESS_N:
            # Pad 10 already touches: only the other pads, the wrench and the fingers guard it.
            press = GuardSpec(tuple(x for x in ALL_PADS if x != 10), wrench_force_n=PRESS_N)
            down = self._tcp(snap)[:3, 3] - np.array([0.0, 0.0, PRESS_M])
            yield from self._line_to(
                down, PRESS_SPEED_M_S, "press", press, check=False, taxel_n=2 * self.params.taxel_force_n
            )
        yield _Hold("hold", HOLD_S)
        snap = self._robot.sense()
        return (np.mean(self._held, axis=0) if self._held else snap.wrench), self._bottom_pressed(snap)

"""Precise localization: touching a box from several sides recovers where it is, its size and yaw."""

import itertools
import math
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from types import SimpleNamespace

import numpy as np
import py_trees
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import approx_fprime

from robots import model as rm
from robots.kinematics import wrist_turn
from robots.taxels import TaxelGrid, TaxelParams
from skills.calibrate import CalibrateSkin
from skills.hypothesis import Hypothesis
from skills.localize import LocalizeHypotheses
from skills.localize.behaviour import _known_world
from skills.localize.fingers import FingerProbes
from skills.localize.params import LocalizeParams
from skills.motion.collision import CollisionModel
from skills.motion.obstacles import standing_room
from skills.motion.planner import plan
from skills.probe import (
    Support,
    Touch,
    circle_jacobian,
    circle_residuals,
    fit_footprint,
    rect_jacobian,
    rect_residuals,
)
from skills.probe_guards import with_taxels
from skills.workcell import Workcell
from tasks.episode import Episode, workcell
from tests.explore_setup import Put, as_a_sweep_leaves_it, run_until_done, scenario, started, with_tree
from worlds.scenario import load_scenario
from worlds.scene import PlacedObject

BOX = "{name: box, shape: box, size: [0.07, 0.05, 0.16], yaw_deg: 30, mass: 0.3, friction: 0.9}"


KEY = "/explore/hypotheses"


@contextmanager
def _probing(
    tmp_path, spec: str, across_m: float | None = None, doubt_across_m: float = 0.005, **params
) -> Iterator[tuple[Episode, PlacedObject, np.ndarray, LocalizeHypotheses]]:
    """One object alone on the table, a hypothesis where a sweep would leave it, and the
    localization set up to pin it down: (episode, the object, its true centre, the behaviour).

    `across_m`: the hypothesis instead this far off across the arm's line, with that doubt
    across it (sure of it by default). `params`: `LocalizeParams` settings.
    """
    scn = scenario(tmp_path, [spec], region=(0.69, 0.71, -0.01, 0.01), budget=150)
    episode = started(scn)
    try:
        obj = episode.judge.world.objects[0]
        centre, h = as_a_sweep_leaves_it(obj)
        if across_m is not None:
            radial = np.array(h.axis)
            guess = centre + 0.04 * radial + across_m * np.array([-radial[1], radial[0]])
            h = h.with_(position=tuple(guess), uncertainty=(0.1, doubt_across_m))
        localize = LocalizeHypotheses("Localize", workcell(scn), LocalizeParams(**params))
        root = py_trees.composites.Sequence(
            "Probe", memory=True, children=[CalibrateSkin(), Put(KEY, [h]), localize]
        )
        with_tree(episode, root)
        yield episode, obj, centre, localize
    finally:
        episode.client.disconnect()


# A square box 25-35 deg off every closing direction shows the fingers only corners, as
# a circle would (two of fifty clear_table episodes took one for an 8.5 cm cylinder).
SQUARE = "{name: box, shape: box, size: [0.06, 0.06, 0.18], yaw_deg: 24, mass: 0.25, friction: 0.9}"


@pytest.mark.parametrize("spec", [BOX, SQUARE], ids=["box", "square"])
def test_probing_a_box_recovers_its_position_size_yaw_and_height(tmp_path, spec):
    with _probing(tmp_path, spec) as (episode, box, centre, _):
        status = run_until_done(episode, 150)
        assert status == py_trees.common.Status.SUCCESS
        (found,) = py_trees.blackboard.Blackboard.storage[KEY]
        assert found.localized and found.shape == "box"
        assert math.dist(found.position, centre) < 0.01
        # The rectangle looks the same turned by 180 degrees, and by 90 with its sides swapped.
        best = min(
            (abs(math.remainder(found.yaw + k * math.pi / 2 - box.initial_yaw, math.pi)), k) for k in range(4)
        )
        sides = np.array(found.size if best[1] % 2 == 0 else found.size[::-1])
        assert math.degrees(best[0]) < 5.0
        assert np.all(np.abs(sides - np.array(box.footprint)) / np.array(box.footprint) < 0.1), sides
        assert found.height == pytest.approx(box.height, abs=0.01)
        report = episode.judge.evaluate()["objects"][0]
        assert not report["toppled"] and report["max_moved_m"] < 0.01


def test_fit_tells_a_circle_from_a_rectangle():
    rng = np.random.default_rng(3)
    centre = np.array([0.7, 0.1])
    circle = [
        Touch(
            tuple(centre + 0.03 * np.array([math.cos(a), math.sin(a)]) + rng.normal(0, 5e-4, 2)), (0, 0), 0.1
        )
        for a in np.linspace(0, 2 * math.pi, 8, endpoint=False)
    ]
    fit = fit_footprint(circle, (0.71, 0.09))
    assert fit is not None and fit.shape == "cylinder"
    assert fit.size[0] == pytest.approx(0.06, abs=0.002)
    # A 6 x 4 cm rectangle at 20 degrees: points on each side, and its near side as a support.
    yaw, ha, hb = math.radians(20), 0.03, 0.02
    rot = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
    local = [
        (ha, 0.01),
        (ha, -0.01),
        (-ha, 0.008),
        (-ha, -0.012),
        (0.01, hb),
        (-0.015, hb),
        (0.012, -hb),
        (-0.01, -hb),
    ]
    rect = [Touch(tuple(centre + rot @ np.array(p) + rng.normal(0, 5e-4, 2)), (0, 0), 0.1) for p in local]
    normal = rot @ np.array([1.0, 0.0])
    support = Support(tuple(normal), float((centre @ normal) - ha))
    fit = fit_footprint(rect, (0.71, 0.09), [support])
    assert fit is not None and fit.shape == "box"
    assert sorted(fit.size) == pytest.approx([0.04, 0.06], abs=0.003)
    assert math.degrees(abs(math.remainder(fit.yaw - yaw, math.pi / 2))) < 3.0


def test_fit_takes_touches_at_the_pads_edges_for_points_of_a_box_not_its_faces():
    # A 6 cm square box at (0.4566, 0.3753), yaw 0.1 deg, met by the fingers 26 deg off its faces
    # (three_objects seed 40 without a side probe; the touches to the last digit): the pads'
    # edges met its faces (the taxels felt all but one at the edge, +-12 mm), so their faces,
    # tilted, cut into the box beyond the edge. Taken for supports, they fitted a 7.4 cm circle.
    def touch(point, direction, across):
        return Touch(point, direction, 0.135, across)

    n1 = (0.9005551694356664, 0.4347417472508228)
    n2 = (0.4347417472508226, -0.9005551694356664)
    n3 = (0.9972745278660978, -0.07378018751298754)
    n4 = (0.329379829594615, 0.9441975046865049)

    def neg(n):
        return (-n[0], -n[1])

    touches = [
        touch((0.4858230511833737, 0.3665469206318883), neg(n1), 0.012),
        touch((0.42463156674990904, 0.3470339394877412), n1, -0.0010821851587494446),
        touch((0.4861754318713071, 0.39121213185365444), neg(n1), 0.012),
        touch((0.48000710842594513, 0.3467065107807303), neg(n2), -0.012),
        touch((0.4246820833058763, 0.4073274631474315), n2, 0.012),
        touch((0.48707584697363165, 0.36271373149750064), neg(n3), 0.012),
        touch((0.42627706869468857, 0.3910762494157534), n3, -0.012),
        touch((0.4339226359035852, 0.3447510954840191), n4, 0.012),
        touch((0.48028386205603074, 0.406177680122644), neg(n4), -0.012),
    ]
    near = Support(n1, 0.5338322354920028)  # pad 8's touch of its near side
    fit = fit_footprint(touches, (0.45640895212196236, 0.3757065907106577), [near])
    assert fit is not None and fit.shape == "box"
    assert math.dist(fit.center, (0.4566, 0.3753)) < 0.002
    assert fit.size == pytest.approx((0.06, 0.06), abs=0.002)
    assert math.degrees(abs(math.remainder(fit.yaw - math.radians(0.1), math.pi / 2))) < 2.0


def test_a_circle_centred_within_the_pads_that_met_it_at_their_edges_is_no_explanation():
    # A 6 cm square box at (0.7493, 0.3127), yaw -2.4 deg, met 15 deg off its faces by fingers
    # centred on it (three_objects seed 45 without a side probe; the touches to the last
    # digit): every touch at a pad's edge, all 3.5-3.8 cm from the centre, as a circle's would
    # be. A circle centred within those pads' strips would have met their faces; taken for a
    # 7.4 cm cylinder, the box was grasped by its corners and dropped.
    touches = [
        Touch(p, d, 0.135, across, x)
        for p, d, across, x in [
            ((0.7211227117642927, 0.2924702474661187), (0.96564, 0.25989), -0.012, (-0.25989, 0.96564)),
            ((0.78149917548931, 0.33344901744720506), (-0.96564, -0.25989), 0.012, (-0.25988, 0.96564)),
            ((0.7721720584190374, 0.2825147559455881), (-0.25989, 0.96564), -0.012, (-0.96575, -0.25948)),
            ((0.7307866585176079, 0.34344690727670774), (0.25989, -0.96564), 0.012, (-0.96564, -0.25989)),
            ((0.7818032375943533, 0.29280358887685104), (-0.96621, 0.25774), 0.012, (-0.25775, -0.96621)),
            ((0.7199820558919151, 0.33404280519406226), (0.96621, -0.25774), -0.012, (-0.25774, -0.96622)),
        ]
    ]
    near = Support((0.9656370590523259, 0.2598943442723888), 0.7696950342024106)
    fit = fit_footprint(touches, (0.7507997903220773, 0.313075102344351), [near])
    assert fit is not None and fit.shape == "box", fit
    assert math.dist(fit.center, (0.7493, 0.3127)) < 0.003
    assert fit.size == pytest.approx((0.06, 0.06), abs=0.003)
    assert math.degrees(abs(math.remainder(fit.yaw - math.radians(-2.4), math.pi / 2))) < 5.0


def test_a_circle_met_by_pad_edges_beyond_which_its_centre_lies_stays_a_circle():
    # A 7 cm can met from six ways, every other one by a pad whose strip passed 4 mm beside its
    # centre: those pads' edges met it, and the circle through every touch is the answer.
    centre, r, h = np.array([0.7, 0.1]), 0.035, 0.012
    touches = []
    for k, a in enumerate(np.linspace(0.0, 2 * math.pi, 6, endpoint=False)):
        d = np.array([math.cos(a), math.sin(a)])  # the way the finger moves
        x = np.array([-d[1], d[0]])  # across its pad
        e = h + 0.004 if k % 2 else 0.003  # the can's centre across the pad, from its middle
        if e > h:  # the pad's edge meets the can
            point, across = centre + (h - e) * x - math.sqrt(r * r - (e - h) ** 2) * d, h
        else:  # its face does, in front of the centre
            point, across = centre - r * d, e
        touches.append(Touch(tuple(point), tuple(d), 0.1, across, tuple(x)))
    fit = fit_footprint(touches, (0.705, 0.095))
    assert fit is not None and fit.shape == "cylinder", fit
    assert fit.size[0] == pytest.approx(2 * r, abs=0.001) and math.dist(fit.center, centre) < 0.001
    assert fit.rms < 1e-4


def test_fit_keeps_a_rectangle_within_the_touches_spread():
    # Touches of a 7.3 x 5.1 cm box at (0.649, -0.319) from three closing directions, and its near
    # side felt by pad 8 (explore seed 100, no side probes): most lie on two facing sides, which
    # let an unbounded rectangle run 64 cm along them, 25 cm off, with a smaller residual than
    # the true one.
    touches = [
        Touch((0.6250568106979387, -0.3049199781071626), (0.8305543515752813, -0.5569375809544226), 0.12),
        Touch((0.6951806746120518, -0.32322352643802177), (-0.8305543515752813, 0.5569375809544226), 0.12),
        Touch((0.6316170746502682, -0.3596073021989489), (0.5569375809544227, 0.8305543515752812), 0.12),
        Touch((0.6703451304836378, -0.27714818288767007), (-0.5569375809544227, -0.8305543515752812), 0.12),
        Touch((0.6540595992758168, -0.34552955855978934), (-0.44081237721069405, 0.8975992692164231), 0.12),
        Touch((0.6523591674979858, -0.28678579583250796), (0.44081237721069405, -0.8975992692164231), 0.12),
    ]
    near = Support((0.8305543515752813, -0.5569375809544226), 0.6793853269432156)
    fit = fit_footprint(touches, (0.6528654538184518, -0.3163265815344884), [near])
    assert fit is not None and fit.shape == "box"
    # (The fit is that sensitive: these are the touches to the last digit.) Along those sides
    # the touches leave its length loose, but within their spread (9 cm).
    assert max(fit.size) < 0.09 + 0.02 and min(fit.size) == pytest.approx(0.0511, abs=0.003)
    assert math.dist(fit.center, (0.6493, -0.3189)) < 0.01


GLASS = "{name: glass, shape: cylinder, radius: 0.03, height: 0.15, mass: 0.2, fragile: {break_force_n: 15}}"
# Tips at 0.14 N where the fingertips probe it, 20 cm up: below the taxels' probing limit.
BOTTLE = "{name: bottle, shape: cylinder, radius: 0.03, height: 0.25, mass: 0.1, friction: 0.9}"
CAN = "{name: can, shape: cylinder, radius: 0.04, height: 0.185, mass: 0.3, friction: 0.9}"


def _finds_it_unmoved(episode: Episode, centre: np.ndarray, shape: str, within: float = 0.01):
    """The localization ends with one hypothesis of that shape within `within` of the truth,
    the object neither tipped nor pushed 1 cm (the judge's word); the hypothesis."""
    assert run_until_done(episode, 150) == py_trees.common.Status.SUCCESS
    report = episode.judge.evaluate()["objects"][0]
    assert not report["toppled"] and report["max_moved_m"] < 0.01, report
    (found,) = py_trees.blackboard.Blackboard.storage[KEY]
    assert found.shape == shape and math.dist(found.position, centre) < within, found
    return found


def _finds_the_cylinder_unmoved(episode: Episode, centre: np.ndarray, diameter: float) -> None:
    """`_finds_it_unmoved`, a cylinder of that diameter."""
    found = _finds_it_unmoved(episode, centre, "cylinder")
    assert found.size[0] == pytest.approx(diameter, rel=0.1)


def test_probing_a_light_tall_bottle_finds_it_without_tipping_it(tmp_path):
    with _probing(tmp_path, BOTTLE) as (episode, _, centre, _):
        _finds_the_cylinder_unmoved(episode, centre, 0.06)


@pytest.mark.parametrize("sides", [0, 1, 2])
def test_a_centre_in_doubt_across_the_line_is_put_right_by_the_side_probes(tmp_path, sides):
    """A sweep can leave a hypothesis 10 cm off across the arm's line (seeds 7-12). Without a
    side probe the straddles' slides across and the landings along the line find the can;
    one side felt puts the middle within the size class's spread of half widths (2 cm) of
    the truth, enough for the straddles to have it between the fingers (and sooner than two)."""
    with _probing(tmp_path, CAN, across_m=0.07, doubt_across_m=0.1, side_probes=sides) as (
        episode,
        _,
        centre,
        _,
    ):
        _finds_the_cylinder_unmoved(episode, centre, 0.08)


def test_a_top_felt_at_the_bottoms_edge_leads_the_fingers_over_the_object(tmp_path):
    """Seed 138: pad 8, 22 cm long across the line, felt the near side of a can 8 cm off a
    hypothesis sure of where it stood across the line, so the gripper's bottom landed on the
    can's rim and the fingers straddled empty table. The wrench's side leads them to it."""
    with _probing(tmp_path, CAN, across_m=0.08) as (episode, _, centre, _):
        _finds_it_unmoved(episode, centre, "cylinder")


@pytest.mark.parametrize(
    ("spec", "across"), [(CAN, 0.09), (BOTTLE, 0.09), (CAN, 0.11)], ids=["can9", "bottle9", "can11"]
)
def test_a_top_felt_beside_the_fingers_strip_is_looked_for_along_the_line_across(tmp_path, spec, across):
    """Explore_four seeds 214 and 220: a contact anywhere along a lowered cane's pad put the
    guess 9 and 12 cm across the line from the object, sure of it. The gripper's bottom or
    pad 8 felt a top, the fingers' strip met no side, and the object ended a miss. Landings
    along the line across now find the top, and the fingers its outline there."""
    with _probing(tmp_path, spec, across_m=across) as (episode, _, centre, _):
        _finds_it_unmoved(episode, centre, "cylinder", within=0.015)


def test_where_the_open_gripper_came_down_onto_nothing_the_fingers_straddle_no_more(tmp_path, monkeypatch):
    """Seed 18: the gripper came down around the guess to the table and met nothing; pad 8
    then felt a top somewhere along its 22 cm. Three straddles at the guess, 30 s, could feel
    nothing there, and the hypothesis' budget ran out before the landings along the line
    across found the can. Now they go first, and every straddle stands near the can."""
    centres = []
    straddle = FingerProbes._straddle

    def recorded(self, centre, *args, **kwargs):
        centres.append(np.array(centre, dtype=float))
        return (yield from straddle(self, centre, *args, **kwargs))

    monkeypatch.setattr(FingerProbes, "_straddle", recorded)
    with _probing(tmp_path, CAN, across_m=0.11) as (episode, _, centre, _):
        assert run_until_done(episode, 150) == py_trees.common.Status.SUCCESS
        (found,) = py_trees.blackboard.Blackboard.storage[KEY]
        assert found.shape == "cylinder" and math.dist(found.position, centre) < 0.015, found
        # The bottom's first landing along the line met the can's rim, 4-6 cm off its centre;
        # the guess the gripper came down around stood 11 cm off.
        assert centres and max(math.dist(c, centre) for c in centres) < 0.07, centres


def test_a_side_pad_that_stops_the_cane_tip_backs_off_before_the_rise(tmp_path):
    """Explore seed 159: a box beside the cane tip's line stopped its extension with pad 7, and
    the rise straight up, the pad still pressed on it, pushed it 1.3 cm (and after pad 9, 0.7
    cm more: 2.1 cm in all, and the episode failed). Backed off along the way just come first,
    the pad leaves it where it stood."""
    steps = []
    with _probing(tmp_path, BOX, across_m=-0.2) as (episode, _, _, localize):
        advance = localize._advance

        def recorded():
            moving = advance()
            step = localize._step
            if step is not None:
                steps.append((getattr(step, "what", ""), localize._result))
            return moving

        localize._advance = recorded
        assert run_until_done(episode, 150) == py_trees.common.Status.SUCCESS
        report = episode.judge.evaluate()["objects"][0]
    stopped = [k for k, (what, _) in enumerate(steps[:-1]) if what == "extend"]
    by_side = [k for k in stopped if (r := steps[k + 1][1]) is not None and r.reason.startswith("pad 9 ")]
    assert by_side, [w for w, _ in steps]  # pad 9 stopped an extension, beside the line
    assert all(steps[k + 1][0] == "back off" for k in by_side), [w for w, _ in steps]
    assert not report["toppled"] and report["max_moved_m"] < 0.003, report


def test_a_fingers_side_edge_passing_a_box_corner_stops_before_tipping_it(tmp_path):
    """A box 9 cm across the line from its guess, turned 30 deg: re-centred on the rim the
    bottom landed on, the strip passed the box's corner with a finger's side edge, where no
    taxel is. It pushed the box aside at 1.3 N, square to the slide, and tipped it. The wrist's
    force across the tool, in any direction, stops the slide."""
    with _probing(tmp_path, BOX, across_m=0.09) as (episode, _, centre, _):
        _finds_it_unmoved(episode, centre, "box")


class _StraddlesFrom(LocalizeHypotheses):
    """The localization entered at the fingers' straddles, around a given centre and top."""

    def __init__(self, wc: Workcell, centre: tuple[float, float], top: float, follow: bool = True) -> None:
        super().__init__("Localize", wc)
        # follow False: as where the gripper's bottom landed on the top (they may not start again)
        self._at, self._top_at, self._follow = np.array(centre), top, follow

    def _localize(self, h):
        yaw0 = math.atan2(h.axis[1], h.axis[0])
        return (yield from self._fingers(h, self._at, [], self._top_at, yaw0, follow_finger=self._follow))


def _straddles_find_it(tmp_path, spec: str, start, top_above: float, shape: str, follow: bool = True) -> None:
    """One object alone; the straddles entered at `start(centre, hypothesis, object)` with the
    top `top_above` over the object's own: they find it unmoved (`_finds_it_unmoved`)."""
    scn = scenario(tmp_path, [spec], region=(0.69, 0.71, -0.01, 0.01), budget=150)
    episode = started(scn)
    try:
        thing = episode.judge.world.objects[0]
        centre, h = as_a_sweep_leaves_it(thing)
        wc = workcell(scn)
        top = wc.table_height + thing.height + top_above
        localize = _StraddlesFrom(wc, start(centre, h, thing), top, follow)
        root = py_trees.composites.Sequence(
            "Probe", memory=True, children=[CalibrateSkin(), Put(KEY, [h]), localize]
        )
        with_tree(episode, root)
        _finds_it_unmoved(episode, centre, shape)
    finally:
        episode.client.disconnect()


def test_a_finger_held_back_by_its_outer_face_leads_the_straddles_past_it(tmp_path):
    """Seed 149: another object's near side put the fingers' strip 14 cm short of a box, and
    the top felt was the other's, 5 cm above the box's. The finger ahead met the box with its
    outer face, where no taxel is, and was held back; the taxels felt nothing, the straddles
    moved across and a finger came down onto the box's top at 167 N. Now they start again
    past the face that was held back, and find the box."""

    def start(centre, _h, box):
        (dx, dy), yaw = np.array(box.footprint) / 2, box.initial_yaw
        near_x = centre[0] - (dx * abs(math.cos(yaw)) + dy * abs(math.sin(yaw)))  # the box's near side
        # The finger ahead's outer face 1 cm short of it: the line runs along x through the box.
        reach = LocalizeParams().open_width_m / 2 + rm.FINGER_THICKNESS
        return (near_x - reach - 0.01, centre[1] + 0.01)

    _straddles_find_it(tmp_path, BOX, start, 0.05, "box")


def test_straddles_where_a_top_was_landed_on_go_towards_a_finger_that_came_down_onto_it(tmp_path):
    """Where the gripper's bottom landed on a top, the straddles stand there and may not start
    again: a finger coming down onto the top (the bottom met the rim, the centre lies towards
    that finger) sent the next straddles across the strip, each onto the top again, and the can
    was left unknown (a can 11 cm across the line from its guess, seed 18 without a side probe).
    The next straddle goes half way to that finger."""

    def start(centre, h, _can):
        return tuple(centre + 0.065 * np.array(h.axis))  # along the closing axis: a fingertip over the top

    _straddles_find_it(tmp_path, CAN, start, 0.0, "cylinder", follow=False)


def test_a_strip_beside_a_cans_middle_by_a_pads_edge_takes_one_straddle_more(tmp_path, monkeypatch):
    """Three_objects seed 10: the first straddle's strip ran 1.2 cm beside a can's middle and
    the taxels read the pad's edge. The next straddle stood 2.2 cm that way, read the other
    edge, and the third swung back: three straddles before the first turn. Now the next stands
    1.8 cm that way, and the taxels there say where the middle is."""
    yaws = []
    straddle = FingerProbes._straddle

    def recorded(self, centre, yaw, *args, **kwargs):
        yaws.append(round(yaw, 6))
        return (yield from straddle(self, centre, yaw, *args, **kwargs))

    monkeypatch.setattr(FingerProbes, "_straddle", recorded)

    def start(centre, h, _can):
        return tuple(centre + 0.012 * np.array([-h.axis[1], h.axis[0]]))  # across the line

    _straddles_find_it(tmp_path, CAN, start, 0.0, "cylinder")
    assert Counter(yaws)[yaws[0]] == 2, yaws


def _blip_once(episode: Episode, localize: LocalizeHypotheses, pad: int, when) -> list[float]:
    """One skin sample with `pad` 8 Pa high, the first at which `when` (the localization's
    steps so far, by name) holds; the list gets the time it happened."""
    real, steps, bumped = episode.robot.skin._sample, [], []

    def sample():
        reading = real()
        steps.append(getattr(localize._step, "what", ""))
        if bumped or not when(steps):
            return reading
        bumped.append(episode.robot.time)
        blip = reading.copy()
        blip[pad] += 8.0
        blip.setflags(write=False)
        return blip

    episode.robot.skin._sample = sample
    return bumped


def test_a_blip_of_the_grippers_bottom_on_the_way_down_to_a_top_does_not_stop_it(tmp_path):
    """One sample of pad 10 8 Pa high, 10 cm above a box's top, nothing pressing it (explore
    seed 115 had such a +3 Pa blip). Taken for the top, it set the box 31 cm tall and its
    outline 3 cm off. Held still, a top keeps pressing pad 10 and a blip is gone: the way
    down goes on, and the top is the box's own."""
    with _probing(tmp_path, BOX) as (episode, box, centre, localize):
        # On the slow way down, pad 10 still 10 cm above the box's top.
        bumped = _blip_once(episode, localize, 10, lambda steps: steps[-1] == "top")
        assert run_until_done(episode, 150) == py_trees.common.Status.SUCCESS
        assert bumped, "the descent onto the top never ran"
        (found,) = py_trees.blackboard.Blackboard.storage[KEY]
        assert found.localized and math.dist(found.position, centre) < 0.01
        assert found.height == pytest.approx(box.height, abs=0.01)
        report = episode.judge.evaluate()["objects"][0]
        assert not report["toppled"] and report["max_moved_m"] < 0.01


def test_a_blip_that_stops_the_move_above_the_object_is_planned_past(tmp_path):
    """One sample of forearm pad 7 8 Pa high on the planned move from the cane tip to above the
    box (three_objects seed 52: +2.5 Pa). Taken for the end of the localization, it left the
    box pinned down by its near side alone, and the grasp came down onto it from above. The
    move is planned again from where it stopped, and the box is pinned down as ever."""
    with _probing(tmp_path, BOX) as (episode, box, centre, localize):
        bumped = _blip_once(episode, localize, 7, lambda steps: steps[-1] == "over" and "extend" in steps)
        assert run_until_done(episode, 150) == py_trees.common.Status.SUCCESS
        assert bumped, "the move above the box never ran"
        (found,) = py_trees.blackboard.Blackboard.storage[KEY]
        assert found.localized and found.shape == "box" and math.dist(found.position, centre) < 0.01
        assert found.height == pytest.approx(box.height, abs=0.01)
        report = episode.judge.evaluate()["objects"][0]
        assert not report["toppled"] and report["max_moved_m"] < 0.01


def test_the_gripper_lands_on_a_glass_top_gently_and_measures_its_height(tmp_path):
    with _probing(tmp_path, GLASS) as (episode, glass, _, localize):
        landed = []
        while episode.robot.time < 150:
            status = episode.tick()
            step = localize._step
            if getattr(step, "what", "") == "top" and localize.feedback_message == "top":
                landed.append(episode.judge.evaluate()["objects"][0]["max_force_n"] or 0.0)
            if status not in (py_trees.common.Status.RUNNING, py_trees.common.Status.INVALID):
                break
        assert status == py_trees.common.Status.SUCCESS
        assert landed and max(landed) < 10.0, landed  # the glass breaks at 15 N
        (found,) = py_trees.blackboard.Blackboard.storage[KEY]
        assert found.height == pytest.approx(glass.height, abs=0.003)
        report = episode.judge.evaluate()["objects"][0]
        assert not report["broken"] and report["max_force_n"] < 10.0
        assert not report["toppled"] and report["max_moved_m"] < 0.01


@settings(max_examples=200, deadline=None)
@given(
    q5=st.floats(-2 * math.pi, 2 * math.pi),
    turn=st.floats(-math.pi, math.pi),
)
def test_a_wrist_turn_stays_within_the_stops_and_turns_the_tool_as_asked(q5: float, turn: float) -> None:
    goal = wrist_turn(q5, turn)
    assert -2 * math.pi <= goal <= 2 * math.pi
    assert math.remainder(goal - (q5 + turn), math.tau) == pytest.approx(0.0, abs=1e-9)


@settings(max_examples=100, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_the_fits_closed_form_jacobians_match_numerical_differences(seed: int) -> None:
    rng = np.random.default_rng(seed)
    pts = rng.normal(0.0, 0.04, (6, 2))
    normals = rng.normal(size=(3, 2))
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    offsets = rng.normal(0.0, 0.03, 3)
    circle = np.array([*rng.normal(0.0, 0.01, 2), rng.uniform(0.02, 0.05)])
    rect = np.array([*rng.normal(0.0, 0.01, 2), *rng.uniform(0.02, 0.05, 2), rng.uniform(-3.0, 3.0)])
    # Pad edges that met it, some with the circle's centre inside them (a residual), some not.
    outs = rng.normal(size=(4, 2))
    edges = (rng.normal(0.0, 0.04, (4, 2)), outs / np.linalg.norm(outs, axis=1)[:, None])
    for residuals, jacobian, x, more in (
        (circle_residuals, circle_jacobian, circle, (edges,)),
        (rect_residuals, rect_jacobian, rect, ()),
    ):
        numerical = approx_fprime(x, residuals, 1e-9, pts, normals, offsets, *more)
        np.testing.assert_allclose(jacobian(x, pts, normals, offsets, *more), numerical, atol=1e-4)


def test_the_taxel_guard_feels_a_light_held_touch_and_not_the_noise() -> None:
    """A bottle that tips at 0.14 N leans on a pad at 0.15 N, below the 0.22 N probing limit:
    the finger must stop within a few frames; slides over nothing must not."""
    grid = TaxelGrid(TaxelParams())
    rng = np.random.default_rng(5)
    touch = grid.spread(np.array([0.01]), np.array([0.002]), np.array([0.15]))
    stops = Counter()
    for _ in range(200):
        rest = grid.read_untouched(rng, count=2 * 8).reshape(8, 2, 13, 6).mean(axis=0)
        guard = with_taxels(None, rest, 0.22)
        untouched = [guard(SimpleNamespace(taxels=grid.read_untouched(rng, count=2))) for _ in range(100)]
        stops["held, untouched"] += sum(r is not None and "held" in r for r in untouched)
        for _ in range(12):  # 120 ms of the touch
            frame = grid.read_untouched(rng, count=2)
            frame[1] = np.maximum(frame[1] + touch, 0.0)
            reason = guard(SimpleNamespace(taxels=frame))
            if reason is not None and reason.startswith("taxels right"):
                stops["felt"] += 1
                break
    assert stops["held, untouched"] == 0 and stops["felt"] >= 190, stops


def test_the_taxel_guard_takes_one_frame_over_the_limit_for_noise_and_two_for_a_touch() -> None:
    """A single frame's block over the 0.22 N limit is what the noise alone gives once in
    7,500 frames (seed 18: a slide over nothing stopped on one, and the centre went 12 cm
    off); a touch is over it in the frames that follow too."""
    grid = TaxelGrid(TaxelParams())
    rng = np.random.default_rng(7)
    touch = grid.spread(np.array([0.01]), np.array([0.002]), np.array([0.3]))
    for pressed in ((5,), (5, 6)):
        rest = grid.read_untouched(rng, count=2 * 8).reshape(8, 2, 13, 6).mean(axis=0)
        guard = with_taxels(None, rest, 0.22)
        stops = []
        for k in range(10):
            frame = grid.read_untouched(rng, count=2)
            if k in pressed:
                frame[1] = np.maximum(frame[1] + touch, 0.0)
            for _ in range(3):  # control periods see each 100 Hz frame a few times
                stops.append((k, guard(SimpleNamespace(taxels=frame))))
        stopped = [(k, r) for k, r in stops if r is not None]
        if len(pressed) == 1:
            assert stopped == [], stopped
        else:
            assert stopped and stopped[0][0] == 6 and stopped[0][1].startswith("taxels right ("), stopped


def test_moves_from_above_keep_over_where_unfound_objects_may_stand() -> None:
    """From the gripper pointing down to a cane tip's hover, both above everything, the joints'
    straight line swings the wrist 5 cm down into the table's standing room (seed 11), where an
    object not found yet may stand; the planned move keeps above it (seed 15's wrist met one at
    605 N). Re-checked every 5 mm of the joints, and the room taken out of the world again."""
    cell = Workcell(
        (0.45, 0.0), (1.2, 0.9), 0.0, (-0.1, 0.8), (0.4, 0.3, 0.15), 0.01, (0.45, 0.98), (-0.38, 0.38), 0.25
    )
    localize = LocalizeHypotheses("Localize", cell)
    localize._world = _known_world(cell, SimpleNamespace(base_position=(0.0, 0.0, 0.0)))
    down = np.array([2.8230826, -1.1925250, 1.1843125, -1.5606710, -1.5707806, 0.4091543])
    hover = np.array([3.3787184, -1.1789397, 1.8534362, 0.8962999, -1.5707963, 0.0])
    room = CollisionModel(
        [standing_room(cell.region_x, cell.region_y, cell.max_object_height)], clearance=0.0
    )

    def dense(path: np.ndarray) -> np.ndarray:
        steps = [path[0]]
        for a, b in itertools.pairwise(path):
            n = max(2, int(np.max(np.abs(b - a)) / 0.005))
            steps += [a + (b - a) * t for t in np.linspace(0.0, 1.0, n)[1:]]
        return np.array(steps)

    def planned():
        return plan(localize._world, down, hover, time_budget_s=1.0, seed=0)

    assert room.first_invalid(dense(planned().path)) is not None  # straight through the room
    result = localize._transit(planned)
    assert result.ok and room.first_invalid(dense(result.path)) is None
    assert localize._world.first_invalid(dense(result.path)) is None
    assert "standing room" not in [o.name for o in localize._world.obstacles]


def test_a_finger_held_back_beside_the_strip_and_nothing_past_it_still_finds_the_box(tmp_path):
    """Explore_four seed 222: the guess 7 cm across the line from a box turned -18 deg; the
    gripper's bottom felt its rim, and a corner brushed the finger's side edge on the slide
    away from the base, so the finger was held back with nothing beyond it. The straddles
    started again past the face, met no top there, and the box was dropped. Now they come
    back and the top felt is looked for along the line across."""
    box = "{name: box, shape: box, size: [0.062, 0.066, 0.166], yaw_deg: -18, mass: 0.21, friction: 0.9}"
    with _probing(tmp_path, box, across_m=0.07) as (episode, _, centre, _):
        _finds_it_unmoved(episode, centre, "box")


def test_sides_felt_along_one_line_only_leave_the_centre_a_guess_across_it():
    """Three_objects seed 39 without a side probe: the near side and one finger's edge, both
    along the arm's line, were taken to pin down a can that stood 4.9 cm across it."""
    scn = load_scenario("worlds/scenarios/three_objects.yaml")
    localize = LocalizeHypotheses("Localize", workcell(scn))
    guess = Hypothesis("h1", (0.60, 0.10), (0.08, 0.04), 0.0, confidence=0.11)
    near = Support((1.0, 0.0), 0.55)
    along = Touch((0.62, 0.105), (-1.0, 0.0), 0.15)
    across = Touch((0.60, 0.07), (0.0, 1.0), 0.15)
    one_line = localize._refined(guess, None, np.array([0.6, 0.1]), 0.2, [along], [near])
    assert one_line.localized and not one_line.explains
    two_ways = localize._refined(guess, None, np.array([0.6, 0.1]), 0.2, [along, across], [near])
    assert two_ways.explains

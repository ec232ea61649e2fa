"""Where a top pressed on the gripper's bottom: the wrench, and localizing from above by it."""

import math

import numpy as np
import py_trees
import pytest

from skills.calibrate import CalibrateSkin
from skills.hypothesis import Hypothesis
from skills.localize import LocalizeHypotheses
from skills.localize.params import LocalizeParams
from skills.motion.poses import down_pose
from skills.top_press import BOTTOM_BELOW_SENSOR, pressed_point, pressed_side
from tasks.episode import workcell
from tests.explore_setup import Put, run_until_done, scenario, started, with_tree

BOX = "{name: box, shape: box, size: [0.06, 0.06, 0.2], yaw_deg: 10, mass: 0.25, friction: 0.9}"


def test_a_sideways_force_on_the_bottom_does_not_move_the_point_pressed():
    tcp = down_pose((0.8, -0.1, 0.3), math.radians(30))
    # A top pressing 4 N up at (3, -2) cm on the bottom, with 1.2 N of friction sideways:
    # the sensor, 19 cm above, reads that friction's moment too.
    r = np.array([0.03, -0.02, BOTTOM_BELOW_SENSOR])
    force = np.array([0.8, -0.9, -4.0])
    wrench = np.concatenate([force, np.cross(r, force)])
    xy = pressed_point(wrench, tcp)
    assert xy is not None
    assert np.allclose(xy, tcp[:2, 3] + tcp[:2, :2] @ r[:2], atol=1e-9)
    assert pressed_point(wrench * 0.3, tcp) is None  # 1.2 N: too light to place


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_a_light_press_at_the_bottoms_edge_still_tells_its_side(side):
    # A rim 4 cm across the pads, pressing 1.4 N: too light to place, enough to tell the side.
    r = np.array([0.04 * side, 0.01, BOTTOM_BELOW_SENSOR])
    force = np.array([0.1, 0.2, -1.4])
    wrench = np.concatenate([force, np.cross(r, force)])
    assert pressed_point(wrench, down_pose((0.8, 0.0, 0.3), 0.0)) is None
    assert pressed_side(wrench) == side
    middle = np.concatenate([force, np.cross(np.array([0.002, 0.03, BOTTOM_BELOW_SENSOR]), force)])
    assert pressed_side(middle) is None  # under the middle across the pads: no side
    assert pressed_side(wrench * 0.5) is None  # 0.7 N: noise


class _NoLowApproach(LocalizeHypotheses):
    """Every approach low along a line is blocked (another object in front): from above only."""

    def _lines(self, h):
        return []


def _localized(episode, scn, h: Hypothesis, seconds: float, localize_class=None) -> Hypothesis:
    """Probe h alone (every low approach blocked unless another class is given): what it became."""
    key = "/explore/hypotheses"
    localize = (localize_class or _NoLowApproach)("Localize", workcell(scn))
    root = py_trees.composites.Sequence(
        "Probe", memory=True, children=[CalibrateSkin(), Put(key, [h]), localize]
    )
    with_tree(episode, root)
    assert run_until_done(episode, seconds) == py_trees.common.Status.SUCCESS
    (found,) = py_trees.blackboard.Blackboard.storage[key]
    return found


class _CountingMovesAbove(_NoLowApproach):
    """From above only, counting the planned moves above everything."""

    moves_above = 0

    def _move_above(self, xy, yaw):
        type(self).moves_above += 1
        return (yield from super()._move_above(xy, yaw))


def _from_short(tmp_path, spec: str, localize_class):
    """Localize one object from a lone cane contact's hypothesis: 6 cm short along the arm,
    doubtful along it. The object, its true centre, what was found, and the judge's report."""
    scn = scenario(tmp_path, [spec], region=(0.79, 0.81, -0.01, 0.01), budget=150)
    episode = started(scn)
    try:
        obj = episode.judge.world.objects[0]
        centre = np.array(obj.initial_position[:2])
        radial = centre / np.linalg.norm(centre)
        guess = centre - 0.06 * radial
        h = Hypothesis("h0", tuple(guess), (0.06, 0.06), 0.0, None, 0.05, 0.5, 1, (0.1, 0.04), tuple(radial))
        found = _localized(episode, scn, h, 150, localize_class)
        report = episode.judge.evaluate()["objects"][0]
    finally:
        episode.client.disconnect()
    return obj, centre, found, report


def test_from_above_a_top_met_at_the_bottoms_edge_is_found_and_the_outline_probed(tmp_path):
    # The gripper's bottom (10 cm along the arm's line) lands on the top's near edge only.
    _CountingMovesAbove.moves_above = 0
    box, centre, found, report = _from_short(tmp_path, BOX, _CountingMovesAbove)
    # One move above everything, to the first landing: the landing again over where the top
    # pressed, and the fingers' way to their first straddle, start from just above that top.
    assert _CountingMovesAbove.moves_above == 1
    # The fingers came down either side of it and met its sides, not onto its top (before:
    # no touch at all, and the landing point, 6 cm off, taken for its centre).
    assert found.localized and found.probes >= 2
    assert math.dist(found.position, centre) < 0.01
    # Then across as well (before: one closing direction only, no outline fitted): a box,
    # its sides and its yaw (10 deg; a square's yaw is known modulo 90 deg).
    assert found.shape == "box"
    assert np.allclose(found.size, (0.06, 0.06), rtol=0.1)
    assert abs((math.degrees(found.yaw) - 10.0 + 45.0) % 90.0 - 45.0) < 6.0
    assert found.height == pytest.approx(box.height, abs=0.01)
    assert not report["toppled"] and report["max_moved_m"] < 0.01


CAN = "{name: can, shape: cylinder, radius: 0.04, height: 0.2, mass: 0.3, friction: 0.9}"


def _from_above(tmp_path, spec: str, off_across: float, localize_class=_NoLowApproach):
    """Localize one object from above, its hypothesis off_across off it across the arm's line
    (along which the open fingers close): the object, its true centre, and what was found."""
    scn = scenario(tmp_path, [spec], region=(0.79, 0.81, -0.01, 0.01), budget=150)
    episode = started(scn)
    obj = episode.judge.world.objects[0]
    centre = np.array(obj.initial_position[:2])
    radial = centre / np.linalg.norm(centre)
    guess = centre + off_across * np.array([-radial[1], radial[0]])
    h = Hypothesis("h0", tuple(guess), (0.06, 0.06), 0.0, None, 0.05, 0.5, 1, (0.02, 0.02), tuple(radial))
    try:
        found = _localized(episode, scn, h, 120, localize_class)
        report = episode.judge.evaluate()["objects"][0]
    finally:
        episode.client.disconnect()
    return obj, centre, found, report


def test_from_above_a_finger_stopped_on_a_top_sends_the_soft_bottom_there(tmp_path):
    # 6.5 cm off across the line: a finger's rigid end, 7.5 cm out, comes down onto the can's
    # top. Before: that landing was only "no top here", the next one along the line met the
    # rim with the bottom's corner, no straddle felt a side, and a guess 4 cm off was kept.
    _, centre, found, report = _from_above(tmp_path, CAN, 0.065)
    assert found.localized and found.probes >= 2
    assert math.dist(found.position, centre) < 0.025
    assert not report["toppled"] and report["max_moved_m"] < 0.01


def test_from_above_a_straddle_whose_finger_comes_down_onto_the_top_starts_again_half_way(tmp_path):
    # 4 cm off across the line: the bottom lands on the can's rim and the first straddle's finger
    # comes down onto its top (explore seed 159). Before: the strip shifted across the axis, felt
    # nothing, and the guess 4 cm off was kept, no shape.
    _, centre, found, report = _from_above(tmp_path, CAN, 0.04)
    assert found.shape == "cylinder" and math.dist(found.position, centre) < 0.01, found
    assert not report["toppled"] and report["max_moved_m"] < 0.01


class _FromAboveFirst(LocalizeHypotheses):
    """The `approach` from_above: every low line is open, yet the cane tip must not run."""

    def __init__(self, name, wc):
        super().__init__(name, wc, LocalizeParams(approach="from_above"))

    def _near_side(self, h):
        raise AssertionError("the cane tip probed: the approach from above should come first")


def test_the_approach_from_above_lands_on_the_top_first_and_finds_the_outline(tmp_path):
    """The `approach` from_above: no cane tip at all, the gripper's bottom finds the top along
    the line the sweep was unsure of (the guess 6 cm short of the can), and the fingers its
    outline."""
    can, centre, found, report = _from_short(tmp_path, CAN, _FromAboveFirst)
    assert found.shape == "cylinder" and math.dist(found.position, centre) < 0.01, found
    assert np.allclose(found.size, (0.08, 0.08), rtol=0.1)
    assert found.height == pytest.approx(can.height, abs=0.01)
    assert not report["toppled"] and report["max_moved_m"] < 0.01


class _NumbFingers(_NoLowApproach):
    """The finger pads feel no side (as when the top met was another's rim, 10 cm off)."""

    def _straddle(self, *args, **kwargs):
        return []
        yield


def test_from_above_a_top_but_no_side_felt_explains_nothing(tmp_path):
    # Before: kept as localized (confidence 0.6), so its footprint explained away the contacts
    # of the object really there (seed 143's can, never found).
    _, _, found, _ = _from_above(tmp_path, BOX, 0.0, _NumbFingers)
    assert found.localized and found.probes == 0 and not found.explains


POST = "{name: post, shape: cylinder, radius: 0.02, height: 0.18, mass: 0.3, friction: 0.9}"
TALL = "{name: tall, shape: box, size: [0.06, 0.06, 0.22], yaw_deg: 0, mass: 0.3, friction: 0.9}"


def test_a_finger_sliding_on_into_a_box_it_cannot_feel_stops_before_tipping_it(tmp_path):
    # A slide carries the leading finger out to 17 cm beyond the centre, its outer face (no
    # taxels) first: a box standing there, unknown yet, 15 cm off, was pushed over with 1.2 N,
    # far below the wrench guard's 5 N (seed 149). The wrist's force held back along the slide
    # stops it.
    scn = scenario(tmp_path, [POST, TALL], region=(0.79, 0.81, -0.09, 0.09), spacing=0.15, budget=150)
    episode = started(scn)
    try:
        post, tall = episode.judge.world.objects
        a, b = np.array(post.initial_position[:2]), np.array(tall.initial_position[:2])
        axis = (b - a) / np.linalg.norm(b - a)  # the first straddle slides towards the box
        h = Hypothesis("h0", tuple(a), (0.04, 0.04), 0.0, None, 0.05, 0.5, 1, (0.02, 0.02), tuple(axis))
        found = _localized(episode, scn, h, 120)
        report = {o["name"]: o for o in episode.judge.evaluate()["objects"]}
        assert not report["tall"]["toppled"] and report["tall"]["max_moved_m"] < 0.02
        assert math.dist(found.position, a) < 0.02
    finally:
        episode.client.disconnect()

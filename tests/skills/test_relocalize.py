"""Relocalize before a retry: the target is probed afresh where a failed grasp may have left it."""

import math

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from skills.calibrate import CalibrateSkin
from skills.grasp_plan import ObjectEstimate
from skills.hypothesis import Hypothesis
from skills.localize import LocalizeParams
from skills.relocalize import GONE, relocalize_subtree
from tasks.episode import workcell
from tests.explore_setup import Put, run_until_done, scenario, started, with_tree

CAN = "{name: can, shape: cylinder, radius: 0.035, height: 0.2, mass: 0.3, friction: 0.9}"
KEYS = {
    "target_key": "/t/target",
    "hypotheses_key": "/t/hypotheses",
    "results_key": "/t/results",
    "relocalize_key": "/t/relocalize",
    "touches_key": "/t/touches",
    "rejected_key": "/t/rejected",
    "coverage_key": "/t/coverage",
}


BOX = "{name: box, shape: box, size: [0.06, 0.06, 0.18], mass: 0.25, friction: 0.9, yaw_deg: 20}"


def _relocalize(tmp_path, offset: np.ndarray, obj: str = CAN, yaw: float = 0.0, first: list | None = None):
    """Relocalize an object from an estimate `offset` from where it stands, at `yaw`, the first
    look having found `first`; (status, root, target, truth, report, touches)."""
    scn = scenario(tmp_path, [obj], region=(0.69, 0.71, -0.01, 0.01), budget=120)
    episode = started(scn)
    try:
        thing = episode.judge.world.objects[0]
        centre = np.array(thing.initial_position[:2])
        stale = ObjectEstimate(
            "h0", tuple(centre + offset), tuple(thing.footprint), yaw, 0.2, round=thing.shape == "cylinder"
        )
        root = py_trees.composites.Sequence(
            "Retry",
            memory=True,
            children=[
                CalibrateSkin(),
                Put(KEYS["target_key"], stale),
                Put(KEYS["hypotheses_key"], first or []),
                Put(KEYS["results_key"], []),
                relocalize_subtree(workcell(scn), LocalizeParams(budget_s=60.0, round_directions=1), KEYS),
            ],
        )
        with_tree(episode, root)
        status = run_until_done(episode, 120)
        storage = py_trees.blackboard.Blackboard.storage
        report = episode.judge.evaluate()["objects"][0]
        return status, root, storage[KEYS["target_key"]], centre, report, storage[KEYS["touches_key"]]
    finally:
        episode.client.disconnect()


def test_a_target_pushed_3_cm_is_found_where_it_stands_now(tmp_path):
    status, _, target, centre, report, _ = _relocalize(tmp_path, np.array([0.03, -0.01]))
    assert status == Status.SUCCESS
    assert math.dist(target.center_xy, centre) < 0.01
    assert target.height == pytest.approx(0.2, abs=0.01)
    assert not report["toppled"] and report["max_moved_m"] < 0.01


def test_a_target_no_longer_there_is_given_up(tmp_path):
    status, root, target, centre, *_ = _relocalize(tmp_path, np.array([0.0, 0.25]))
    assert status == Status.FAILURE
    adopt = next(b for b in root.iterate() if b.name == "Where It Stands")
    assert adopt.status == Status.FAILURE and adopt.feedback_message == GONE
    assert math.dist(target.center_xy, centre) > 0.2  # the stale estimate is left as it was


def test_a_can_probed_round_before_is_relocalized_in_one_closing_direction(tmp_path):
    round_before = Hypothesis("h0", (0.7, 0.0), (0.07, 0.07), 0.0, localized=True, shape="cylinder")
    offset = np.array([0.02, 0.01])
    status, _, target, centre, _, touches = _relocalize(tmp_path, offset, first=[round_before])
    assert status == Status.SUCCESS and math.dist(target.center_xy, centre) < 0.01
    # One closing axis (its yaw is nothing to find): the first straddle's tries across the strip
    # (the can 1 cm off it) all close along it.
    closing = {round(abs(float(t.direction[0])), 2) for t in touches}
    assert touches and len(closing) == 1, touches


def test_a_box_the_failed_grasp_turned_is_found_at_its_new_yaw(tmp_path):
    # three_objects seed 74: a box turned 14 deg by a failed grasp, relocalized at its old
    # yaw in one closing direction, slipped out of the next two grasps.
    before = Hypothesis("h0", (0.7, 0.0), (0.06, 0.06), math.radians(6.0), localized=True, shape="box")
    status, _, target, centre, report, _ = _relocalize(
        tmp_path, np.array([0.01, -0.01]), BOX, math.radians(6.0), [before]
    )
    assert status == Status.SUCCESS and math.dist(target.center_xy, centre) < 0.01
    turned = (math.degrees(target.yaw) - 20.0 + 45.0) % 90.0 - 45.0
    assert abs(turned) < 4.0, math.degrees(target.yaw)
    assert not report["toppled"] and report["max_moved_m"] < 0.01


def test_an_estimate_far_from_where_the_object_was_found_is_not_believed():
    from skills.relocalize import PrepareRelocalize

    found = Hypothesis("h0", (0.7, 0.1), (0.07, 0.07), 0.0, localized=True)
    other = Hypothesis("h1", (0.6, -0.2), (0.06, 0.06), 0.0, localized=True)
    writer = py_trees.blackboard.Client(name="setup")
    for key, value in (
        (KEYS["target_key"], ObjectEstimate("h0", (71.7, 0.3), (0.07, 0.07), 0.0, 0.2)),
        (KEYS["hypotheses_key"], [found, other]),
        (KEYS["results_key"], [{"hypothesis": "h1", "cleared": True}]),
    ):
        writer.register_key(key, py_trees.common.Access.WRITE)
        writer.set(key, value)
    node = PrepareRelocalize("Target To Probe", KEYS)
    node.tick_once()
    probe = py_trees.blackboard.Blackboard.storage[KEYS["relocalize_key"]]
    assert node.status == Status.SUCCESS
    assert [h.name for h in probe] == ["h0"]  # h1 is in the bin already
    assert probe[0].position == (0.7, 0.1) and not probe[0].localized


@pytest.mark.parametrize("with_contacts", [True, False])
def test_a_landing_stopped_on_an_unfound_object_is_a_contact_and_the_hypothesis_waits(
    tmp_path, with_contacts: bool
) -> None:
    """Three_objects seed 20: the cane tip's landings for a can came down on the top of a box
    no sweep had felt (pad 8), and the can was dropped as not there. With the look's contacts
    given, each such stop is a contact where the box stands, and the can's hypothesis stays
    to be clustered again (not rejected); without them, it is rejected as before."""
    from skills.relocalize import BLOCKED, FOUND_IT, NOT_FOUND

    can = "{name: can, shape: cylinder, radius: 0.03, height: 0.25, mass: 0.1}"
    box = "{name: box, shape: box, size: [0.06, 0.06, 0.18], mass: 0.25}"
    scn = scenario(tmp_path, [can, box], region=(0.6, 0.95, -0.3, 0.3), budget=120)
    episode = started(scn)
    try:
        c = episode.client
        placed = {"can": (0.9423, 0.0029, 0.0), "box": (0.7577, 0.1112, math.radians(-108.1))}
        for thing in episode.judge.world.objects:  # set up from the truth (tests may)
            x, y, yaw = placed[thing.name]
            z = c.getBasePositionAndOrientation(thing.body)[0][2]
            c.resetBasePositionAndOrientation(thing.body, (x, y, z), c.getQuaternionFromEuler((0, 0, yaw)))
        # The hypothesis the seed's sweep left for the can (one contact, from pad 6).
        h = Hypothesis(
            "h1",
            (0.9135, 0.0130),
            (0.060, 0.055),
            -3.029,
            None,
            0.046,
            0.18,
            1,
            (0.075, 0.046),
            (-0.9937, -0.1125),
        )
        keys = {**KEYS, "contacts_key": "/t/contacts"} if with_contacts else KEYS
        root = py_trees.composites.Sequence(
            "First",
            memory=True,
            children=[
                CalibrateSkin(),
                Put(KEYS["target_key"], ObjectEstimate("h1", h.position, h.size, h.yaw, 0.3)),
                Put(KEYS["hypotheses_key"], [h]),
                Put(KEYS["results_key"], []),
                Put("/t/contacts", []),
                relocalize_subtree(workcell(scn), LocalizeParams(), keys, first=True),
            ],
        )
        with_tree(episode, root)
        assert run_until_done(episode, 120) == Status.FAILURE
        storage = py_trees.blackboard.Blackboard.storage
        (adopt,) = [b for b in root.iterate() if b.name == FOUND_IT]
        if not with_contacts:
            assert adopt.feedback_message == NOT_FOUND
            assert storage[KEYS["rejected_key"]] == ["h1"] and storage[KEYS["hypotheses_key"]] == []
            return
        assert adopt.feedback_message == BLOCKED
        (kept,) = storage[KEYS["hypotheses_key"]]
        assert kept.name == "h1" and not kept.localized and storage[KEYS["rejected_key"]] == []
        landed = [x for x in storage["/t/contacts"] if x.source == "lower"]
        assert landed, storage["/t/contacts"]
        nearest = min(np.hypot(*(x.candidate_points()[:, :2] - placed["box"][:2]).T).min() for x in landed)
        assert nearest < 0.05  # where the box stands (its half-diagonal is 4.2 cm)
    finally:
        episode.client.disconnect()
        py_trees.blackboard.Blackboard.clear()

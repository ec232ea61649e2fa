"""Clustering: contacts become hypotheses; two objects close together stay two; a blip is no object."""

import math

import numpy as np
import py_trees
import pytest

from robots.frames import pad_poses
from skills.clustering import ClusterContacts, ClusterParams, _explains, cluster_contacts
from skills.contact import estimate_contact, pad_motion
from skills.coverage import CoverageMap
from skills.hypothesis import UNSURE_CONFIDENCE, Hypothesis
from skills.sweep import SweepTable
from skills.sweep_plan import ArmShape, SweepParams, pan_for
from skills.workcell import Workcell
from tests.explore_setup import run_until_done, scenario, started

CANS = [
    "{name: a, shape: cylinder, radius: 0.03, height: 0.2, mass: 0.3}",
    "{name: b, shape: cylinder, radius: 0.03, height: 0.18, mass: 0.3}",
]
WORKCELL = Workcell(
    (0.45, 0.0), (1.2, 0.9), 0.0, (-0.1, 0.8), (0.4, 0.3, 0.15), 0.01, (0.45, 0.98), (-0.38, 0.38)
)


def test_two_objects_close_together_become_two_clusters(tmp_path):
    # Set up (truth allowed in tests): seed 4 puts the two cans 15 cm apart, at the same reach.
    scn = scenario(tmp_path, CANS, region=(0.64, 0.66, -0.11, 0.11), spacing=0.15, seed=4, budget=300)
    episode = started(scn)
    try:
        run_until_done(episode, 300)
        sweep = next(b for b in episode.tree.root.iterate() if isinstance(b, SweepTable))
        contacts = py_trees.blackboard.Blackboard.storage["/skin_check/contacts"]
        truth = [np.array(o.initial_position[:2]) for o in episode.judge.world.objects]
        assert np.linalg.norm(truth[0] - truth[1]) < 0.16
        cells = np.stack([sweep.coverage.x, sweep.coverage.y], axis=1)
        print()
        for method in ("dbscan", "meanshift"):  # the measurement behind the default (bench: --clustering)
            hypotheses, _ = cluster_contacts(
                contacts, cells, sweep.coverage.free, ClusterParams(method=method)
            )
            errors = [min(math.dist(h.position, t) for h in hypotheses) for t in truth]
            print(f"{method}: {len(hypotheses)} hypotheses from {len(contacts)} contacts, errors {errors}")
            assert len(hypotheses) == 2, method
            assert max(errors) < 0.06, method  # each can has a hypothesis near it ...
            nearest = {int(np.argmin([math.dist(h.position, t) for h in hypotheses])) for t in truth}
            assert nearest == {0, 1}, method  # ... a different one
    finally:
        episode.client.disconnect()


def _blip():
    """A forearm pad firing in mid-sweep at heading 0 with nothing there (what noise would do)."""
    shape = ArmShape("cane", 0.105, 0.095)
    q = shape.pose(pan_for(0.0))
    qd = np.zeros(6)
    qd[0] = 1.0
    return shape, estimate_contact(5, 1.0, q, pad_motion(5, q, qd), qd=qd)


def test_a_blip_that_the_sweep_then_passed_through_is_no_hypothesis():
    shape, blip = _blip()
    coverage = CoverageMap(WORKCELL, SweepParams())
    cells = np.stack([coverage.x, coverage.y], axis=1)
    # Without any sweep over it, a single touch is a (weak) hypothesis: the test can fail ...
    alone, _ = cluster_contacts([blip], cells, coverage.free)
    assert len(alone) == 1 and alone[0].n_contacts == 1
    # ... but the sweep went on (the arm backed off, hopped and swept back through it) and felt nothing.
    coverage.mark_sweep(shape, pan_for(-0.15), pan_for(0.25))
    hypotheses, labels = cluster_contacts([blip], cells, coverage.free)
    assert hypotheses == [] and labels == [-1]


def test_a_blip_beside_real_contacts_does_not_join_or_split_them():
    shape, blip = _blip()
    coverage = CoverageMap(WORKCELL, SweepParams())
    cells = np.stack([coverage.x, coverage.y], axis=1)
    # Two touches of one object about heading -0.3 rad, from either side (pad 5 moving towards it).
    real = []
    for pan, turn in ((pan_for(-0.42), 1.0), (pan_for(-0.18), -1.0)):  # a 7 cm gap between the pads
        q = shape.pose(pan)
        qd = np.zeros(6)
        qd[0] = turn
        real.append(estimate_contact(5, 0.0, q, pad_motion(5, q, qd), qd=qd))
    coverage.mark_sweep(shape, pan_for(-0.15), pan_for(0.25))  # swept freely through the blip
    hypotheses, labels = cluster_contacts([*real, blip], cells, coverage.free)
    assert len(hypotheses) == 1 and labels == [0, 0, -1]
    assert hypotheses[0].n_contacts == 2
    # Midway between the two pads (the forearm sits 4.5 cm left of the arm's heading).
    pads = [pad_poses(np.array(c.q))[5][:2, 3] for c in real]
    middle = 0.5 * sum(math.atan2(p[1], p[0]) for p in pads)
    centre_heading = math.atan2(hypotheses[0].position[1], hypotheses[0].position[0])
    assert centre_heading == pytest.approx(middle, abs=0.02)


def _cluster_again(known: Hypothesis) -> list[str]:
    """Cluster New Contacts over two touches of one object, `known` probed from the first
    clustering of them: the names of the hypotheses it hands on."""
    shape, _ = _blip()
    coverage = CoverageMap(WORKCELL, SweepParams())
    touches = []
    for pan, turn in ((pan_for(-0.42), 1.0), (pan_for(-0.18), -1.0)):
        q = shape.pose(pan)
        qd = np.zeros(6)
        qd[0] = turn
        touches.append(estimate_contact(5, 0.0, q, pad_motion(5, q, qd), qd=qd))
    (first,), _ = cluster_contacts(touches, np.stack([coverage.x, coverage.y], axis=1), coverage.free)
    keys = {
        "contacts_key": "/t/contacts",
        "coverage_key": "/t/coverage",
        "hypotheses_key": "/t/hypotheses",
        "labels_key": "/t/labels",
        "rejected_key": "/t/rejected",
        "members_key": "/t/members",
    }
    behaviour = ClusterContacts("Cluster New Contacts", **keys)
    writer = py_trees.blackboard.Client(name="set-up")
    values = {
        "contacts_key": touches,
        "coverage_key": coverage,
        "hypotheses_key": [known.with_(position=first.position, size=first.size, yaw=first.yaw)],
        "rejected_key": [],
        "members_key": {"groups": {"h0": [0, 1]}, "apart": [], "dropped": [], "used": ["h0"], "learnt": []},
    }
    for key, value in values.items():
        writer.register_key(keys[key], access=py_trees.common.Access.WRITE)
        writer.set(keys[key], value)
    behaviour.tick_once()
    return [h.name for h in py_trees.blackboard.Blackboard.storage["/t/hypotheses"]]


@pytest.mark.parametrize("nearest", [0.0, 0.2, 0.5, 0.8, 1.0])
def test_a_localized_outline_explains_a_contact_only_within_the_stops_tolerance(nearest):
    """Explore_four seed 203: a wrist pad's touch of a bottle passed 1.9 cm from a carton
    already localized, on the pad's far side; taken for the carton's, it was never clustered,
    and the bottle went unfound. A pad that touched an outline stops on it or a little into it
    (its overshoot and compression, `ClusterParams.tolerance_m`), never 2 cm short of it."""
    _, touch = _blip()
    points, normals = np.array(touch.candidates), np.array(touch.normals)
    leading = np.flatnonzero(np.abs(normals[:, 2]) < 0.1)  # the line that leads the motion
    i = leading[round(nearest * (len(leading) - 1))]  # the outline faces this point of it
    n = normals[i, :2] / np.linalg.norm(normals[i, :2])
    behaviour = ClusterContacts("Cluster New Contacts")
    assert behaviour.explained_m == ClusterParams().tolerance_m

    def box(gap: float) -> Hypothesis:
        centre = points[i, :2] + (0.03 + gap) * n
        return Hypothesis("h0", tuple(centre), (0.06, 0.06), math.atan2(n[1], n[0]), localized=True, probes=8)

    for gap in (-0.01, 0.0, 0.01):  # pressed into it, on it, or stopped just short of it
        assert _explains(box(gap), touch, behaviour.explained_m), gap
    for gap in (0.02, 0.03):  # another object stood there: the touch is not this outline's
        assert not _explains(box(gap), touch, behaviour.explained_m), gap


def test_a_hypothesis_pinned_by_one_side_at_most_explains_no_contact():
    probed = Hypothesis("h0", (0.0, 0.0), (0.06, 0.06), 0.0, localized=True, probes=8, confidence=0.94)
    assert _cluster_again(probed) == ["h0"]  # its contacts are its own: nothing new
    # A top felt from above and no side (seed 143): its contacts are clustered again, and what
    # they become stands for the object in its place (before: it explained them away).
    unsure = probed.with_(probes=0, confidence=UNSURE_CONFIDENCE)
    assert _cluster_again(unsure) == ["h1"]

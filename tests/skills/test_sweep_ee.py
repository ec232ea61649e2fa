"""The end-effector-only sweep: the gripper alone finds what stands in its lines, gently."""

import math

import numpy as np
import py_trees

from skills.coverage import CoverageMap
from skills.probe import _rect_distance
from skills.sweep_ee import EndEffectorSweep, plan_lines, tool_footprint
from skills.sweep_plan import SweepParams
from tasks.episode import workcell
from tests.explore_setup import blackboard, run_until_done, scenario, started, with_tree

BOX = "{name: box, shape: box, size: [0.06, 0.06, 0.15], yaw_deg: 20, mass: 0.25}"
BOTTLE = "{name: bottle, shape: cylinder, radius: 0.025, height: 0.25, mass: 0.1, friction: 0.8}"
EE = SweepParams(mode="ee_only")


def _sweep(tmp_path, obj: str):
    """One short line over a one-object region; returns (episode, contacts, sweep)."""
    scn = scenario(tmp_path, [obj], region=(0.69, 0.71, -0.01, 0.01), budget=120)
    episode = started(scn)
    sweep = EndEffectorSweep("EE Sweep", workcell(scn), EE, "/t/contacts", "/t/coverage")
    with_tree(episode, sweep)
    run_until_done(episode, 120)
    return episode, blackboard("/t/contacts") or [], sweep


def test_a_box_in_the_line_is_felt_at_its_surface(tmp_path):
    episode, contacts, sweep = _sweep(tmp_path, BOX)
    try:
        assert sweep.status == py_trees.common.Status.SUCCESS, sweep.feedback_message
        box = episode.judge.world.objects[0]
        centre = np.array(box.initial_position[:2])
        yaw = math.radians(20.0)
        side = [c for c in contacts if c.source == "sweep"]
        assert side, "the line felt nothing"
        assert all(c.pad == -1 for c in contacts)  # the wrist felt it, no pad
        for c in side:
            # Somewhere across the fingers' front, within the stated uncertainty of the outline.
            gaps = np.abs(_rect_distance(c.candidate_points()[:, :2], *centre, 0.03, 0.03, yaw))
            assert gaps.min() <= c.sigma_across, gaps.min()
        report = episode.judge.evaluate()["objects"][0]
        assert not report["toppled"] and report["max_moved_m"] < 0.01
        # The line covered the ground before the box, not where it stands.
        cov = sweep.coverage
        k = int(np.argmin(np.hypot(cov.x - centre[0], cov.y - centre[1])))
        assert not cov.free[k]
    finally:
        episode.client.disconnect()


def test_a_light_tall_bottle_is_felt_and_stays_up(tmp_path):
    episode, contacts, _ = _sweep(tmp_path, BOTTLE)
    try:
        assert any(c.source == "sweep" for c in contacts)
        report = episode.judge.evaluate()["objects"][0]
        assert not report["toppled"] and report["max_moved_m"] < 0.012
    finally:
        episode.client.disconnect()


def test_lines_leave_no_gap_an_object_could_stand_in():
    wc = workcell(scenario_stub())
    lines = plan_lines(wc, EE)
    fp = tool_footprint(EE, wc.max_object_height)
    xs = sorted(line.start[0] + fp.centre for line in lines)  # the middle of the fingers' band
    reach = fp.half + EE.object_min_half_width
    assert xs[0] - reach <= wc.region_x[0] and xs[-1] + reach >= wc.region_x[1]
    assert max(np.diff(xs)) <= 2 * reach
    # The gripper body is behind the fingers' front: the fingers meet what the line finds first.
    assert fp.body[:, 0].max() < fp.lead - 0.003
    cov = CoverageMap(wc, EE)
    for line in lines:  # every line swept freely end to end covers the whole region
        shift = fp.lead * line.direction + fp.centre * np.array(line.side)
        cov.mark_band(np.array(line.start) + shift, np.array(line.end) + shift, fp.half)
    assert cov.covered.all()


def scenario_stub():
    from worlds.scenario import Scenario

    return Scenario.model_validate({"name": "stub", "task": "explore_table"})

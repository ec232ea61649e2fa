"""The table sweep: it finds what stands in front of the arm, says where it touched, stays gentle."""

import dataclasses
import itertools
import math

import numpy as np
import py_trees
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from skills.calibrate import CalibrateSkin
from skills.contact import estimate_contact, pad_motion
from skills.coverage import CoverageMap
from skills.hypothesis import Hypothesis
from skills.motion.collision import CollisionModel
from skills.motion.obstacles import bin_obstacles, standing_room, table_obstacle
from skills.sweep import SweepTable, _pad_points, speed_scale, timed
from skills.sweep_plan import (
    LANDING_REACH_M,
    TOP_BRUSH_M,
    ArmShape,
    SweepParams,
    footprint,
    heading,
    pan_for,
    plan_arcs,
    pose_footprint,
    tip_shapes,
)
from tasks.episode import workcell
from tests.explore_setup import Put, blackboard, run_until_done, scenario, started, with_tree

CAN = "{name: can, shape: cylinder, radius: 0.035, height: 0.2, mass: 0.3}"
BOTTLE = "{name: bottle, shape: cylinder, radius: 0.03, height: 0.25, mass: 0.15}"


def test_object_in_front_of_the_forearm_is_felt_where_it_stands(tmp_path):
    # Set up (truth allowed in tests): one can about 0.75 m out, straight ahead, in the forearm's path.
    scn = scenario(tmp_path, [CAN], region=(0.74, 0.76, -0.01, 0.01), budget=200)
    episode = started(scn)
    try:
        run_until_done(episode, 200)
        sweep = next(b for b in episode.tree.root.iterate() if isinstance(b, SweepTable))
        contacts = py_trees.blackboard.Blackboard.storage["/skin_check/contacts"]
        can = episode.judge.world.objects[0]
        centre, radius = np.array(can.initial_position[:2]), 0.035
        side = [c for c in contacts if c.source == "sweep"]
        assert side, "the sweep felt nothing"
        for c in side:
            # The touch is somewhere on the pad's leading surface: some candidate lies on the can's
            # outline, within the pad's uncertainty across it (stopping overshoot, compression).
            gaps = np.abs(np.linalg.norm(c.candidate_points()[:, :2] - centre, axis=1) - radius)
            assert gaps.min() <= c.sigma_across + 0.004, (c.pad, gaps.min())
        assert any(c.pad in (4, 5, 6, 7) for c in side)  # the forearm met it
        report = episode.judge.evaluate()["objects"][0]
        assert not report["toppled"] and report["max_moved_m"] < 0.01
        # What the sweep passed over freely excludes where the can stands, and most else.
        k = int(np.argmin(np.hypot(sweep.coverage.x - centre[0], sweep.coverage.y - centre[1])))
        assert not sweep.coverage.free[k]
    finally:
        episode.client.disconnect()


def test_a_pad_moving_along_its_axis_touches_with_its_end_cap():
    # The cane tip's wrist pad 8 lies across the arm; turning the base moves it along its axis.
    q = ArmShape("tip", 0.8, 0.085).pose(math.pi)
    qd = np.zeros(6)
    qd[0] = -1.0  # clockwise: the pad's end at the arm's right leads
    motion = pad_motion(8, q, qd)
    contact = estimate_contact(8, 0.0, q, motion, qd=qd)
    # Most likely on the leading end cap (the pad's end at y = -0.005, heading 0 along +x) ...
    assert contact.point[0] == pytest.approx(0.8, abs=1e-3)
    assert contact.point[1] == pytest.approx(-0.005, abs=1e-3)
    assert contact.half_length == pytest.approx(0.06)  # across the cap, not along the 22 cm pad
    # ... and anywhere across it; the pad's outer side, which swings outward, may lead too.
    pts = contact.candidate_points()
    cap = pts[np.abs(pts[:, 1] + 0.005) < 1e-6]
    assert cap[:, 0].min() == pytest.approx(0.74, abs=2e-3) and cap[:, 0].max() == pytest.approx(
        0.86, abs=2e-3
    )


def test_coverage_counts_only_what_the_low_pads_passed_over():
    wc = workcell(scenario_stub())
    cov = CoverageMap(wc, SweepParams())
    shape = tip_shapes(SweepParams())[2]  # the tip at 0.86 m
    cov.mark_sweep(shape, pan_for(-0.2), pan_for(0.2))
    fp = footprint(shape, 0.1, 0.02, tuple(range(11)))
    band = (cov.r > fp.rho.min() - 0.02) & (cov.r < fp.rho.max() + 0.02)
    wedge = np.abs(cov.phi) < 0.15
    assert cov.covered[band & wedge].mean() > 0.9  # inside the swept wedge, within the tip's band
    assert not cov.covered[cov.r < fp.rho.min() - 0.1].any()  # nearer the base: the arm was raised
    assert not cov.covered[np.abs(cov.phi) > 0.75].any()  # beyond the wedge and the pads beside the arm
    assert heading(pan_for(0.3)) == pytest.approx(0.3)


def scenario_stub():
    from worlds.scenario import Scenario

    return Scenario.model_validate({"name": "stub", "task": "skin_check"})


def test_a_landing_is_quick_only_where_the_sweeps_showed_the_ground_free():
    wc = workcell(scenario_stub())
    cov = CoverageMap(wc, SweepParams())
    cane = ArmShape("cane", 0.105, 0.095)
    tallest = wc.max_object_height
    cov.covered[:] = True
    assert cov.landing_free(cane, pan_for(0.0), tallest, 0.085)
    cov.covered[(np.abs(cov.phi - 0.05) < 0.02) & (np.abs(cov.r - 0.7) < 0.02)] = False  # a gap
    assert not cov.landing_free(cane, pan_for(0.0), tallest, 0.085)  # within an object's reach
    assert cov.landing_free(cane, pan_for(-0.7), tallest, 0.085)  # well beside it, both ways
    assert cov.landing_free(cane, pan_for(0.5), tallest, 0.085)
    cov.covered[:] = False
    outside = heading(pan_for(math.pi / 2))  # the arm over the table's side, outside the region
    assert cov.landing_free(cane, pan_for(outside), tallest, 0.085)


def test_a_landing_over_unswept_ground_comes_down_briskly_only_while_no_low_pad_is_over_it():
    # A gap in the coverage under the forearm: the lowering is brisk down to where a pad low
    # enough to meet a top first comes within an object's reach of the gap, gentle from there.
    wc = workcell(scenario_stub())
    params = SweepParams()
    cov = CoverageMap(wc, params)
    cov.covered[:] = True
    cov.covered[np.hypot(cov.x - 0.75, cov.y) < 0.03] = False
    cane, pan = ArmShape("cane", 0.105, 0.095), pan_for(0.0)

    class _Hovering(SweepTable):
        """The sweep's own landing steps, read off its plan without a robot: it hovers over pan."""

        def _robot_q(self):
            return self._hover_of(cane).pose(pan)

    sweep = _Hovering("Sweep", wc, params)
    sweep.coverage, sweep.bb.contacts, sweep._shape = cov, [], cane  # hovering in the shape
    hover, low = sweep._robot_q(), cane.pose(pan)
    tallest, uncovered = sweep._tallest, np.flatnonzero(~cov.covered)  # (the landing covers the gap)
    lowers = [step for step in sweep._land(cane, pan, 1.0, pan, check=False) if step[0].endswith("lower")]
    (_, mid, brisk, _), (_, end, gentle, _) = lowers
    assert np.allclose(end, low)
    assert gentle == speed_scale(hover, low, params.lower_speed_m_s)  # (the test's robot stays at the hover)
    assert brisk == speed_scale(hover, mid, params.free_lower_speed_m_s)

    def over_the_gap(q: np.ndarray) -> bool:
        fp = pose_footprint(q, tallest, LANDING_REACH_M, cov.pads, inset=False)
        return bool(cov.near_discs(uncovered, fp, heading(pan)).any())

    part = float(np.linalg.norm(mid - hover) / np.linalg.norm(low - hover))
    assert 0.1 < part < 0.9
    assert not any(over_the_gap(hover + s * (mid - hover)) for s in np.linspace(0.0, 1.0, 200))
    # No needless gentle stretch: just below the brisk part, a low pad comes over the gap.
    assert any(over_the_gap(hover + s * (low - hover)) for s in np.linspace(part, part + 0.03, 10))


def test_a_cane_arcs_end_just_outside_the_region_is_no_quick_landing_while_a_corner_object_may_reach_it():
    """Explore seed 101: the arc's end, 4 deg outside the region, was taken for free ground, and
    the forearm came down briskly onto a box centred in the region's corner (a protective stop
    at 289 N). Outside the region is free only beyond an object's reach of its centres."""
    wc = workcell(scenario_stub())
    params = SweepParams()
    (arc,) = plan_arcs(wc, params)
    cov = CoverageMap(wc, params)  # nothing swept yet
    tallest = wc.max_object_height + TOP_BRUSH_M
    start, end = sorted((arc.pan_from, arc.pan_to), key=lambda pan: abs(heading(pan)))
    assert abs(heading(end)) > max(abs(cov.phi))  # both ends lie outside the region's headings
    assert not cov.landing_free(arc.shape, start, tallest, LANDING_REACH_M)  # 4 deg beyond its corner
    assert cov.landing_free(arc.shape, end, tallest, LANDING_REACH_M)  # far beyond its side

    class _At(SweepTable):
        """The sweep's own landing steps, read off its plan without a robot."""

        def _robot_q(self):
            return arc.shape.pose(pan_for(0.0))  # standing low over the middle, away from both

    def lowering_speed(pan: float) -> float:
        sweep = _At("Sweep", wc, params)
        sweep.coverage, sweep.bb.contacts = cov, []
        sweep._shape, sweep._low = arc.shape, True  # standing low in the shape
        steps = sweep._land(arc.shape, pan, 1.0, pan, check=False)  # an arc's end: no felt-object check
        _, target, scale, _ = next(step for step in steps if step[0].endswith("lower"))
        here = sweep._robot_q()
        return next(
            v
            for v in (params.lower_speed_m_s, params.free_lower_speed_m_s)
            if scale == speed_scale(here, target, v)
        )

    assert lowering_speed(start) == params.lower_speed_m_s
    assert lowering_speed(end) == params.free_lower_speed_m_s


@settings(max_examples=30, deadline=None)
@given(
    r=st.floats(0.6, 0.95),
    phi=st.floats(-0.5, 0.5),
    gap=st.floats(0.02, 0.08),
    kind=st.sampled_from(["cane", "tip"]),
)
def test_the_quick_free_ground_test_answers_as_the_test_of_every_cell_against_every_disc(r, phi, gap, kind):
    # The k-d tree only picks which cells to test exactly: for any gap in the coverage and any
    # heading, the same answer as every uncovered cell tested against every disc.
    wc = workcell(scenario_stub())
    cov = CoverageMap(wc, SweepParams())
    cov.covered[:] = np.hypot(cov.x - r * math.cos(phi), cov.y - r * math.sin(phi)) > gap
    shape = ArmShape("cane", 0.105, 0.095) if kind == "cane" else tip_shapes(SweepParams())[0]
    fp = footprint(shape, wc.max_object_height, LANDING_REACH_M, cov.pads, inset=False)
    uncovered = np.flatnonzero(~cov.covered)
    tree = cov._tree(uncovered)
    answers = []
    for pan in np.linspace(pan_for(-0.9), pan_for(0.9), 61):
        answers.append(cov._free_under(fp, uncovered, float(pan)))
        assert cov._free_at(fp, uncovered, tree, float(pan)) == answers[-1], pan
    if kind == "cane":
        assert True in answers and False in answers  # the cane passes over the gap and beside it


def test_an_arc_is_brisk_only_where_every_pan_of_it_is_a_landing_the_sweeps_showed_free():
    wc = workcell(scenario_stub())
    cov = CoverageMap(wc, SweepParams())
    cane = ArmShape("cane", 0.105, 0.095)
    tallest, reach, short = wc.max_object_height, 0.1, math.radians(4.0)
    a, b = pan_for(-0.9), pan_for(0.9)
    cov.covered[:] = True
    assert cov.free_stretches(cane, a, b, tallest, reach, short) == [(pytest.approx(b), True)]
    cov.covered[(np.abs(cov.phi - 0.05) < 0.02) & (np.abs(cov.r - 0.7) < 0.02)] = False  # a gap
    stretches = cov.free_stretches(cane, a, b, tallest, reach, short)
    assert [free for _, free in stretches] == [True, False, True]
    (fast_end, _), (slow_end, _), _ = stretches
    assert pan_for(-0.9) < fast_end < pan_for(0.05) < slow_end < b  # the gap lies in the gentle one
    for pan in np.linspace(a, fast_end, 40):
        assert cov.landing_free(cane, pan, tallest, reach)
    for pan in np.linspace(slow_end, b, 40):
        assert cov.landing_free(cane, pan, tallest, reach)
    assert not cov.landing_free(cane, pan_for(0.05), tallest, reach)
    # A second gap further on: the free ground left beyond it, 8 deg, is worth a stop at 4 deg.
    cov.covered[(np.abs(cov.phi - 0.05 - math.radians(30.0)) < 0.02) & (np.abs(cov.r - 0.7) < 0.02)] = False
    assert [free for _, free in cov.free_stretches(cane, a, b, tallest, reach, short)] == [True, False, True]
    longer = math.radians(8.5)
    assert [free for _, free in cov.free_stretches(cane, a, b, tallest, reach, longer)] == [True, False]
    cov.covered[:] = False
    assert cov.free_stretches(cane, a, b, tallest, reach, short) == [(pytest.approx(b), False)]


def test_gaps_at_every_reach_take_one_cane_pass_a_gap_at_one_reach_a_tip():
    wc = workcell(scenario_stub())
    cov = CoverageMap(wc, SweepParams())
    shapes = [ArmShape("cane", 0.105, 0.095), *tip_shapes(SweepParams())]
    cov.covered[:] = True
    cov.covered[np.abs(cov.phi - 0.1) < 0.05] = False  # a shadow behind an object: every radius
    assert cov.next_pass(shapes, 0.0, by_rate=True).shape.kind == "cane"
    cov.covered[:] = True
    cov.covered[(np.abs(cov.phi - 0.1) < 0.05) & (np.abs(cov.r - 0.86) < 0.04)] = False  # one reach
    assert cov.next_pass(shapes, 0.0, by_rate=True).shape.kind == "tip"


def test_shadows_apart_are_one_pass_where_sweeping_on_between_them_costs_less_than_a_landing():
    """Two shadows 1.1 rad apart beyond 0.75 m (where the cane's forearm meets them at one
    heading; each pass sweeps 0.3 rad more, for its discs' width and margins): over free
    ground between them the cane sweeps on briskly (about 2 s) rather than rise and land again
    (5 s); over ground it must sweep gently (objects' cells, explained but not free: about
    6 s) it takes two passes."""
    wc = workcell(scenario_stub())
    cov = CoverageMap(wc, SweepParams())
    cane = ArmShape("cane", 0.105, 0.095)
    tallest = wc.max_object_height + TOP_BRUSH_M
    cov.covered[:] = True
    shadows = ((np.abs(cov.phi + 0.55) < 0.04) | (np.abs(cov.phi - 0.55) < 0.04)) & (cov.r > 0.75)
    cov.covered[shadows] = False
    joined = cov.next_pass([cane], 0.0, by_rate=True, tallest=tallest)
    assert joined.n_cells == int(shadows.sum())
    between = np.abs(cov.phi) < 0.45
    cov.covered[between] = False
    cov.explained[between] = True
    apart = cov.next_pass([cane], 0.0, by_rate=True, tallest=tallest)
    assert 0 < apart.n_cells < int(shadows.sum())
    assert np.all(np.sign(cov.phi[apart.cells]) == np.sign(cov.phi[apart.cells[0]]))  # one shadow


def test_the_ground_an_object_stood_on_is_free_once_it_is_carried_away():
    """No other object's centre lies within its outline grown by the smallest half-width less
    the margin the outline may be off by (5 mm): those cells are covered and free, no more."""
    wc = workcell(scenario_stub())
    cov = CoverageMap(wc, SweepParams())
    yaw = 0.4
    cov.mark_taken((0.7, 0.1), (0.06, 0.08), yaw)
    c, s = math.cos(yaw), math.sin(yaw)
    along = np.abs((cov.x - 0.7) * c + (cov.y - 0.1) * s)
    across = np.abs(-(cov.x - 0.7) * s + (cov.y - 0.1) * c)
    inside = (along <= 0.035 - 1e-9) & (across <= 0.045 - 1e-9)
    outside = (along > 0.035 + 1e-9) | (across > 0.045 + 1e-9)
    assert inside.sum() > 20
    assert cov.covered[inside].all() and cov.free[inside].all()
    assert not cov.covered[outside].any() and not cov.free[outside].any()


def test_a_tip_shape_puts_the_wrist_where_asked_elbow_up_and_the_tool_up():
    from robots.frames import link_poses

    solved = 0
    for reach in np.arange(0.45, 1.2, 0.05):
        for wrist_z in (0.085, 0.15, 0.3, 0.45):
            shape = ArmShape("tip", float(reach), wrist_z)
            try:
                q = shape.pose(math.pi)
            except ValueError:
                continue  # out of reach, or only elbow-down
            links = link_poses(q)
            assert links["wrist_1_link"][0, 3] == pytest.approx(reach, abs=1e-9)
            assert links["wrist_1_link"][2, 3] == pytest.approx(wrist_z, abs=1e-9)
            assert links["flange"][2, 2] == pytest.approx(1.0, abs=1e-12)
            elbow = links["forearm_link"][:3, 3]
            shoulder_z = links["upper_arm_link"][2, 3]
            under = shoulder_z + (wrist_z - shoulder_z) * elbow[0] / reach  # the shoulder-wrist line
            assert elbow[2] > under  # elbow up
            solved += 1
    assert solved >= 40


def _sweeps_and_feels_unmoved(episode, children: list, centre: np.ndarray, radius: float) -> None:
    """Calibrate, run `children` (the set-up and a sweep writing /t/contacts) to success; the
    sweep felt the round object of `radius` at `centre` on its outline (within 1 cm), and it
    neither toppled nor moved 1 cm."""
    with_tree(
        episode, py_trees.composites.Sequence("Shadow", memory=True, children=[CalibrateSkin(), *children])
    )
    assert run_until_done(episode, 60) == py_trees.common.Status.SUCCESS
    felt = [c for c in blackboard("/t/contacts") if c.source == "sweep"]
    gaps = [np.abs(np.linalg.norm(c.candidate_points()[:, :2] - centre, axis=1) - radius).min() for c in felt]
    assert felt and min(gaps) < 0.01, gaps
    report = episode.judge.evaluate()["objects"][0]
    assert not report["toppled"] and report["max_moved_m"] < 0.01


def _first_object_in_explored_map(episode, scn, reaches: tuple[float, ...] | None = None, wc=None):
    """The first object's centre, radius from the base axis and heading; sweep settings with one
    tip reaching it (or `reaches`); the workcell (or `wc`); and a coverage map all explored."""
    obj = episode.judge.world.objects[0]
    centre = np.array(obj.initial_position[:2])
    r, phi = float(np.hypot(*centre)), math.atan2(centre[1], centre[0])
    params = SweepParams(tip_reaches=reaches or (round(r, 3),))
    wc = wc or workcell(scn)
    coverage = CoverageMap(wc, params)
    coverage.covered[:] = True
    return centre, r, phi, params, wc, coverage


def _shadow_around(coverage: CoverageMap, r: float, phi: float) -> None:
    """Explored, but for a shadow around an object at radius r and heading phi (8 deg either
    way, 5 cm nearer and further)."""
    coverage.covered[(np.abs(coverage.phi - phi) < math.radians(8)) & (np.abs(coverage.r - r) < 0.05)] = False


def test_a_shadow_pass_whose_near_end_is_blocked_starts_from_its_far_end(tmp_path):
    """Explore seed 149: known objects stood under every landing before a shadow's near end, so
    its pass was dropped and the bottle in it never felt. The pass now starts from the far end."""
    scn = scenario(tmp_path, [CAN], region=(0.6, 0.9, -0.15, 0.15), budget=60)
    episode = started(scn)
    try:
        centre, r, phi, params, wc, coverage = _first_object_in_explored_map(episode, scn)
        _shadow_around(coverage, r, phi)
        # Known boxes 15 cm further out, all along the side the arm comes from (heading 0): no
        # landing there within 40 degrees keeps its pads clear of them; the pass itself does.
        known = [
            Hypothesis(
                f"k{i}", ((r + 0.15) * math.cos(a), (r + 0.15) * math.sin(a)), (0.06, 0.06), 0.0, 0.25
            ).with_(localized=True, shape="box", confidence=1.0)
            for i, a in enumerate(phi + math.radians(d) for d in range(14, 70, 8))
        ]
        sweep = SweepTable(
            "Tips",
            wc,
            params,
            "/t/contacts",
            coverage_key="/t/coverage",
            phase="tips",
            hypotheses_key="/t/known",
        )
        _sweeps_and_feels_unmoved(
            episode, [Put("/t/coverage", coverage), Put("/t/known", known), sweep], centre, 0.035
        )
    finally:
        episode.client.disconnect()


def test_a_later_look_sweeps_its_gaps_with_the_cane_even_a_gap_a_tip_would_sweep_quicker(tmp_path):
    """Once the objects found are gone, the cane sweeps every reach of the gaps left in one pass.
    Chosen by rate, a tip takes a gap at its own reach (here, around a can) and a pass per
    reach (three_objects seed 34: four passes, 44 s; the cane's one, 21 s). The cane feels
    the can without moving it."""
    scn = scenario(tmp_path, [CAN], region=(0.6, 0.9, -0.15, 0.15), budget=60)
    episode = started(scn)
    try:
        centre, r, phi, params, wc, coverage = _first_object_in_explored_map(episode, scn)
        _shadow_around(coverage, r, phi)
        (cane,) = [arc.shape for arc in plan_arcs(wc, params)]
        tallest = wc.max_object_height + TOP_BRUSH_M
        assert (
            coverage.next_pass([cane, *tip_shapes(params)], 0.0, by_rate=True, tallest=tallest).shape.kind
            == "tip"
        )
        sweep = SweepTable("Gaps", wc, params, "/t/contacts", coverage_key="/t/coverage", phase="gaps")
        _sweeps_and_feels_unmoved(episode, [Put("/t/coverage", coverage), sweep], centre, 0.035)
        assert {c.shape for c in blackboard("/t/contacts") if c.source == "sweep"} == {cane.name}
    finally:
        episode.client.disconnect()


ABOVE_THE_BIN_Q = (4.49, -1.29, 1.08, -1.36, -1.57, 2.23)  # gripper down, as a place's retreat leaves it


def test_a_later_look_plans_its_way_over_from_above_the_bin_around_where_objects_may_stand(tmp_path):
    """A later look starts where the last place left the gripper, pointing down above the bin
    (three_objects seed 7). Straight over to a hover, the gripper's flip would swing it
    through the forearm; the planned way keeps clear of the table, the bin and the room where
    objects not found yet may stand, and of the arm itself."""
    scn = scenario(tmp_path, [CAN], region=(0.6, 0.9, -0.15, 0.15), budget=60)
    episode = started(scn)
    try:
        wc, params = workcell(scn), SweepParams()
        sweep = SweepTable("Gaps", wc, params, "/t/contacts", phase="gaps")
        sweep.setup(robot=episode.robot)
        (cane,) = [arc.shape for arc in plan_arcs(wc, params)]
        start, goal = np.array(ABOVE_THE_BIN_Q), sweep._hover_of(cane).pose(pan_for(0.0))
        path = sweep._planned_over(start, goal)
        assert path is not None and np.allclose(path[0], start) and np.allclose(path[-1], goal)
        z0 = wc.table_height
        known = CollisionModel(
            [
                table_obstacle(wc.table_center, wc.table_size, z0),
                *bin_obstacles(wc.bin_position, wc.bin_size, wc.bin_wall, z0),
                standing_room(wc.region_x, wc.region_y, wc.max_object_height, z0),
            ],
            base_z=z0,
        )
        dense = np.vstack(
            [
                np.linspace(a, b, max(2, math.ceil(float(np.max(np.abs(b - a))) / 0.005) + 1))
                for a, b in itertools.pairwise(path)
            ]
        )
        assert known.first_invalid(dense) is None
        collision = known.first_invalid(np.linspace(start, goal, 400))
        assert collision is not None and "pad_10" in collision[1], collision
    finally:
        episode.client.disconnect()


def test_a_sliver_of_twenty_possible_centres_is_still_swept(tmp_path):
    """Explore seed 149: the bottle stood in a 21-cell sliver of the coverage map that a tip
    pass did not think worth its landing (30 cells were asked). A cell is a possible centre:
    12 are asked now, and the bottle in such a sliver is felt without moving it."""
    scn = scenario(tmp_path, [BOTTLE], region=(0.6, 0.9, -0.15, 0.15), budget=60)
    episode = started(scn)
    try:
        centre, r, phi, params, wc, coverage = _first_object_in_explored_map(episode, scn)
        sliver = (np.abs(coverage.r - r) < 0.015) & (np.abs(coverage.phi - phi) * r < 0.035)
        coverage.covered[sliver] = False
        assert params.min_pass_cells <= int(sliver.sum()) < 30
        sweep = SweepTable("Tips", wc, params, "/t/contacts", coverage_key="/t/coverage", phase="tips")
        _sweeps_and_feels_unmoved(episode, [Put("/t/coverage", coverage), sweep], centre, 0.03)
    finally:
        episode.client.disconnect()


def test_a_pass_backs_away_to_land_only_as_far_as_its_raised_pads_stay_off_what_was_felt():
    """Clear_table seed 13: a tip pass's start was clear, but to land it backed 30 deg away,
    and its forearm, 23 cm up, swept through a 25 cm can felt a moment before: the can tipped
    over unfelt. The room to back away ends where the raised pads would come near the can."""
    wc = workcell(scenario_stub())
    params = SweepParams()
    cov = CoverageMap(wc, params)
    tip = ArmShape("tip", 0.98, params.tip_wrist_z)
    can = np.array([[0.82 + dx, dy, 0.25] for dx in (-0.03, 0.0, 0.03) for dy in (-0.03, 0.0, 0.03)])
    clear = (can, params.landing_clearance_m, wc.max_object_height)
    back = math.radians(40.0)
    # the raised pads would cross the can between the two safe stretches
    (_, a1), (b0, _) = cov.safe_intervals(tip, -1.0, 1.0, *clear)
    assert b0 - a1 > math.radians(5.0)
    for start in np.linspace(a1 - math.radians(30.0), a1, 7):
        room = cov.room_beyond(tip, start, 1.0, *clear, back)
        assert start <= room <= a1 + 1e-9  # towards the can: never into it
    for start in np.linspace(b0, b0 + math.radians(30.0), 7):
        room = cov.room_beyond(tip, start, -1.0, *clear, back)
        assert b0 - 1e-9 <= room <= start
    assert cov.room_beyond(tip, a1, 1.0, *clear, back) == a1  # right beside it: no room at all
    assert cov.room_beyond(tip, a1, -1.0, *clear, back) == pytest.approx(a1 - back)  # away: all of it


def test_a_light_bottle_inside_a_tips_forearm_reach_is_felt_by_a_shorter_tip_first(tmp_path):
    """Explore seed 149: a 0.16 kg bottle stood unfelt 0.51 m out, in a shadow that reaches
    further out too. The 0.62 m tip's pass, the larger, came first; its raised forearm met the
    bottle 23 cm up at 0.14 N, below a pad's threshold, and tipped it. The shorter tip's pass
    over the cells under that forearm now comes first and feels the bottle unmoved (without
    it, this bottle, the lightest of the explore scenario's, falls)."""
    light = "{name: bottle, shape: cylinder, radius: 0.026, height: 0.25, mass: 0.1}"
    scn = scenario(tmp_path, [light], region=(0.51, 0.52, -0.005, 0.005), budget=90)
    episode = started(scn)
    try:
        wide = dataclasses.replace(workcell(scn), region_x=(0.45, 0.98), region_y=(-0.38, 0.38))
        centre, _, phi, params, wc, coverage = _first_object_in_explored_map(
            episode, scn, reaches=(0.5, 0.62), wc=wide
        )
        # Explored, but for a shadow from 0.45 m to 0.66 m out.
        shadow = (np.abs(coverage.phi - phi) < math.radians(8)) & (coverage.r < 0.66)
        coverage.covered[shadow] = False
        first = coverage.next_pass(tip_shapes(params), 0.0, tallest=wc.max_object_height + TOP_BRUSH_M)
        assert first.shape.a == 0.5
        assert coverage.next_pass(tip_shapes(params), 0.0).shape.a == 0.62  # the larger, but for that
        sweep = SweepTable("Tips", wc, params, "/t/contacts", coverage_key="/t/coverage", phase="tips")
        _sweeps_and_feels_unmoved(episode, [Put("/t/coverage", coverage), sweep], centre, 0.026)
    finally:
        episode.client.disconnect()


def test_a_cane_arc_swings_so_that_a_touch_anywhere_in_the_region_is_no_faster_than_the_sweep_speed():
    """The cane's wrist end swings beyond the region, where nothing stands: the arc's pace is
    set where a touch can happen, no faster and no slower."""
    wc = workcell(scenario_stub())
    p = SweepParams()
    cane = ArmShape("cane", *p.arcs[0])
    q0, q1 = cane.pose(pan_for(-0.6)), cane.pose(pan_for(0.6))
    # the farthest centre the region allows, and a box corner of the size class beyond it
    reach = max(math.hypot(x, y) for x in wc.region_x for y in wc.region_y) + LANDING_REACH_M
    trajectory = timed(np.vstack([q0, q1]), speed_scale(q0, q1, p.speed_m_s, reach))
    _, qd = trajectory.sample_many(np.linspace(0.0, trajectory.duration, 400))
    fastest = float(np.max(np.abs(qd[:, 0]))) * reach  # a point on a pad over the region's edge
    assert 0.97 * p.speed_m_s < fastest <= p.speed_m_s * (1 + 1e-6)
    # its outer pads do move faster than that, beyond the region: without the reach it is slower
    outer = float(np.max(np.hypot(*_pad_points(q0)[:, :2].T))) + 0.06
    assert outer > reach + 0.05
    plain = timed(np.vstack([q0, q1]), speed_scale(q0, q1, p.speed_m_s))
    assert plain.duration > trajectory.duration * (outer - 0.05) / reach
    # any other motion keeps every pad below the speed (a lowering may land on a top anywhere)
    low, high = cane.pose(pan_for(0.0)), ArmShape("cane", 0.3, 0.29).pose(pan_for(0.0))
    assert speed_scale(high, low, p.speed_m_s, reach) == speed_scale(high, low, p.speed_m_s)


def test_a_pass_that_leaves_what_lies_between_to_a_later_look_feels_each_end_object_from_outside(tmp_path):
    """Without hops (clear_table's looks: a later one sweeps what lies between once the objects
    met are gone), the cane sweeps from one end until it meets a can, then from the other end
    back until it meets the other: each can is felt from its outer side only, where it stands,
    unmoved, and the ground between them is left unexplored. The arm lands twice, at the ends."""
    second = CAN.replace("name: can", "name: can2")
    scn = scenario(tmp_path, [CAN, second], region=(0.7, 0.8, -0.3, 0.3), spacing=0.35, budget=120)
    episode = started(scn)
    try:
        wc = workcell(scn)
        sweep = SweepTable(
            "Cane", wc, SweepParams(), "/t/contacts", coverage_key="/t/coverage", phase="cane", hop=False
        )
        with_tree(
            episode, py_trees.composites.Sequence("Both Ends", memory=True, children=[CalibrateSkin(), sweep])
        )
        messages = []
        status = py_trees.common.Status.RUNNING
        while (
            status in (py_trees.common.Status.RUNNING, py_trees.common.Status.INVALID)
            and episode.robot.time < 120
        ):
            status = episode.tick()
            if sweep.feedback_message and (not messages or messages[-1] != sweep.feedback_message):
                messages.append(sweep.feedback_message)
        assert status == py_trees.common.Status.SUCCESS
        assert sum(m.endswith(": lower") for m in messages) == 2, messages
        felt = [c for c in blackboard("/t/contacts") if c.source == "sweep"]
        cans = [np.array(o.initial_position[:2]) for o in episode.judge.world.objects]
        turns = []
        for centre in cans:
            mine = [
                c
                for c in felt
                if np.abs(np.linalg.norm(c.candidate_points()[:, :2] - centre, axis=1) - 0.035).min() < 0.01
            ]
            assert mine, f"the can at {centre} was not felt"
            # The base's turn when it touched: the sign of the pad's motion about the base axis.
            turn = {int(np.sign(np.cross(c.point, c.direction)[2])) for c in mine}
            assert len(turn) == 1, turn  # from one side only
            turns.append(turn.pop())
        assert turns[0] == -turns[1]  # the two cans from opposite sides
        coverage = sweep.coverage
        between = 0.5 * (cans[0] + cans[1])
        between *= np.linalg.norm(cans[0]) / np.linalg.norm(between)  # at the cans' reach
        k = int(np.argmin(np.hypot(coverage.x - between[0], coverage.y - between[1])))
        assert not coverage.covered[k]
        for report in episode.judge.evaluate()["objects"]:
            assert not report["toppled"] and report["max_moved_m"] < 0.01
    finally:
        episode.client.disconnect()

"""Grasp skills on one known object in simulation: blind vs haptic, an estimate 2 cm off, a glass.

The world and the judge are read here only to set the scene up (the estimate the
robot is handed) and to check what happened; the skills never see them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import py_trees
import pytest
from py_trees.common import Access, Status

from skills.calibrate import CalibrateSkin
from skills.grasp import grasp_sequence
from skills.grasp_motion import RobotProcedure, StepFailedError
from skills.grasp_plan import (
    GraspParams,
    GraspPlanError,
    ObjectEstimate,
    closing_candidates,
    collision_model,
    fingers_around,
    grasp_height,
    plan_grasp,
    reference_q,
)
from skills.grasp_state import GraspState, StateRule, classify, contact_centroid
from skills.motion.poses import down_pose
from skills.verify import VerifyGrasp
from tasks.episode import start_episode, workcell
from tasks.registry import task_names
from worlds.scenario import load_scenario

CAN = "{name: can, shape: cylinder, radius: 0.035, height: 0.20, mass: 0.3}"
BOX = "{name: box, shape: box, size: [0.06, 0.06, 0.18], mass: 0.25, yaw_deg: 30}"
GLASS = "{name: glass, shape: cylinder, radius: 0.03, height: 0.15, mass: 0.2, fragile: {break_force_n: 15}}"


def one_object_scenario(tmp_path: Path, spec: str, name: str = "one", at=(0.70, 0.0)) -> Path:
    """A scenario whose single object stands at `at` (0.70, 0.0 by default): the region is a point."""
    path = tmp_path / f"{name}.yaml"
    x, y = at
    path.write_text(
        f"name: {name}\ntask: skin_check\nseed: 1\n"
        f"world:\n  region: {{x: [{x}, {x + 1e-4}], y: [{y}, {y + 1e-4}]}}\n"
        f"  objects:\n    - {spec}\n"
        "budget: {robot_time_s: 120}\n"
    )
    return path


@dataclass
class Outcome:
    status: Status
    reason: str | None
    verdict: dict
    lifted_m: float
    events: list
    robot_time_s: float


def run_skills(
    scenario_path: Path,
    make_tree,
    offset_xy=(0.0, 0.0),
    max_s: float = 40.0,
    yaw_error_deg: float = 0.0,
    setup=None,
    outline: tuple[float, float] | None = None,
) -> Outcome:
    """Calibrate, then run the tree on the object's estimate (the truth moved by offset_xy, turned).

    `setup(episode)`, if given, runs before the first tick (a test's hook into the simulation).
    `outline`: an estimated box footprint (m) in place of the true one.
    """
    scenario = load_scenario(scenario_path, tasks=task_names())
    episode = start_episode(scenario, 1)
    if setup is not None:
        setup(episode)
    try:
        cell = workcell(scenario)
        obj = episode.judge.world.objects[0]
        x, y, z0 = obj.initial_position
        estimate = ObjectEstimate(
            obj.name,
            (x + offset_xy[0], y + offset_xy[1]),
            obj.footprint if outline is None else outline,
            obj.initial_yaw + math.radians(yaw_error_deg),
            obj.height,
            obj.shape == "cylinder" and outline is None,
        )
        bb = py_trees.blackboard.Client(name="test setup")
        for key, value in (("/grasp/target", estimate), ("/grasp/hypotheses", [estimate])):
            bb.register_key(key, Access.WRITE)
            bb.set(key, value)
        root = py_trees.composites.Sequence("Test", memory=True, children=[CalibrateSkin(), make_tree(cell)])
        episode.tree = py_trees.trees.BehaviourTree(root)
        episode.tree.visitors.append(episode.observer)
        episode.tree.setup(robot=episode.robot)
        status = Status.RUNNING
        while status in (Status.RUNNING, Status.INVALID) and episode.robot.time < max_s:
            status = episode.tick()
        z = episode.client.getBasePositionAndOrientation(obj.body)[0][2]
        log = py_trees.blackboard.Blackboard.storage.get("/grasp/log")
        return Outcome(
            status,
            episode.observer.reason(),
            episode.judge.evaluate(),
            z - z0,
            log.events if log else [],
            episode.robot.time,
        )
    finally:
        episode.client.disconnect()
        py_trees.blackboard.Blackboard.clear()


def pick(haptic: bool):
    def make(cell):
        params = GraspParams(haptic_feedback=haptic)
        return py_trees.composites.Sequence(
            "Pick", memory=True, children=[grasp_sequence(cell, params), VerifyGrasp()]
        )

    return make


def test_blind_grasp_on_an_exact_estimate_lifts_the_object(tmp_path: Path) -> None:
    out = run_skills(one_object_scenario(tmp_path, CAN), pick(haptic=False))
    assert out.status == Status.SUCCESS, out.reason
    assert out.lifted_m == pytest.approx(0.03, abs=0.005)
    assert out.verdict["objects"][0]["max_moved_m"] < 0.005


def test_two_cm_off_blind_pushes_while_haptic_recentres(tmp_path: Path) -> None:
    path = one_object_scenario(tmp_path, CAN)
    blind = run_skills(path, pick(haptic=False), offset_xy=(0.02, 0.0))
    pushed = blind.verdict["objects"][0]["max_moved_m"]
    assert blind.status == Status.FAILURE or pushed > 0.01
    haptic = run_skills(path, pick(haptic=True), offset_xy=(0.02, 0.0))
    assert haptic.status == Status.SUCCESS, haptic.reason
    assert haptic.lifted_m > 0.025
    assert haptic.verdict["objects"][0]["max_moved_m"] < 0.005
    assert any(e["event"] in ("re-centre", "descent correction") for e in haptic.events)


def test_a_recentre_the_other_finger_stopped_is_not_undone(tmp_path: Path) -> None:
    """A box met across a corner (its yaw 15 deg off) is wider than estimated: the first
    re-centre overshoots until the other finger touches; the fingers then close on it
    instead of re-centring back and forth."""
    out = run_skills(one_object_scenario(tmp_path, BOX, "box"), pick(True), (0.01, 0.0), yaw_error_deg=15)
    assert out.status == Status.SUCCESS, out.reason
    shifts = [e["shift_m"] for e in out.events if e["event"] == "re-centre"]
    assert shifts and all(s * shifts[0] > 0 for s in shifts), shifts
    assert out.verdict["objects"][0]["max_moved_m"] < 0.01


def test_a_grip_one_pad_presses_far_harder_is_evened_out_by_stepping_towards_it(tmp_path: Path) -> None:
    """A can estimated 4 mm off along the closing axis: the table holds it where the first
    finger pushed it, 7 N against 3 N, and no width evens that out (seeds 24 and 39's 0.3 kg
    can, until the fingers closed at top speed to 8 mm short of where they slow down: that
    one slides into the middle now; a 0.5 kg one is still held)."""
    heavy = CAN.replace("mass: 0.3", "mass: 0.5")
    out = run_skills(one_object_scenario(tmp_path, heavy), pick(haptic=True), offset_xy=(0.004, 0.0))
    assert out.status == Status.SUCCESS, out.reason
    balances = [e["forces_n"] for e in out.events if e["event"] == "balance"]
    assert balances and all(abs(a - b) > 3.0 for a, b in balances), balances
    settled = next(e["forces_n"] for e in out.events if e["event"] == "grip settled")
    assert abs(settled[0] - settled[1]) < 3.0
    # Settled at the band's floor, it slips a few mm as the lift starts, until the check re-grips.
    assert out.lifted_m > 0.02 and out.verdict["objects"][0]["max_moved_m"] < 0.005


def test_haptic_force_regulation_keeps_a_glass_whole(tmp_path: Path) -> None:
    path = one_object_scenario(tmp_path, GLASS, "glass")
    blind = run_skills(path, pick(haptic=False))
    assert blind.verdict["objects"][0]["broken"]  # 25 N is the RG6's least force: too much
    haptic = run_skills(path, pick(haptic=True))
    assert haptic.status == Status.SUCCESS, haptic.reason
    glass = haptic.verdict["objects"][0]
    assert not glass["broken"] and glass["max_force_n"] < 12.0
    assert haptic.lifted_m > 0.025


def test_a_glass_estimated_too_narrow_is_still_closed_on_gently(tmp_path: Path) -> None:
    """The 6 cm glass estimated as a 4.6 x 6.4 cm box: closing across its 4.6 cm side, the
    fingers must already be slow when they meet it at 6 cm (quick, they broke it at 26 N)."""
    out = run_skills(one_object_scenario(tmp_path, GLASS, "glass"), pick(haptic=True), outline=(0.046, 0.064))
    glass = out.verdict["objects"][0]
    assert not glass["broken"] and glass["max_force_n"] < 12.0, glass["max_force_n"]


# -- planning and the grasp state, without a simulator ----------------------------------------------


def _cell():
    from skills.workcell import Workcell

    return Workcell(
        (0.45, 0.0), (1.2, 0.9), 0.0, (-0.1, 0.8), (0.4, 0.3, 0.15), 0.01, (0.45, 1.0), (-0.45, 0.45)
    )


def test_a_box_is_grasped_across_its_narrower_side() -> None:
    box = ObjectEstimate("box", (0.7, 0.1), (0.12, 0.06), math.radians(30), 0.18)
    yaw, width = closing_candidates(box, 0.0)[0]
    assert width == pytest.approx(0.06)
    assert math.isclose(math.cos(2 * (yaw - (math.radians(30) + math.pi / 2))), 1.0, abs_tol=1e-9)
    plan = plan_grasp(box, [box], _cell(), GraspParams())
    assert plan.opening == pytest.approx(0.06 + 0.05)
    assert plan.grasp[:3, 2] == pytest.approx([0, 0, -1])
    # the pads sit on the object and the gripper body above its top
    assert plan.grasp_z == pytest.approx(grasp_height(box, GraspParams(), 0.0))
    assert 0.18 - 0.064 < plan.grasp_z < 0.18 - 0.01


def test_too_wide_an_object_is_refused_with_the_reason() -> None:
    wide = ObjectEstimate("crate", (0.7, 0.0), (0.2, 0.2), 0.0, 0.1)
    with pytest.raises(GraspPlanError, match="wider than the gripper"):
        plan_grasp(wide, [wide], _cell(), GraspParams())


def test_a_neighbour_in_the_fingers_way_turns_the_grasp() -> None:
    can = ObjectEstimate("can", (0.7, 0.0), (0.07, 0.07), 0.0, 0.2, round=True)
    free = plan_grasp(can, [can], _cell(), GraspParams())
    axis = free.closing_axis[:2]
    # a neighbour 11 cm away along the free plan's closing axis: the open fingers would hit it
    neighbour = ObjectEstimate(
        "other", tuple(np.array(can.center_xy) + 0.11 * axis), (0.07, 0.07), 0.0, 0.2, True
    )
    turned = plan_grasp(can, [can, neighbour], _cell(), GraspParams())
    assert abs(float(np.dot(turned.closing_axis[:2], axis))) < 0.95


@pytest.mark.parametrize("wrist", [-5.5, -2.0, 1.0, 3.5])
def test_a_grasp_turns_the_wrist_it_has_by_a_quarter_turn_at_most(wrist: float) -> None:
    """From the arm as it stands (joint 6 wound round by carries), not from joint 6's home
    angle: the gripper is symmetric, so no grasp needs more than a quarter turn (where the
    carry after it stays within joint 6's limits, as it does from each of these)."""
    can = ObjectEstimate("can", (0.7, 0.1), (0.07, 0.07), 0.0, 0.2, round=True)
    box = ObjectEstimate("box", (0.6, -0.2), (0.12, 0.06), math.radians(30), 0.18)
    q_now = np.array([math.pi + 0.2, -1.9, 1.9, -1.571, -1.571, wrist])
    for target in (can, box):
        plan = plan_grasp(target, [target], _cell(), GraspParams(), q_now=q_now)
        assert abs(plan.q_pregrasp[5] - wrist) <= math.pi / 2 + 1e-6
        assert plan.grasp[:3, 2] == pytest.approx([0, 0, -1])
        if not target.round:  # still across the box's narrower side
            assert abs(math.cos(plan.closing_yaw - (target.yaw + math.pi / 2))) == pytest.approx(1.0)


@pytest.mark.parametrize("slot", range(6))
def test_a_grasp_after_carries_unwinds_the_wrist_so_the_next_carry_needs_no_wrist_flip(slot: int) -> None:
    """Every carry winds joint 6 on as the base turns to the bin; a grasp that kept 5.4 rad
    left the carry above the bin only a pose with the wrist flipped (seed 7's third, 7 s)."""
    from robots.kinematics import ik
    from skills.place import PlaceParams, bin_slot

    cell = _cell()
    can = ObjectEstimate("can", (0.82, -0.2), (0.07, 0.07), 0.0, 0.2, round=True)
    q_now = np.array([math.pi - 0.2, -1.9, 1.9, -1.571, -1.571, 5.4])
    plan = plan_grasp(can, [can], cell, GraspParams(), q_now=q_now)
    q = plan.q_pregrasp
    assert abs(q[5] - (5.4 - math.pi)) <= math.pi / 2 + 1e-6  # half a turn back, and a quarter at most
    # The carry's own pick above a slot: the tool's yaw kept in the world as the base turns.
    xy = bin_slot(cell, slot, PlaceParams())
    q_ref = reference_q(xy)
    q_ref[5] = q[5] + (q_ref[0] - q[0])
    above = down_pose((*xy, 0.45), plan.closing_yaw)
    carried = ik(above, q_ref)[0]
    assert carried[4] == pytest.approx(-math.pi / 2, abs=1e-6)  # wrist 2 as it was: no flip
    assert abs(carried[5]) < 2 * math.pi


def test_grasp_states_from_finger_forces() -> None:
    rule = StateRule(touch_n=0.5, hold_floor_n=4.0, excessive_n=11.0, slip_rows=1.5)
    assert classify(np.array([0.1, 6.0]), rule) is GraspState.NO_CONTACT
    assert classify(np.array([2.0, 3.0]), rule) is GraspState.SLIDING
    assert classify(np.array([5.0, 6.0]), rule) is GraspState.SAFE
    assert classify(np.array([5.0, 6.0]), rule, drift_rows=2.0) is GraspState.SLIDING
    assert classify(np.array([5.0, 12.0]), rule) is GraspState.EXCESSIVE
    grid = np.zeros((2, 13, 6))
    grid[:, 4, 2] = 3.0
    grid[:, 6, 2] = 1.0
    assert contact_centroid(grid) == pytest.approx(4.5)
    assert contact_centroid(np.zeros((2, 13, 6))) is None


def test_a_retry_lets_go_of_the_last_grip_first(tmp_path: Path) -> None:
    """A second attempt after a held grasp sets the can down and opens before it moves on.

    The last grip's force loop must stop: left running, it kept closing the empty fingers
    through the next approach, and they landed on the object's top.
    """

    def twice(cell):
        params = GraspParams(haptic_feedback=True)
        return py_trees.composites.Sequence(
            "Two Attempts",
            memory=True,
            children=[grasp_sequence(cell, params, name="First"), grasp_sequence(cell, params, name="Retry")],
        )

    out = run_skills(one_object_scenario(tmp_path, CAN), twice)
    assert out.status == Status.SUCCESS, out.reason
    assert any(e["event"] == "set down what the last grip held" for e in out.events)
    assert [e["event"] for e in out.events].count("grip settled") == 2
    can = out.verdict["objects"][0]
    assert not can["toppled"] and can["max_moved_m"] < 0.01
    assert out.lifted_m > 0.025


class _Note(py_trees.behaviour.Behaviour):
    """Note the TCP height and the finger opening when ticked (a test's probe of the robot)."""

    def __init__(self, into: dict) -> None:
        super().__init__("Note")
        self.into = into

    def setup(self, **kwargs) -> None:
        self.robot = kwargs["robot"]

    def update(self) -> Status:
        from robots.kinematics import tool_pose

        self.into["tcp_z"] = float(tool_pose(self.robot.commanded_q)[2, 3])
        self.into["width"] = float(self.robot.sense().gripper_width)
        return Status.SUCCESS


def test_letting_go_before_a_retry_leaves_the_object_standing_and_the_fingers_open_above(
    tmp_path: Path,
) -> None:
    """Fingers closed on the can (an attempt that failed after the closing): Let Go opens and
    rises above every object expected without moving the can, so the probes that follow cannot
    drag it over."""
    from skills.grasp import ApproachPregrasp, CloseHaptic, DescendToGrasp, LetGo, PlanGrasp

    noted: dict = {}

    def closed_then_let_go(cell):
        params = GraspParams(haptic_feedback=True)
        steps = [PlanGrasp, ApproachPregrasp, DescendToGrasp, CloseHaptic, LetGo]
        children = [kind(kind.__name__, cell, params) for kind in steps]
        noted["tallest"] = cell.max_object_height
        return py_trees.composites.Sequence("Let Go", memory=True, children=[*children, _Note(noted)])

    out = run_skills(one_object_scenario(tmp_path, CAN), closed_then_let_go)
    assert out.status == Status.SUCCESS, out.reason
    assert "grip settled" in [e["event"] for e in out.events]
    can = out.verdict["objects"][0]
    assert not can["toppled"] and can["max_moved_m"] < 0.01
    # The robot's base stands on the table: TCP heights in its frame are heights above the table.
    assert noted["tcp_z"] > noted["tallest"] and noted["width"] > 0.07 + 0.015


def test_a_fingertip_landing_on_the_top_is_relieved_and_recentred(tmp_path: Path) -> None:
    """An estimate 3 cm off along the closing axis: a fingertip lands on the can's rim. The
    haptic descent lets go of the press at once, moves by half the opening towards that
    finger, opens wider (the landing leaves a radius of doubt) and grasps; the can stays put."""
    out = run_skills(one_object_scenario(tmp_path, CAN), pick(True), offset_xy=(0.03, 0.0))
    assert out.status == Status.SUCCESS, out.reason
    landings = [e for e in out.events if e.get("why") == "a fingertip met the top"]
    assert len(landings) == 1, out.events
    can = out.verdict["objects"][0]
    assert not can["toppled"] and can["max_moved_m"] < 0.005
    assert out.lifted_m > 0.025


def test_a_grip_off_the_pads_centre_line_is_remade_over_the_objects_axis(tmp_path: Path) -> None:
    """An estimate 2.5 cm off across the closing direction: the can presses the pads at their
    edge (a grip that slipped out on every carry). The taxel columns say how far off it is;
    the fingers open, the tool moves over the can's axis and closes again."""
    out = run_skills(one_object_scenario(tmp_path, CAN), pick(True), offset_xy=(0.0, 0.025))
    assert out.status == Status.SUCCESS, out.reason
    laterals = [e for e in out.events if e["event"] == "lateral re-centre"]
    assert laterals, out.events
    assert out.verdict["objects"][0]["max_moved_m"] < 0.01
    assert out.lifted_m > 0.025


def test_a_top_guessed_from_the_size_class_is_corrected_by_the_pad_rows(tmp_path: Path) -> None:
    """No top was felt (the height is the size class's 30 cm): the pads close on the bottle's
    top 2 cm only; the highest pressed row says where its top is, and the grip is made again
    at the grasp depth below it."""
    bottle = "{name: bottle, shape: cylinder, radius: 0.03, height: 0.25, mass: 0.1}"
    path = one_object_scenario(tmp_path, bottle, "bottle")

    def unknown_height(cell):
        bb = py_trees.blackboard.Client(name="test height")
        bb.register_key("/grasp/target", Access.WRITE)
        guess = bb.get("/grasp/target")
        bb.set("/grasp/target", replace(guess, height=0.30, height_known=False))
        return pick(True)(cell)

    out = run_skills(path, unknown_height)
    assert out.status == Status.SUCCESS, out.reason
    felt = [e for e in out.events if e["event"] == "top felt on the pads"]
    assert felt and felt[0]["top_z"] == pytest.approx(0.25, abs=0.01)
    assert not out.verdict["objects"][0]["toppled"]


def test_a_top_met_above_the_object_moves_the_estimate_for_the_retry(tmp_path: Path) -> None:
    """An estimate 6 cm off and 8 cm too short: lowering to the pre-grasp, a finger meets the
    can's top. The attempt fails, but the estimate moves under that finger at the height felt,
    and the retry grasps the can instead of landing on it again."""

    def with_retry(cell):
        bb = py_trees.blackboard.Client(name="test short")
        bb.register_key("/grasp/target", Access.WRITE)
        bb.set("/grasp/target", replace(bb.get("/grasp/target"), height=0.12))
        return py_trees.decorators.Retry("Retry", pick(True)(cell), 2)

    out = run_skills(one_object_scenario(tmp_path, CAN), with_retry, offset_xy=(0.06, 0.0), max_s=60.0)
    assert out.status == Status.SUCCESS, out.reason
    met = [e for e in out.events if e["event"] == "top met above the object"]
    assert len(met) == 1 and met[0]["height_m"] == pytest.approx(0.20, abs=0.01), out.events
    assert not out.verdict["objects"][0]["toppled"]
    assert out.lifted_m > 0.025


def test_a_landing_at_the_pads_edge_also_moves_the_tool_across(tmp_path: Path) -> None:
    """A light bottle 3 cm off, mostly across the closing direction: a fingertip lands on its
    rim at the pad's edge. Shifted along the closing axis alone, the fingers then closed on it
    at the pads' edge and had to be re-made across twice (5 s); the columns that felt the rim
    move the tool across with the shift, and the fingers close over its axis at once."""
    bottle = "{name: bottle, shape: cylinder, radius: 0.03, height: 0.25, mass: 0.1}"
    path = one_object_scenario(tmp_path, bottle, "bottle", at=(0.6115, 0.3394))
    out = run_skills(path, pick(True), offset_xy=(0.0158, 0.0266))
    assert out.status == Status.SUCCESS, out.reason
    landing = [e for e in out.events if e.get("why") == "a fingertip met the top"]
    assert landing and landing[0]["across_m"] > 0.005, out.events
    assert not any(e["event"] == "lateral re-centre" for e in out.events), out.events
    assert not out.verdict["objects"][0]["toppled"]


def test_a_retry_after_a_carry_that_lifted_and_failed_sets_the_object_down(tmp_path: Path) -> None:
    """The carry lifted the bottle 10 cm more and could not go on: the retry brings it back
    down onto the table before opening (opened up there, it fell and toppled)."""

    class LiftAndFail(RobotProcedure):
        def steps(self):
            model = collision_model(self.cell, [], 0.0)
            yield from self.move_line(model, np.array([0.0, 0.0, 0.10]), 0.2, None, None, "up")
            raise StepFailedError("the carry could not go on")

    bottle = "{name: bottle, shape: cylinder, radius: 0.03, height: 0.25, mass: 0.1}"

    def carry_fails_then_retry(cell):
        params = GraspParams(haptic_feedback=True)
        lift = LiftAndFail("Carry")
        lift.cell = cell
        first = py_trees.composites.Sequence(
            "First", memory=True, children=[grasp_sequence(cell, params, name="Grasp"), lift]
        )
        return py_trees.composites.Sequence(
            "Attempts",
            memory=True,
            children=[
                py_trees.decorators.FailureIsSuccess("Failed Carry", first),
                grasp_sequence(cell, params, name="Retry"),
            ],
        )

    out = run_skills(one_object_scenario(tmp_path, bottle, "bottle"), carry_fails_then_retry)
    assert out.status == Status.SUCCESS, out.reason
    assert any(e["event"] == "set down what the last grip held" for e in out.events)
    assert not out.verdict["objects"][0]["toppled"]
    assert out.lifted_m > 0.025


def test_the_fingers_stand_around_an_object_only_over_it_at_its_grasp_height_with_room() -> None:
    """Where a localization's last straddle leaves the open fingers, the grasp needs no approach."""
    params = GraspParams()
    box = ObjectEstimate("box", (0.7, 0.1), (0.10, 0.05), 0.0, 0.18)
    z = grasp_height(box, params, 0.0)

    def around(xy=(0.7, 0.1), dz=0.0, closing_deg=90.0, width=0.15, target=box) -> bool:
        tool = down_pose((xy[0], xy[1], z + dz), math.radians(closing_deg))
        return fingers_around(tool, width, target, params, 0.0)

    assert around()  # closing across the 5 cm side: 2.5 cm each way, well inside 7.5 cm
    assert around(closing_deg=0.0)  # along the 10 cm side: 5 cm each way, still inside
    assert not around(closing_deg=0.0, width=0.11)  # 5 cm + the room is more than 5.5 cm
    assert not around(xy=(0.72, 0.1))  # 2 cm off its centre
    assert not around(dz=0.03)  # above the grasp height
    tilted = down_pose((0.7, 0.1, z), 0.0) @ np.diag([1.0, -1.0, -1.0, 1.0])  # pointing up
    assert not fingers_around(tilted, 0.15, box, params, 0.0)


def test_fingers_around_an_object_keep_their_closing_direction_where_it_grasps() -> None:
    """A round footprint closes along the fingers' own direction, even with a direction of
    doubt; a box across the side nearest it if the gripper opens wide enough there."""
    can = ObjectEstimate("can", (0.7, 0.0), (0.07, 0.07), 0.0, 0.2, True, uncertain_yaw=1.0)
    assert closing_candidates(can, 0.3)[0][0] == pytest.approx(1.0)
    assert closing_candidates(can, 0.3, stay=True)[0][0] == pytest.approx(0.3)
    box = ObjectEstimate("box", (0.7, 0.0), (0.10, 0.05), 0.0, 0.2)
    assert closing_candidates(box, 0.0)[0] == (pytest.approx(math.pi / 2), 0.05)
    assert closing_candidates(box, 0.02, stay=True)[0] == (0.0, 0.10)
    wide = ObjectEstimate("wide", (0.7, 0.0), (0.14, 0.05), 0.0, 0.2)  # no room across 14 cm
    assert closing_candidates(wide, 0.02, stay=True)[0][1] == 0.05

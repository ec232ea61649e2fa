"""Place in bin: grasp a can, carry it to the known bin, release it and confirm the release by touch."""

from __future__ import annotations

import math
from pathlib import Path

import py_trees
import pybullet as pb
import pytest
from py_trees.common import Access, Status

from robots import model as rm
from skills.grasp import _GraspBehaviour, grasp_sequence
from skills.grasp_plan import GraspParams
from skills.place import PlaceParams, bin_slot, clear_of_walls, place_sequence
from skills.verify import VerifyGrasp
from skills.workcell import Workcell
from tasks.episode import workcell
from tests.skills.test_grasp import CAN, one_object_scenario, run_skills


def test_a_held_can_lands_in_the_bin_and_the_release_is_felt(tmp_path: Path) -> None:
    def make(cell):
        params = GraspParams(haptic_feedback=True)
        return py_trees.composites.Sequence(
            "Pick And Place",
            memory=True,
            children=[
                grasp_sequence(cell, params),
                VerifyGrasp(),
                place_sequence(cell, params, PlaceParams()),
            ],
        )

    out = run_skills(one_object_scenario(tmp_path, CAN), make)
    assert out.status == Status.SUCCESS, out.reason
    can = out.verdict["objects"][0]
    assert can["in_bin"] and not can["toppled"]
    assert [e["event"] for e in out.events][-1] == "released"


def test_bin_slots_are_a_grid_far_row_first_middle_first() -> None:
    cell = Workcell(
        (0.45, 0.0), (1.2, 0.9), 0.0, (-0.1, 0.8), (0.4, 0.3, 0.15), 0.01, (0.45, 1.0), (-0.45, 0.45)
    )
    slots = [bin_slot(cell, k, PlaceParams()) for k in range(7)]
    far, near = 0.865, 0.735  # 7.5 cm inside the inner walls (0.66 and 0.94); the base at the origin
    assert [round(y, 3) for _, y in slots[:6]] == [far] * 3 + [near] * 3
    middle_first = [-0.1, -0.1 - 0.115, -0.1 + 0.115]
    assert [round(x, 3) for x, _ in slots[:6]] == [round(x, 3) for x in middle_first * 2]
    assert len(set(slots[:6])) == 6 and slots[6] == slots[0]  # cycled only once all six are taken
    # One row: the bin's middle line, as the seed's three slots were.
    one_row = [bin_slot(cell, k, PlaceParams(rows=1)) for k in range(4)]
    assert [y for _, y in one_row] == [0.8] * 4 and one_row[3] == one_row[0]


def _stand_in_slots(episode, count: int) -> None:
    """Cans standing in the bin's first `count` slots, and the blackboard saying so."""
    cell = workcell(episode.scenario)
    client = episode.client
    for k in range(count):
        x, y = bin_slot(cell, k, PlaceParams())
        shape = client.createCollisionShape(pb.GEOM_CYLINDER, radius=0.035, height=0.2)
        z = cell.table_height + cell.bin_wall + 0.1
        client.createMultiBody(0.25, shape, basePosition=(x, y, z))
    _slots_taken(count)


def _slots_taken(count: int) -> None:
    """The blackboard says the bin's first `count` slots are taken: the next object goes to slot `count`."""
    bb = py_trees.blackboard.Client(name="bin so far")
    bb.register_key("/grasp/placed", Access.WRITE)
    bb.set("/grasp/placed", count)


def _placed_in_slot(tmp_path: Path, spec: str, slot: int):
    """Pick the object `spec` and place it in the bin's slot `slot` (the ones before it taken)."""
    return run_skills(
        one_object_scenario(tmp_path, spec), _pick_and_place, setup=lambda _: _slots_taken(slot), max_s=60.0
    )


def test_a_fourth_object_stands_beside_the_first_three_not_on_one(tmp_path: Path) -> None:
    """Four objects cleared from a table: the fourth went back to the middle slot, onto the
    first, and stood on it above the bin's rim (every explore_four table failed that way)."""

    def three_in_the_bin(episode) -> None:
        _stand_in_slots(episode, 3)

    out = run_skills(one_object_scenario(tmp_path, CAN), _pick_and_place, setup=three_in_the_bin, max_s=60.0)
    assert out.status == Status.SUCCESS, out.reason
    can = out.verdict["objects"][0]
    assert can["in_bin"] and not can["toppled"], can
    assert out.events[-1]["event"] == "released" and out.events[-1]["slot"] == 3
    # On the bin's floor, not on another object.
    assert can["position"][2] == pytest.approx(0.01 + 0.1, abs=0.01), can["position"]


def test_a_wide_object_is_let_go_clear_of_the_walls_by_a_side_slot(tmp_path: Path) -> None:
    """A 12 cm tub (the size class's widest) held 12 cm wide, for slot 1 (by the bin's end wall
    and its far wall): lowered there, a finger would meet a wall (as four_objects' blind seed
    306's can, gripped at 11.9 cm, did), so the slot moves in."""
    out = _placed_in_slot(tmp_path, "{name: tub, shape: cylinder, radius: 0.06, height: 0.15, mass: 0.3}", 1)
    assert out.status == Status.SUCCESS, out.reason
    assert out.verdict["objects"][0]["in_bin"]
    events = [e["event"] for e in out.events]
    assert "slot moved in from the bin's walls" in events and events[-1] == "released"


def test_a_short_object_is_let_go_with_the_gripper_body_clear_of_the_walls(tmp_path: Path) -> None:
    """A 10 cm carton is let go with the gripper's body below the rim: by slot 1 the body, with
    pad 10 round it, met the end wall (four_objects haptic seed 316: `pad_10 - bin_wall_x-`;
    seed 318's met the far wall by slot 0)."""
    carton = "{name: carton, shape: box, size: [0.08, 0.08, 0.10], mass: 0.25, yaw_deg: 0}"
    out = _placed_in_slot(tmp_path, carton, 1)
    assert out.status == Status.SUCCESS, out.reason
    assert out.verdict["objects"][0]["in_bin"]


def test_slots_move_in_only_as_far_as_open_fingers_need() -> None:
    cell = Workcell(
        (0.45, 0.0), (1.2, 0.9), 0.0, (-0.1, 0.8), (0.4, 0.3, 0.15), 0.01, (0.45, 1.0), (-0.45, 0.45)
    )
    side = bin_slot(cell, 2, PlaceParams())  # 11.5 cm from the middle along x, 4 + 7.5 cm from the walls
    assert clear_of_walls(cell, side, 0.0, 0.10) == side  # three_objects' widest grip, opened
    x, y = clear_of_walls(cell, side, 0.0, 0.15)  # closing along x: only x moves
    finger = 0.15 / 2 + rm.FINGER_THICKNESS
    assert y == side[1] and x + finger == pytest.approx(-0.1 + 0.19 - 0.005)
    x, y = clear_of_walls(cell, side, math.pi / 2, 0.15)  # along y: the far wall
    assert x == side[0] and y + finger == pytest.approx(0.8 + 0.14 - 0.005)
    # The body below the rim: 7.5 cm along the closing axis, 5.25 cm across it, pad 10 included.
    assert clear_of_walls(cell, side, 0.0, 0.07, body=False) == side
    x, y = clear_of_walls(cell, side, 0.0, 0.07, body=True)
    assert y == side[1] and x + 0.06 + rm.PAD_THICKNESS == pytest.approx(-0.1 + 0.19 - 0.005)


def _pick_and_place(cell):
    params = GraspParams(haptic_feedback=True)
    return py_trees.composites.Sequence(
        "Pick And Place",
        memory=True,
        children=[grasp_sequence(cell, params), VerifyGrasp(), place_sequence(cell, params, PlaceParams())],
    )


def test_a_carry_stopped_by_a_pad_blip_carries_on(tmp_path: Path) -> None:
    """One pad sample 8 Pa high halfway through the carry (noise, nothing pressing): the arm
    stops, finds the pad at rest and the object held, and carries on to the bin."""

    def blip_during_the_carry(episode) -> None:
        skin = episode.robot.skin
        real = skin._sample
        state = {"since": None, "done": False}

        def sample():
            reading = real()
            carry = next((b for b in episode.tree.root.iterate() if b.name == "Carry To Bin"), None)
            if state["done"] or carry is None or carry.status != Status.RUNNING:
                return reading
            state["since"] = state["since"] or episode.robot.time
            if episode.robot.time - state["since"] < 2.5:  # past the lift, in the guarded move
                return reading
            state["done"] = True
            bumped = reading.copy()
            bumped[3] += 8.0
            bumped.setflags(write=False)
            return bumped

        skin._sample = sample

    out = run_skills(one_object_scenario(tmp_path, CAN), _pick_and_place, setup=blip_during_the_carry)
    assert out.status == Status.SUCCESS, out.reason
    assert "carry resumed after a blip" in [e["event"] for e in out.events]
    assert out.verdict["objects"][0]["in_bin"]


def test_an_object_in_the_bin_is_no_obstacle_any_more(tmp_path: Path) -> None:
    seen: dict = {}

    class Obstacles(_GraspBehaviour):
        def steps(self):
            seen["before" if "before" not in seen else "after"] = [e.name for e in self.others()]
            return
            yield

    def make(cell):
        tree = _pick_and_place(cell)
        tree.children.insert(0, Obstacles("Before", cell, GraspParams()))
        tree.children[0].parent = tree
        tree.add_child(Obstacles("After", cell, GraspParams()))
        return tree

    out = run_skills(one_object_scenario(tmp_path, CAN), make)
    assert out.status == Status.SUCCESS, out.reason
    assert seen == {"before": ["can"], "after": []}


class _LetGo(_GraspBehaviour):
    """What a retry does first: let go of the last grip."""

    def __init__(self, name: str, cell: Workcell, params: GraspParams, state: dict) -> None:
        super().__init__(name, cell, params)
        self.state = state

    def steps(self):
        self.state["ran"] = self.name
        yield from self.let_go_of_last_grip()


def test_after_an_object_dropped_on_the_way_the_empty_fingers_are_not_set_down(tmp_path: Path) -> None:
    """Fragile seed 24: a box slipped out on the way and fell into the slot it was carried to,
    and the retry's first step lowered the bare fingers onto it at 484 N. Empty fingers are
    not lowered now."""
    state: dict = {}

    def drop_during_the_carry(episode) -> None:
        skin = episode.robot.skin
        real = skin._sample

        def sample():
            carry = next((b for b in episode.tree.root.iterate() if b.name == "Carry To Bin"), None)
            if "dropped" not in state and carry is not None and carry.status == Status.RUNNING:
                state.setdefault("since", episode.robot.time)
                if episode.robot.time - state["since"] > 2.5:  # lifted, on the way
                    can = episode.judge.world.objects[0]
                    x, y = bin_slot(workcell(episode.scenario), 0, PlaceParams())
                    episode.client.resetBasePositionAndOrientation(can.body, (x, y, 0.12), (0, 0, 0, 1))
                    state["dropped"] = episode.robot.time
            return real()

        skin._sample = sample

    def make(cell):
        tree = _pick_and_place(cell)
        after = _LetGo("Let Go", cell, GraspParams(), state)
        return py_trees.composites.Selector("Or Let Go", memory=True, children=[tree, after])

    out = run_skills(one_object_scenario(tmp_path, CAN), make, setup=drop_during_the_carry, max_s=60.0)
    assert "dropped" in state, state
    assert state.get("ran") == "Let Go"  # the retry's first step ran ...
    assert not any(e["event"].startswith("set down") for e in out.events)  # ... and lowered nothing
    assert out.verdict["objects"][0]["in_bin"]

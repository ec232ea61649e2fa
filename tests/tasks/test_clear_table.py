"""clear_table end to end: explore, grasp, verify, place; per-object report; the tree's shape."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from tasks.clear_table import Attempts, ForEachObject, evaluate
from tasks.episode import Episode, run_episode, workcell
from tasks.registry import get_task, task_names
from worlds.scenario import SCENARIO_DIR, load_scenario

ONE_CAN = """\
name: one_can
task: clear_table
seed: 5
world:
  region: {x: [0.65, 0.75], y: [-0.1, 0.1]}
  objects:
    - {name: can, shape: cylinder, radius: 0.035, height: 0.20, mass: 0.3}
budget: {robot_time_s: 300}
variants:
  haptic: {skills: {grasp: {haptic_feedback: true}}}
"""


def test_one_can_is_found_grasped_and_binned(tmp_path: Path) -> None:
    path = tmp_path / "one_can.yaml"
    path.write_text(ONE_CAN)
    record = run_episode(load_scenario(path, tasks=task_names()), variant="haptic")
    assert record["outcome"] == "success", (record["reason"], record.get("traceback"))
    assert record["objects"][0]["in_bin"] and not record["objects"][0]["toppled"]
    assert record["grasp_attempts"] >= 1 and record["grasps_held"] >= 1
    cleared = [r for r in record["object_results"] if r["cleared"]]
    assert len(cleared) == 1 and cleared[0]["attempts"] >= 1
    assert record["failures"] == []


def test_a_budget_spent_keeps_the_report_of_what_the_tree_did_until_then(tmp_path: Path) -> None:
    """The budget running out mid-task ends the episode as a failure that says so, and its
    record still has the task's report: the phases run, the contacts felt, the per-object
    results so far (the trial summary counts them)."""
    path = tmp_path / "one_can.yaml"
    path.write_text(ONE_CAN.replace("robot_time_s: 300", "robot_time_s: 40"))
    record = run_episode(load_scenario(path, tasks=task_names()), variant="haptic")
    assert record["outcome"] == "failure" and record["reason"].startswith("budget"), record["reason"]
    assert record["robot_time_s"] == pytest.approx(40.0, abs=0.05)
    assert "sweep" in record["phases_s"] and record["contacts"]
    assert record["object_results"] == [] and not record["objects"][0]["in_bin"]


def _report(objects_in_bin: list[bool], cleared: list[bool]) -> tuple[str, str, dict]:
    """clear_table's verdict on a judge's objects and the robot's own per-hypothesis results."""
    objects = [{"name": f"o{k}", "in_bin": b, "broken": False} for k, b in enumerate(objects_in_bin)]
    results = [
        {"hypothesis": f"h{k}", "cleared": c, "attempts": 1, "failures": [] if c else ["Descend To Grasp"]}
        for k, c in enumerate(cleared)
    ]
    return evaluate({"objects": objects}, {"object_results": results}, Status.SUCCESS)


def test_each_object_left_out_of_the_bin_is_explained_once() -> None:
    """The robot's own failures first; an object it let go of in the bin that the judge finds
    outside it (four objects, three slots: the fourth stood on the first) is said so, not
    reported as never found; only what is left was not found."""
    _, reason, extra = _report([True, True, True, False], [True, True, True, True])
    assert extra["failures"] == [{"hypothesis": None, "reason": "Place In Bin: released, but not in the bin"}]
    assert reason.startswith("Place In Bin: released, but not in the bin (o3 not in the bin)")
    _, _, extra = _report([True, False, False], [True, False])
    assert [f["reason"] for f in extra["failures"]] == ["Descend To Grasp", "Explore: object not found"]
    outcome, _, extra = _report([True, True], [True, True])
    assert outcome == "success" and extra["failures"] == []


def test_the_tree_reads_like_the_task() -> None:
    scenario = load_scenario(SCENARIO_DIR / "three_objects.yaml", tasks=task_names())
    root = get_task("clear_table").build(scenario, workcell(scenario))
    names = [b.name for b in root.iterate()]
    for node in ("Calibrate Skin", "For Each Object", "Attempts", "Plan Grasp", "Approach Pregrasp"):
        assert node in names
    for node in ("Descend To Grasp", "Object Held?", "Carry To Bin", "Released?", "Retreat"):
        assert node in names
    # iterate() lists children before parents. The exploration sweeps and clusters only; each
    # object is localized just before its grasp, and what the objects taken do not explain is
    # clustered again and cleared in turn.
    assert "Localize" not in names[: names.index("Explore")]
    first_look = names[: names.index("First Look")]
    order = ["Explore", "Localize Target", "Pick And Place", "For Each Object", "Cluster New Contacts"]
    assert [first_look.index(n) for n in order] == sorted(first_look.index(n) for n in order)
    assert first_look.index("For Each Object Again") > first_look.index("Cluster New Contacts")


def test_attempts_retry_and_keep_each_failing_node() -> None:
    py_trees.blackboard.Blackboard.clear()
    child = py_trees.composites.Sequence(
        "Try",
        memory=True,
        children=[
            py_trees.behaviours.StatusQueue(
                "Grip",
                queue=[Status.FAILURE, Status.FAILURE, Status.SUCCESS],
                eventually=Status.SUCCESS,
            )
        ],
    )
    retry = Attempts("Attempts", child, attempts=3)
    hypotheses = py_trees.blackboard.Client(name="setup")
    hypotheses.register_key("/t/hypotheses", py_trees.common.Access.WRITE)
    from skills.grasp_plan import ObjectEstimate

    hypotheses.set("/t/hypotheses", [ObjectEstimate("a", (0.7, 0), (0.07, 0.07), 0, 0.2)])
    each = ForEachObject("For Each Object", retry, retry, "/t/hypotheses", "/t/target", "/t/results", (0, 0))
    tree = py_trees.trees.BehaviourTree(each)
    statuses = []
    for _ in range(6):
        tree.tick()
        statuses.append(each.status)
        if each.status == Status.SUCCESS:
            break
    assert statuses[-1] == Status.SUCCESS
    results = py_trees.blackboard.Blackboard.get("/t/results")
    assert results[0]["cleared"] and results[0]["attempts"] == 3
    assert results[0]["failures"] == ["Grip", "Grip"]
    py_trees.blackboard.Blackboard.clear()


class _FakeLocalizeAndPick(py_trees.behaviour.Behaviour):
    """h0 is found (a 7 cm can where the sweep left it) and binned; h2 is not found."""

    def __init__(self) -> None:
        from skills.relocalize import FOUND_IT

        super().__init__(FOUND_IT)
        self.bb = self.attach_blackboard_client("fake")
        self.bb.register_key("/t/target", py_trees.common.Access.READ)
        self.bb.register_key("/t/hypotheses", py_trees.common.Access.WRITE)
        self.seen: list[str] = []

    def update(self) -> Status:
        from skills.relocalize import NOT_FOUND

        name = self.bb.get("/t/target").name
        self.seen.append(name)
        if name == "h2":
            self.feedback_message = NOT_FOUND
            return Status.FAILURE
        found = [
            h.with_(localized=True, size=(0.07, 0.07)) if h.name == name else h
            for h in self.bb.get("/t/hypotheses")
        ]
        self.bb.set("/t/hypotheses", found)
        return Status.SUCCESS


def test_the_clearing_passes_over_what_an_object_taken_explains_and_drops_what_was_not_found() -> None:
    """Pending hypotheses, nearest the base first: h1, the sweep's second of h0's can, lies
    within its outline once h0 is localized (and binned): passed over; h2's probes found
    nothing there: dropped, no failure; h0, held and binned, is sure now (it explains the
    contacts near it when they are clustered again), and the ground it stood on is free."""
    from skills.coverage import CoverageMap
    from skills.hypothesis import Hypothesis
    from skills.relocalize import FOUND_IT, NOT_FOUND
    from skills.sweep_plan import SweepParams

    py_trees.blackboard.Blackboard.clear()
    setup = py_trees.blackboard.Client(name="setup")
    setup.register_key("/t/hypotheses", py_trees.common.Access.WRITE)
    setup.register_key("/t/coverage", py_trees.common.Access.WRITE)
    coverage = CoverageMap(workcell(load_scenario(SCENARIO_DIR / "three_objects.yaml")), SweepParams())
    setup.set("/t/coverage", coverage)
    setup.set(
        "/t/hypotheses",
        [
            Hypothesis("h0", (0.70, 0.0), (0.06, 0.06), 0.0, confidence=0.5),
            Hypothesis("h1", (0.71, 0.01), (0.06, 0.06), 0.0, confidence=0.5),
            Hypothesis("h2", (0.90, 0.40), (0.06, 0.06), 0.0, confidence=0.5),
        ],
    )
    child = _FakeLocalizeAndPick()
    retry = Attempts("Attempts", child, attempts=3, final=(FOUND_IT,))
    each = ForEachObject(
        "For Each Object",
        retry,
        retry,
        "/t/hypotheses",
        "/t/target",
        "/t/results",
        (0.0, 0.0),
        pending=True,
        not_found=(f"{FOUND_IT}: {NOT_FOUND}",),
        coverage_key="/t/coverage",
    )
    assert _tick_until_done(each) == Status.SUCCESS
    assert child.seen == ["h0", "h2"]
    results = py_trees.blackboard.Blackboard.get("/t/results")
    assert [(r["hypothesis"], r["cleared"]) for r in results] == [("h0", True)]
    (h0,) = [h for h in py_trees.blackboard.Blackboard.get("/t/hypotheses") if h.name == "h0"]
    assert h0.explains and h0.confidence == 1.0
    where = np.hypot(coverage.x - 0.70, coverage.y - 0.0) < 0.03
    assert where.any() and coverage.covered[where].all() and coverage.free[where].all()
    assert not coverage.covered[np.hypot(coverage.x - 0.90, coverage.y - 0.40) < 0.05].any()  # h2: not found
    py_trees.blackboard.Blackboard.clear()


def _tick_until_done(root: py_trees.behaviour.Behaviour, limit: int = 20) -> Status:
    tree = py_trees.trees.BehaviourTree(root)
    for _ in range(limit):
        tree.tick()
        if root.status != Status.RUNNING:
            break
    return root.status


def test_a_retry_relocalizes_first_and_a_final_failure_ends_the_attempts() -> None:
    from tasks.clear_table import OnRetry

    py_trees.blackboard.Blackboard.clear()
    attempt = py_trees.composites.Sequence("Attempt", memory=True, children=[])
    retry = Attempts("Attempts", attempt, attempts=5, final=("Where It Stands",))
    looked = py_trees.behaviours.StatusQueue(
        "Where It Stands", queue=[Status.SUCCESS], eventually=Status.FAILURE
    )
    grip = py_trees.behaviours.StatusQueue("Grip", queue=[], eventually=Status.FAILURE)
    attempt.add_children([OnRetry("On Retry", looked, retry), grip])
    assert _tick_until_done(retry) == Status.FAILURE
    # Attempt 1 grips at once and fails; attempt 2 relocalizes (found) and fails to grip; attempt
    # 3's relocalizing finds nothing: no attempts 4 and 5.
    assert retry.tries == 3
    assert retry.reasons == ["Grip", "Grip", "Where It Stands"]
    py_trees.blackboard.Blackboard.clear()


def _final_look_after(tmp_path: Path, unexplored_m: float) -> tuple[Episode, dict]:
    """The final look alone (its sweep, then the clearing), after a first look whose map left
    only a disc around the can unexplored.

    The test reads the can's true place to make that map; the look itself never does.
    """
    from skills.calibrate import CalibrateSkin
    from skills.coverage import CoverageMap
    from skills.sweep_plan import SweepParams
    from tasks.clear_table import FINAL_KEYS, KEYS, look_subtree
    from tasks.params import skill_params
    from tests.explore_setup import Put, run_until_done, scenario, started, with_tree

    scn = scenario(
        tmp_path,
        ["{name: can, shape: cylinder, radius: 0.035, height: 0.2, mass: 0.3}"],
        task="clear_table",
        region=(0.55, 0.95, -0.2, 0.2),
    )
    episode = started(scn)
    cell = workcell(scn)
    can = np.array(episode.judge.world.objects[0].initial_position[:2])
    first = CoverageMap(cell, skill_params(scn, "sweep", SweepParams))
    first.covered[:] = np.hypot(first.x - can[0], first.y - can[1]) > unexplored_m
    look = look_subtree(scn, cell, "final")
    root = py_trees.composites.Sequence(
        "Test", memory=True, children=[Put(KEYS["coverage_key"], first), CalibrateSkin(), look]
    )
    assert run_until_done(with_tree(episode, root), 300.0) == Status.SUCCESS
    storage = py_trees.blackboard.Blackboard.storage
    return episode, {
        "hypotheses": storage.get(FINAL_KEYS["hypotheses_key"]) or [],
        "phases": storage.get("/clear_table/final_phases") or {},
        "can": can,
    }


def test_the_final_look_finds_what_the_first_left_unexplored(tmp_path: Path) -> None:
    episode, found = _final_look_after(tmp_path, unexplored_m=0.12)
    try:
        assert len(found["hypotheses"]) == 1
        assert np.hypot(*(np.array(found["hypotheses"][0].position) - found["can"])) < 0.01
        (report,) = episode.judge.evaluate()["objects"]
        assert report["in_bin"], report  # and it clears what it found
    finally:
        episode.client.disconnect()


def test_the_final_look_does_not_sweep_again_what_the_first_covered(tmp_path: Path) -> None:
    _, found = _final_look_after(tmp_path, unexplored_m=0.0)
    assert found["hypotheses"] == []
    assert found["phases"]["sweep"] < 1.0, found["phases"]


def test_a_last_look_follows_only_a_final_look_that_cleared_something() -> None:
    """What the final look took away may have hidden another object (seed 20: a can behind the
    box that the final look found); a final look that found nothing is not repeated."""
    from tasks.clear_table import FINAL_KEYS, ClearedAny

    scenario = load_scenario(SCENARIO_DIR / "three_objects.yaml", tasks=task_names())
    names = [b.name for b in get_task("clear_table").build(scenario, workcell(scenario)).iterate()]
    assert names.index("Look Again") < names.index("Cleared Any?") < names.index("Last Look")
    storage = py_trees.blackboard.Blackboard.storage
    for results, status in (
        (None, Status.FAILURE),
        ([{"cleared": False}], Status.FAILURE),
        ([{"cleared": False}, {"cleared": True}], Status.SUCCESS),
    ):
        py_trees.blackboard.Blackboard.clear()
        if results is not None:
            storage[FINAL_KEYS["results_key"]] = results
        check = ClearedAny("Cleared Any?", FINAL_KEYS["results_key"])
        check.tick_once()
        assert check.status == status


@pytest.mark.parametrize(
    "shape",
    [
        "{name: can, shape: cylinder, radius: 0.035, height: 0.20, mass: 0.3}",
        # Its faces 25 deg off every direction the probes take: the fingers turn to them.
        "{name: box, shape: box, size: [0.06, 0.06, 0.18], mass: 0.25, yaw_deg: 25}",
    ],
    ids=["can", "box"],
)
def test_each_object_is_localized_then_grasped_from_where_its_probes_left_the_fingers(
    tmp_path: Path, shape: str
) -> None:
    """From the hypothesis a sweep leaves, the clearing localizes the object and grasps it from
    its last straddle (closing along the fingers' direction, not approached from above again),
    then bins it, standing until lifted; the refined hypothesis replaces the sweep's."""
    from skills.calibrate import CalibrateSkin
    from tasks.clear_table import KEYS, clearing
    from tests.explore_setup import Put, as_a_sweep_leaves_it, run_until_done, scenario, started, with_tree

    scn = scenario(tmp_path, [shape], task="clear_table", region=(0.69, 0.71, -0.01, 0.01), budget=200)
    episode = started(scn)
    try:
        centre, h = as_a_sweep_leaves_it(episode.judge.world.objects[0])
        cell = workcell(scn)
        root = py_trees.composites.Sequence(
            "Probe And Pick",
            memory=True,
            children=[CalibrateSkin(), Put(KEYS["hypotheses_key"], [h]), clearing(scn, cell)],
        )
        with_tree(episode, root)
        assert run_until_done(episode, 200) == Status.SUCCESS
        storage = py_trees.blackboard.Blackboard.storage
        events = [e["event"] for e in storage[KEYS["log_key"]].events]
        assert events[0] == "grasp from around the object (its probes left the fingers there)", events
        assert events.count("grasp attempt") == 1, events
        (found,) = storage[KEYS["hypotheses_key"]]
        assert found.localized and math.dist(found.position, centre) < 0.005, found
        (report,) = episode.judge.evaluate()["objects"]
        assert report["in_bin"] and not report["toppled"], report
    finally:
        episode.client.disconnect()
        py_trees.blackboard.Blackboard.clear()

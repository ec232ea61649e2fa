"""clear_table end to end: explore, grasp, verify, place; per-object report; the tree's shape."""

from __future__ import annotations

from pathlib import Path

import py_trees
from py_trees.common import Status

from tasks.clear_table import Attempts, ForEachObject
from tasks.episode import run_episode, workcell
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


def test_the_tree_reads_like_the_task() -> None:
    scenario = load_scenario(SCENARIO_DIR / "three_objects.yaml", tasks=task_names())
    root = get_task("clear_table").build(scenario, workcell(scenario))
    names = [b.name for b in root.iterate()]
    for node in ("Calibrate Skin", "For Each Object", "Attempts", "Plan Grasp", "Approach Pregrasp"):
        assert node in names
    for node in ("Descend To Grasp", "Object Held?", "Carry To Bin", "Released?", "Retreat"):
        assert node in names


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

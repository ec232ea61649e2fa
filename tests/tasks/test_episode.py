"""Episodes: deterministic, and a crash, a NaN or the budget ends the episode, never the caller."""

import textwrap

import py_trees
import pytest
from py_trees.common import Status

from robots.robot import PhysicsError
from tasks import episode as episode_module
from tasks import registry
from tasks.episode import run_episode
from tasks.time_ledger import TimeLedger
from worlds.scenario import load_scenario

SMALL = """
name: small
task: {task}
seed: 3
world:
  region: {{x: [0.6, 0.8], y: [-0.1, 0.1]}}
  objects:
    - {{name: can, shape: cylinder, radius: 0.035, height: 0.2, mass: 0.3}}
budget: {{robot_time_s: {budget}}}
"""


def _scenario(tmp_path, task="skin_check", budget=300):
    path = tmp_path / "small.yaml"
    path.write_text(textwrap.dedent(SMALL.format(task=task, budget=budget)))
    return load_scenario(path)


def _strip_wall(record: dict) -> dict:
    return {k: v for k, v in record.items() if k != "wall_time_s"}


def _run_tree(tmp_path, build) -> dict:
    """The record of an episode of the small scenario whose task is the tree `build` makes."""
    registry.TASKS["steps"] = registry.Task(
        "steps", "a test's tree", build, lambda *a: ("success", "", {}), "/s"
    )
    try:
        return run_episode(_scenario(tmp_path, task="steps"))
    finally:
        del registry.TASKS["steps"]


def test_same_seed_same_record_bit_for_bit(tmp_path):
    scenario = _scenario(tmp_path)
    first, second = run_episode(scenario), run_episode(scenario)
    assert first["outcome"] == "success", first["reason"]
    assert first["n_contacts"] > 0 and first["touched"] == ["can"]
    assert _strip_wall(first) == _strip_wall(second)
    other = run_episode(scenario, seed=4)
    assert other["objects"][0]["initial_position"] != first["objects"][0]["initial_position"]


def test_started_sees_the_built_episode_before_its_first_tick(tmp_path):
    """The benchmarks' look inside: called once, with the world and tree built and nothing run;
    looking changes nothing (the skin check's record is the same without it)."""
    scenario = _scenario(tmp_path, budget=2)
    seen = []
    looked = run_episode(scenario, started=lambda e: seen.append((e.robot.time, e.tree.count, e.seed)))
    assert seen == [(0.0, 0, 3)]
    assert _strip_wall(looked) == _strip_wall(run_episode(scenario))


def test_budget_spent_is_a_recorded_failure(tmp_path):
    record = run_episode(_scenario(tmp_path, budget=2))
    assert record["outcome"] == "failure" and record["reason"].startswith("budget")
    assert record["robot_time_s"] == pytest.approx(2.0, abs=0.05)


class _Explode(py_trees.behaviour.Behaviour):
    def __init__(self, error: Exception) -> None:
        super().__init__("Explode")
        self.error = error

    def update(self) -> Status:
        raise self.error


@pytest.mark.parametrize(
    ("error", "reason"),
    [
        (PhysicsError("arm state is not finite"), "PhysicsError: arm state"),
        (ValueError("bug"), "ValueError: bug"),
    ],
)
def test_a_crash_or_nan_ends_the_episode_with_its_reason(tmp_path, error, reason):
    record = _run_tree(tmp_path, lambda scenario, workcell: _Explode(error))
    assert record["outcome"] == "error" and record["reason"].startswith(reason)
    assert record["objects"][0]["name"] == "can"  # the judge still reported


def test_tick_tree_ticks_and_visits_like_py_trees() -> None:
    from tasks.episode import tick_tree

    class Seen(py_trees.visitors.VisitorBase):
        def __init__(self, full: bool) -> None:
            super().__init__(full=full)
            self.names: list[str] = []

        def run(self, behaviour) -> None:
            self.names.append(f"{behaviour.name}:{behaviour.status.value}")

    def tree() -> tuple[py_trees.trees.BehaviourTree, Seen, Seen]:
        queue = [py_trees.common.Status.RUNNING, py_trees.common.Status.SUCCESS]
        root = py_trees.composites.Sequence(
            "Root",
            memory=True,
            children=[
                py_trees.behaviours.StatusQueue("A", queue=list(queue), eventually=None),
                py_trees.behaviours.StatusQueue("B", queue=list(queue), eventually=None),
            ],
        )
        t = py_trees.trees.BehaviourTree(root)
        partial, full = Seen(full=False), Seen(full=True)
        t.visitors += [partial, full]
        return t, partial, full

    ours, theirs = tree(), tree()
    for _ in range(5):
        tick_tree(ours[0])
        theirs[0].tick()
        assert ours[0].root.status == theirs[0].root.status
    assert ours[1].names == theirs[1].names and ours[2].names == theirs[2].names
    assert ours[0].count == theirs[0].count == 5


def test_the_report_lists_the_contacts_of_every_look_in_the_order_felt() -> None:
    from dataclasses import dataclass

    from tasks.episode import felt_contacts

    @dataclass
    class Felt:
        time_s: float

        def as_dict(self) -> dict:
            return {"time_s": self.time_s}

    results = {"contacts": [Felt(1.0), Felt(5.0)], "final_contacts": [Felt(3.0)], "probe_touches": [7]}
    assert [c["time_s"] for c in felt_contacts(results)] == [1.0, 3.0, 5.0]


class _Ticks(py_trees.behaviour.Behaviour):
    """RUNNING for `ticks` ticks; `knock` True tips the can over on the third (a test's hand)."""

    def __init__(self, name: str, ticks: int, knock: bool = False) -> None:
        super().__init__(name)
        self.ticks, self.knock, self.count = ticks, knock, 0

    def setup(self, **kwargs) -> None:
        self.robot = kwargs["robot"]

    def initialise(self) -> None:
        self.count = 0

    def update(self) -> Status:
        self.count += 1
        if self.knock and self.count == 3:
            c = self.robot._c
            can = next(
                b for b in range(c.getNumBodies()) if b != self.robot.id and c.getDynamicsInfo(b, -1)[0] > 0
            )
            xyz, _ = c.getBasePositionAndOrientation(can)
            c.resetBasePositionAndOrientation(
                can, (xyz[0], xyz[1], 0.04), c.getQuaternionFromEuler((1.57, 0, 0))
            )
        return Status.RUNNING if self.count < self.ticks else Status.SUCCESS


def test_the_record_says_what_the_robot_was_doing_when_an_object_fell(tmp_path):
    def build(scenario, workcell):
        return py_trees.composites.Sequence(
            "Steps",
            memory=True,
            children=[
                _Ticks("Wait Before", 20),
                _Ticks("Knock Over", 20, knock=True),
                _Ticks("Wait After", 20),
            ],
        )

    record = _run_tree(tmp_path, build)
    (can,) = record["objects"]
    assert can["toppled"] and can["toppled_during"] == "Knock Over"
    assert 20 / 60 < can["toppled_at_s"] < 40 / 60
    assert can["broken_at_s"] is None and "broken_during" not in can


class _Moves(_Ticks):
    """A stepping skill's stand-in: "out" for its first ten ticks, then "back"."""

    def update(self) -> Status:
        self.motion_kind = "out" if self.count < 10 else "back"
        return super().update()


def test_the_record_charges_robot_time_to_the_leaf_and_the_motion_that_spent_it(tmp_path):
    def build(scenario, workcell):
        return py_trees.composites.Sequence(
            "Steps", memory=True, children=[_Ticks("Wait", 10), _Moves("Move", 20)]
        )

    record = _run_tree(tmp_path, build)
    # Wait runs ticks 1-10, Move ticks 10-29 (it starts on the tick Wait ends); each control
    # period goes to the leaf running after its tick: Wait 9, Move 19 (10 out, 9 back), the
    # last period (the tree done) to none.
    period = 1 / 60
    assert record["robot_time_s"] == pytest.approx(29 * period, abs=1e-3)
    assert record["robot_time_by_node_s"] == pytest.approx(
        {"Wait": 9 * period, "Move": 19 * period}, abs=0.01
    )
    assert record["robot_time_by_motion_s"] == pytest.approx(
        {"Move: out": 10 * period, "Move: back": 9 * period}, abs=0.01
    )


def test_the_time_ledger_only_reads_the_tree(tmp_path, monkeypatch):
    scenario = _scenario(tmp_path)
    counted = run_episode(scenario)

    class _Blind(TimeLedger):  # visits nothing: an episode as it would be without a ledger
        def run(self, behaviour) -> None:
            pass

        def finalise(self) -> None:
            pass

    monkeypatch.setattr(episode_module, "TimeLedger", _Blind)
    uncounted = run_episode(scenario)
    assert uncounted["robot_time_by_node_s"] == {} and counted["robot_time_by_node_s"]
    spent = ("wall_time_s", "robot_time_by_node_s", "robot_time_by_motion_s")
    assert {k: v for k, v in counted.items() if k not in spent} == {
        k: v for k, v in uncounted.items() if k not in spent
    }

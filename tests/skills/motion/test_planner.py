"""Joint-space planning: dense validity, reasons, determinism, the straight-line shortcut."""

from __future__ import annotations

import itertools
import time

import numpy as np
import pytest

from robots.kinematics import ik, tool_pose
from robots.model import HOME
from skills.motion.collision import CollisionModel
from skills.motion.obstacles import BoxObstacle, default_workcell
from skills.motion.planner import PLANNERS, plan, plan_to_pose

WALL = BoxObstacle("wall", (0.7, 0.0, 0.2), (0.3, 0.05, 0.4))


def _down(x: float, y: float, z: float) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = np.diag([1.0, -1.0, -1.0])
    pose[:3, 3] = (x, y, z)
    return pose


def _config(model: CollisionModel, x: float, y: float, z: float, near: np.ndarray) -> np.ndarray | None:
    for q in ik(_down(x, y, z), near):
        if model.is_valid(q):
            return q
    return None


def _tool_dense(path: np.ndarray, step_m: float = 0.002) -> np.ndarray:
    """Independent re-sampling: consecutive samples at most step_m of tool travel apart."""
    rows = [path[0]]
    for a, b in itertools.pairwise(path):
        fine = a + np.linspace(0.0, 1.0, 120)[:, None] * (b - a)
        tips = np.array([tool_pose(q)[:3, 3] for q in fine])
        travel = float(np.max(np.linalg.norm(np.diff(tips, axis=0), axis=1))) * (len(fine) - 1)
        n = max(1, int(np.ceil(travel / step_m)))
        rows += list(a + np.linspace(0.0, 1.0, n + 1)[1:, None] * (b - a))
    return np.array(rows)


def _problems(model: CollisionModel, count: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    problems = []
    while len(problems) < count:
        side = 1 if len(problems) % 2 else -1
        a = _config(
            model,
            rng.uniform(0.55, 0.85),
            side * rng.uniform(0.15, 0.4),
            rng.uniform(0.05, 0.3),
            np.array(HOME),
        )
        if a is None:
            continue
        b = _config(model, rng.uniform(0.55, 0.85), -side * rng.uniform(0.15, 0.4), rng.uniform(0.05, 0.3), a)
        if b is not None:
            problems.append((a, b))
    return problems


@pytest.fixture(scope="module")
def walled() -> CollisionModel:
    return CollisionModel([*default_workcell(), WALL])


def test_planned_paths_are_free_when_rechecked_at_2mm(walled: CollisionModel) -> None:
    solved = 0
    for k, (a, b) in enumerate(_problems(walled, 20, seed=1)):
        result = plan(walled, a, b, seed=k)
        assert result.ok, result.reason
        solved += 1
        assert np.array_equal(result.path[0], a) and np.array_equal(result.path[-1], b)
        assert walled.first_invalid(_tool_dense(result.path)) is None
        assert result.checks > 0 and result.plan_time_s > 0
    assert solved == 20


def test_straight_segment_skips_ompl() -> None:
    model = CollisionModel(default_workcell())
    a = _config(model, 0.6, -0.2, 0.3, np.array(HOME))
    b = _config(model, 0.7, 0.2, 0.25, a)
    result = plan(model, a, b, seed=0)
    assert result.ok and result.straight and len(result.path) == 2


def test_deterministic_with_a_seed(walled: CollisionModel) -> None:
    a, b = _problems(walled, 1, seed=5)[0]
    first, second = plan(walled, a, b, seed=3), plan(walled, a, b, seed=3)
    assert first.ok and not first.straight
    assert np.array_equal(first.path, second.path)


def test_seed_zero_repeats_whatever_was_planned_before(walled: CollisionModel) -> None:
    """Every skill plans with seed 0: that plan must not depend on the plans made before it."""
    a, b = _problems(walled, 1, seed=5)[0]
    first = plan(walled, a, b, seed=0)
    for c, d in _problems(walled, 3, seed=9):
        plan(walled, c, d)  # unseeded plans move OMPL's random state on
    second = plan(walled, a, b, seed=0)
    assert first.ok and np.array_equal(first.path, second.path)


def test_a_seeded_plan_is_the_same_on_a_slow_machine(walled: CollisionModel, monkeypatch) -> None:
    """Budgets of work, not time: a clock running 20x fast (a loaded machine) changes nothing."""
    import skills.motion.planner as planner

    a, b = _problems(walled, 1, seed=5)[0]
    calm = plan(walled, a, b, seed=3)
    real = time.perf_counter
    start = real()
    monkeypatch.setattr(planner.time, "perf_counter", lambda: start + 20 * (real() - start))
    loaded = plan(walled, a, b, seed=3)
    assert calm.ok and not calm.straight and loaded.ok
    assert np.array_equal(calm.path, loaded.path)


def test_start_in_collision_names_the_pair(walled: CollisionModel) -> None:
    q = np.array(HOME)
    q[1] = -0.2  # forearm through the table
    result = plan(walled, q, HOME)
    assert not result.ok and result.path is None
    assert result.reason == "start in collision: forearm_link - table"


def test_goal_in_collision_and_outside_limits(walled: CollisionModel) -> None:
    q = np.array(HOME)
    q[1] = -0.2
    assert plan(walled, HOME, q).reason == "goal in collision: forearm_link - table"
    far = np.array(HOME)
    far[2] = 4.0
    assert plan(walled, HOME, far).reason.startswith("goal unreachable: joint 3 at 4.000 rad outside")


def test_no_path_within_the_budget(walled: CollisionModel) -> None:
    a, b = _problems(walled, 1, seed=5)[0]
    result = plan(walled, a, b, time_budget_s=1e-4, seed=0)
    assert not result.ok and result.reason == "no collision-free path within 0.0001 s"


def test_unknown_planner_lists_the_valid_ones(walled: CollisionModel) -> None:
    with pytest.raises(ValueError, match="RRTConnect"):
        plan(walled, HOME, HOME, planner="Dijkstra")
    assert "RRTConnect" in PLANNERS and "BITstar" in PLANNERS


def test_plan_to_pose(walled: CollisionModel) -> None:
    a = _config(walled, 0.7, -0.3, 0.15, np.array(HOME))
    result = plan_to_pose(walled, a, _down(0.7, 0.3, 0.15), seed=1)
    assert result.ok
    assert np.allclose(tool_pose(result.path[-1])[:3, 3], (0.7, 0.3, 0.15), atol=1e-6)
    assert plan_to_pose(walled, a, _down(3.0, 0.0, 0.2)).reason.startswith("goal unreachable")
    inside = plan_to_pose(walled, a, _down(0.7, 0.0, 0.2))  # the tool inside the wall
    assert inside.reason.startswith("goal in collision: every IK branch")

"""Joint-space planning: straight line if free, else OMPL 2.0.1, then shortcutting and a dense re-check.

`plan` returns a `PlanResult` that always says why when it fails: the start or the goal
in collision (naming the pair), a goal outside the joint limits, or no collision-free
path within the time budget. Every returned path has passed a dense re-check in which
no point of the robot moves more than ``dense_step_m`` (1 cm) between checked
configurations (bounded through `CollisionModel.lever_arms`).

Order of work: (1) the straight joint-space segment, checked densely: if free it is
returned without calling OMPL (most moves in an uncluttered workcell); (2) OMPL with a
motion-check resolution of about 0.0077 rad; (3) shortcutting in numpy with batched
dense checks (greedy vertex reduction, then seeded random shortcuts between points on
the path, within ``simplify_budget_s``): OMPL's ``simplifySolution`` took 0.39 s for
the same job (STACK_NOTES); (4) the dense re-check of the final path; a failure there
(an OMPL edge clipping an obstacle between its 0.0077 rad samples) re-plans with the
next seed while the budget lasts.

Determinism: with a seed, OMPL's global RNG is re-seeded before each plan (OMPL 2.0.1
logs "Random number generation already started" but does re-seed: checked, also across
processes) and shortcutting uses a numpy generator from the same seed, with a fixed
number of attempts. Seeded, every budget is one of work, not time: OMPL stops after
``time_budget_s`` x 20,000 validity checks (the nominal rate), shortcutting after its
attempts, re-planning after 3 attempts; the wall time is only a safety net five times
the budget. So a plan repeats exactly on a loaded machine too (trial workers, CI).
"""

from __future__ import annotations

import functools
import itertools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from robots.kinematics import ik
from robots.model import LOWER_LIMIT, TOOL_OFFSET, UPPER_LIMIT
from skills.motion.collision import MAX_GRIPPER_WIDTH, CollisionModel

DENSE_STEP_M = 0.01
MOTION_RESOLUTION_RAD = 0.0077
SHORTCUT_ATTEMPTS = 8
NOMINAL_CHECKS_PER_S = 20000  # validity checks a second on this machine kind (fcl, ~42 us each)
WALL_SAFETY = 5.0  # a seeded plan may take this many times its budget on a loaded machine
SEEDED_ATTEMPTS = 3  # re-plans after a failed dense re-check, seeded
RRT_RANGE_RAD = 1.5
PLANNERS = (
    "RRTConnect",
    "RRT",
    "BITstar",
    "ABITstar",
    "AORRTC",
    "RRTstar",
    "PRM",
    "PRMstar",
    "LazyPRM",
    "KPIECE1",
)

ou.setLogLevel(ou.LOG_WARN)


@dataclass(frozen=True)
class PlanResult:
    """The outcome of a planning request.

    Attributes:
        ok: a collision-free path was found and passed the dense re-check.
        path: (n, 6) joint waypoints from start to goal, or None.
        reason: why not, when not ok.
        plan_time_s: wall time of the whole request.
        checks: collision checks (configurations) it cost.
        straight: the straight joint-space segment was free (OMPL was not called).
    """

    ok: bool
    path: np.ndarray | None
    reason: str | None
    plan_time_s: float
    checks: int
    straight: bool = False


def _as_q(name: str, q: Sequence[float]) -> np.ndarray:
    arr = np.asarray(q, dtype=float)
    if arr.shape != (6,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be 6 finite joint values, got {q!r}")
    return arr


def _outside_limits(q: np.ndarray) -> str | None:
    for j, (v, lo, hi) in enumerate(zip(q, LOWER_LIMIT, UPPER_LIMIT, strict=True)):
        if not lo <= v <= hi:
            return f"joint {j + 1} at {v:.3f} rad outside [{lo:.3f}, {hi:.3f}]"
    return None


def densify(model: CollisionModel, path: np.ndarray, step_m: float = DENSE_STEP_M) -> np.ndarray:
    """The path interpolated so that no robot point moves more than step_m between rows."""
    path = np.asarray(path, float)
    rows = [path[:1]]
    arms = model.lever_arms
    for a, b in itertools.pairwise(path):
        n = max(1, math.ceil(float(np.abs(b - a) @ arms) / step_m))
        t = np.arange(1, n + 1)[:, None] / n
        rows.append(a + t * (b - a))
    return np.concatenate(rows)


def first_dense_collision(
    model: CollisionModel,
    path: np.ndarray,
    step_m: float = DENSE_STEP_M,
    gripper_width: float = MAX_GRIPPER_WIDTH,
) -> tuple[float, str] | None:
    """Where a path first collides when checked densely: (fraction of its samples, pair), or None."""
    dense = densify(model, path, step_m)
    hit = model.first_invalid(dense, gripper_width)
    if hit is None:
        return None
    return hit[0] / max(1, len(dense) - 1), hit[1]


@functools.lru_cache(maxsize=4096)
def _coarse_to_fine(n: int) -> np.ndarray:
    """(n - 1, 1) fractions k / n, k = 1 .. n - 1, in bit-reversed order: a blocked segment
    shows up after few samples."""
    bits = max(1, (n - 1).bit_length())
    keys = np.array([int(f"{k:0{bits}b}"[::-1], 2) for k in range(1, n)])
    order = np.arange(1, n)[np.argsort(keys, kind="stable")]
    fractions = (order / n)[:, None]
    fractions.setflags(write=False)
    return fractions


def _segment_free(model: CollisionModel, a: np.ndarray, b: np.ndarray, width: float) -> bool:
    """Is the straight joint segment a-b free, checked densely? (Its ends are known to be.)"""
    n = max(1, math.ceil(float(np.abs(b - a) @ model.lever_arms) / DENSE_STEP_M))
    if n == 1:
        return True
    return model.first_invalid(a + _coarse_to_fine(n) * (b - a), width) is None


def shortcut(
    model: CollisionModel,
    path: np.ndarray,
    budget_s: float | None = 0.05,
    rng: np.random.Generator | None = None,
    attempts: int = SHORTCUT_ATTEMPTS,
    gripper_width: float = MAX_GRIPPER_WIDTH,
) -> np.ndarray:
    """Shorten a valid path: greedy vertex reduction, then random shortcuts between path points.

    Every new segment is checked densely, so a valid path stays valid. `budget_s` None:
    no time limit (the work is bounded by the path and `attempts`: repeatable).
    """
    rng = rng if rng is not None else np.random.default_rng(0)
    deadline = time.perf_counter() + budget_s if budget_s is not None else math.inf
    path = [np.asarray(q, float) for q in path]
    # greedy: from each kept vertex, jump to the farthest vertex it sees straight
    reduced, i = [path[0]], 0
    while i < len(path) - 1:
        j = len(path) - 1
        while j > i + 1 and not (
            time.perf_counter() < deadline and _segment_free(model, path[i], path[j], gripper_width)
        ):
            j -= 1
        reduced.append(path[j])
        i = j
    path = reduced
    for _ in range(attempts):
        if len(path) < 3 or time.perf_counter() > deadline:
            break
        lengths = np.array([np.linalg.norm(b - a) for a, b in itertools.pairwise(path)])
        cumulative = np.concatenate(([0.0], np.cumsum(lengths)))
        s0, s1 = np.sort(rng.uniform(0.0, cumulative[-1], 2))
        k0 = int(np.searchsorted(cumulative, s0, side="right") - 1)
        k1 = int(np.searchsorted(cumulative, s1, side="right") - 1)
        if k1 <= k0:
            continue  # both points on one segment: nothing to gain
        k1 = min(k1, len(path) - 2)
        p0 = path[k0] + (s0 - cumulative[k0]) / lengths[k0] * (path[k0 + 1] - path[k0])
        p1 = path[k1] + (s1 - cumulative[k1]) / lengths[k1] * (path[k1 + 1] - path[k1])
        if _segment_free(model, p0, p1, gripper_width):
            path = [*path[: k0 + 1], p0, p1, *path[k1 + 1 :]]
    # drop near-duplicate vertices the cuts may leave
    out = [path[0]]
    for q in path[1:]:
        if np.max(np.abs(q - out[-1])) > 1e-9:
            out.append(q)
    if len(out) == 1:
        out.append(path[-1])
    return np.array(out)


class _DenseMotionValidator(ob.MotionValidator):
    """OMPL motion checks by the same dense rule as the final re-check, batched.

    OMPL's discrete validator calls the Python validity function once per state at a
    fixed joint-space resolution; this one spaces the states by the robot's lever arms
    (no point moves more than ``DENSE_STEP_M``), checks them coarse to fine in one
    batched call, and so accepts only edges that pass the final re-check too.
    """

    def __init__(self, si: ob.SpaceInformation, model: CollisionModel, width: float) -> None:
        super().__init__(si)
        self._model = model
        self._width = width

    def checkMotion(self, s1: ob.State, s2: ob.State, *last_valid: object) -> bool:  # noqa: N802 (OMPL's name)
        if last_valid:
            raise NotImplementedError("this motion validator does not report the last valid state")
        a, b = np.array(s1[0:6]), np.array(s2[0:6])
        return self._model.is_valid(b, self._width) and _segment_free(self._model, a, b, self._width)


def _make_planner(name: str, si: ob.SpaceInformation) -> ob.Planner:
    planner = getattr(og, name)(si)
    if name in ("RRTConnect", "RRT") and hasattr(planner, "setRange"):
        # measured on a wall problem: 83 ms median with the default range (0.2 of the
        # 29 rad extent), 50 ms at 3 rad, 30 ms at 1.5 rad, 36 ms at 0.75 rad
        planner.setRange(RRT_RANGE_RAD)
    return planner


def _seed_ompl(seed: int) -> None:
    """Re-seed OMPL's global RNG. Its seeds must be positive: `setSeed(0)` is ignored (it
    logs "seed cannot be 0"), and a plan seeded 0 ran on whatever state earlier plans left."""
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)  # it complains that sampling already started, then re-seeds anyway
    ou.RNG.setSeed(seed + 1)
    ou.setLogLevel(level)


def _ompl_path(
    model: CollisionModel,
    start: np.ndarray,
    goal: np.ndarray,
    planner: str,
    budget_s: float,
    width: float,
    dense_motions: bool = True,
    max_checks: int | None = None,
) -> np.ndarray | None:
    space = ob.RealVectorStateSpace(6)
    bounds = ob.RealVectorBounds(6)
    for j in range(6):
        bounds.setLow(j, LOWER_LIMIT[j])
        bounds.setHigh(j, UPPER_LIMIT[j])
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)
    is_valid = model.is_valid
    checks = [0]

    def valid(state: ob.State) -> bool:
        checks[0] += 1
        return bool(is_valid(state[0:6], width))  # slice: list(state) never ends; bool: not numpy.bool_

    setup.setStateValidityChecker(valid)
    si = setup.getSpaceInformation()
    si.setStateValidityCheckingResolution(MOTION_RESOLUTION_RAD / space.getMaximumExtent())
    if dense_motions:
        validator = _DenseMotionValidator(si, model, width)
        si.setMotionValidator(validator)
    s, g = si.allocState(), si.allocState()
    s[0:6] = start.tolist()
    g[0:6] = goal.tolist()
    setup.setStartAndGoalStates(s, g)
    # Optimising planners (BIT*, RRT*, ...) would spend the whole budget improving the
    # path; any path satisfies this objective, so they stop at the first solution and
    # shortcutting does the improving, as for the others.
    objective = ob.PathLengthOptimizationObjective(si)
    objective.setCostThreshold(ob.Cost(math.inf))
    setup.setOptimizationObjective(objective)
    setup.setPlanner(_make_planner(planner, si))
    condition = ob.plannerOrTerminationCondition(
        ob.timedPlannerTerminationCondition(max(budget_s, 1e-3)),
        ob.exactSolnPlannerTerminationCondition(setup.getProblemDefinition()),
    )
    if max_checks is not None:  # a budget of work, not of time: the same on any machine, any load
        condition = ob.plannerOrTerminationCondition(
            condition, ob.PlannerTerminationCondition(lambda: checks[0] >= max_checks)
        )
    status = setup.solve(condition)
    if status != ob.PlannerStatus.EXACT_SOLUTION:
        return None
    states = setup.getSolutionPath().getStates()
    return np.array([st[0:6] for st in states])


def plan(
    model: CollisionModel,
    start: Sequence[float],
    goal: Sequence[float],
    planner: str = "RRTConnect",
    time_budget_s: float = 1.0,
    simplify_budget_s: float = 0.05,
    seed: int | None = None,
    gripper_width: float = MAX_GRIPPER_WIDTH,
) -> PlanResult:
    """A collision-free joint path from start to goal, or the reason there is none.

    Args:
        model: the collision model (its obstacles and clearance apply).
        start: current joint configuration (rad).
        goal: target joint configuration (rad).
        planner: an OMPL geometric planner by name (`PLANNERS`).
        time_budget_s: wall-time budget for OMPL, over all attempts.
        simplify_budget_s: wall-time budget for shortcutting.
        seed: makes the result repeatable (see the module docstring).
        gripper_width: the fingers' opening during the move (m).

    Returns:
        The result; ``path`` starts at start and ends at goal exactly.
    """
    t0 = time.perf_counter()
    checks0 = model.checks
    start_q, goal_q = _as_q("start", start), _as_q("goal", goal)
    if planner not in PLANNERS or not hasattr(og, planner):
        raise ValueError(f"unknown planner {planner!r}; planners: {[p for p in PLANNERS if hasattr(og, p)]}")

    def done(path: np.ndarray | None, reason: str | None, straight: bool = False) -> PlanResult:
        return PlanResult(
            path is not None, path, reason, time.perf_counter() - t0, model.checks - checks0, straight
        )

    for name, q in (("start", start_q), ("goal", goal_q)):
        if (outside := _outside_limits(q)) is not None:
            return done(None, f"{name} unreachable: {outside}")
        if (pair := model.first_collision(q, gripper_width)) is not None:
            return done(None, f"{name} in collision: {pair}")
    if _segment_free(model, start_q, goal_q, gripper_width):
        return done(np.array([start_q, goal_q]), None, straight=True)

    rng = np.random.default_rng(seed)
    attempt = 0
    failure = f"no collision-free path within {time_budget_s:g} s"
    # Seeded, the budgets are of work (validity checks at the nominal rate, a number of
    # attempts) and the wall time only a generous safety net: the same plan under any load.
    repeatable = seed is not None
    wall_s = time_budget_s * (WALL_SAFETY if repeatable else 1.0)
    max_checks = int(time_budget_s * NOMINAL_CHECKS_PER_S) if repeatable else None
    while True:
        left = wall_s - (time.perf_counter() - t0)
        if left <= 0 or (repeatable and attempt >= SEEDED_ATTEMPTS):
            return done(None, failure)
        if seed is not None:
            _seed_ompl(seed + attempt)
        raw = _ompl_path(model, start_q, goal_q, planner, left, gripper_width, max_checks=max_checks)
        if raw is None:
            return done(None, failure)
        raw[0], raw[-1] = start_q, goal_q
        budget = None if repeatable else simplify_budget_s
        path = shortcut(model, raw, budget, rng, gripper_width=gripper_width)
        hit = first_dense_collision(model, path, DENSE_STEP_M, gripper_width)
        if hit is None:
            return done(path, None)
        attempt += 1
        failure = f"dense re-check failed: {hit[1]} at {100 * hit[0]:.0f} % of the path"


def plan_to_pose(
    model: CollisionModel,
    start: Sequence[float],
    pose: np.ndarray,
    tool_offset: float = TOOL_OFFSET,
    reference: Sequence[float] | None = None,
    **kwargs: object,
) -> PlanResult:
    """Plan to a tool pose: IK branches nearest the start first, the first that plans wins.

    `reference`: a posture whose nearest branches come first instead (the arm should arrive in
    that posture's branch: what comes after the move needs it).

    Reasons: "goal unreachable: no IK solution within the joint limits", or "goal in
    collision: every IK branch (k) collides, e.g. <pair>", or the planner's reason for
    the nearest collision-free branch.
    """
    t0 = time.perf_counter()
    checks0 = model.checks
    start_q = _as_q("start", start)
    width = float(kwargs.get("gripper_width", MAX_GRIPPER_WIDTH))  # type: ignore[arg-type]
    near = start_q if reference is None else _as_q("reference", reference)
    branches = ik(pose, near, tool_offset, model.base_pose)
    if len(branches) == 0:
        return PlanResult(
            False,
            None,
            "goal unreachable: no IK solution within the joint limits",
            time.perf_counter() - t0,
            model.checks - checks0,
        )
    free = [q for q in branches if model.is_valid(q, width)]
    if not free:
        pair = model.first_collision(branches[0], width)
        return PlanResult(
            False,
            None,
            f"goal in collision: every IK branch ({len(branches)}) collides, e.g. {pair}",
            time.perf_counter() - t0,
            model.checks - checks0,
        )
    result = plan(model, start_q, free[0], **kwargs)  # type: ignore[arg-type]
    return PlanResult(
        result.ok,
        result.path,
        result.reason,
        time.perf_counter() - t0,
        model.checks - checks0,
        result.straight,
    )

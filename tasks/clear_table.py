"""clear_table: find every object by touch, grasp it, carry it to the bin, release it.

What it is: the seed system end to end (seed 002). The robot, knowing only its
workcell, calibrates its skin, explores the table (issue 4's sweeps and clustering
of the contacts into hypotheses; an exploration phase that runs out of its budget
leaves what it found so far), then for each hypothesis, nearest the base first:
localizes it by probing (issue 4's, on that one; the open fingers are left around
it for the grasp), plans a grasp, approaches, descends, closes (with or without
haptic feedback: the `grasp.haptic_feedback` parameter the `haptic` and `blind`
variants set), lifts, verifies the grasp by touch and weight,
carries the object to the bin and confirms the release; then clusters again the
contacts that the objects taken do not explain, and clears those. A failed attempt is tried
again (within the attempts and the per-object budget) from the estimate the last
attempt's touches corrected; then the object is given up and the next one taken.
Randomized: object positions (and yaw, sizes, masses where the scenario gives
ranges), pad baselines, drift and noise.
Success: every object in the bin, none broken. The record gives, per object, the
attempts and the nodes that failed; ``failures`` lists the objects not cleared
with the node that failed last (the trial summary counts them by node).
"""

from __future__ import annotations

import math
from typing import Any

import py_trees
from py_trees.common import Access, Status

from skills.calibrate import CalibrateSkin
from skills.grasp import GraspLog, LetGo, grasp_sequence
from skills.grasp_plan import GraspParams, ObjectEstimate, as_estimate
from skills.localize import LocalizeParams
from skills.localize.outline import explained_at
from skills.place import PlaceParams, place_sequence
from skills.relocalize import BLOCKED, FOUND_IT, NOT_FOUND, WHERE_IT_STANDS, relocalize_subtree
from skills.sim_timeout import SimTimeout
from skills.verify import VerifyGrasp
from skills.workcell import Workcell
from tasks.params import skill_params
from tasks.registry import Task, register
from worlds.scenario import Scenario

NAMESPACE = "/clear_table"
KEYS = {
    "target_key": f"{NAMESPACE}/target",
    "hypotheses_key": f"{NAMESPACE}/hypotheses",
    "plan_key": f"{NAMESPACE}/plan",
    "grip_key": f"{NAMESPACE}/grip",
    "log_key": f"{NAMESPACE}/log",
    "placed_key": f"{NAMESPACE}/placed",
    "results_key": f"{NAMESPACE}/object_results",
    "relocalize_key": f"{NAMESPACE}/relocalize",
    "touches_key": f"{NAMESPACE}/probe_touches",
    "contacts_key": f"{NAMESPACE}/contacts",
    "rejected_key": f"{NAMESPACE}/rejected",
    "coverage_key": f"{NAMESPACE}/coverage",
}
GRASP_KEYS = ("target_key", "hypotheses_key", "plan_key", "grip_key", "log_key")


def look_keys(look: str) -> dict[str, str]:
    """A later look's ("final", "last") own keys: its hypotheses and what became of them; the
    rest (the coverage map too) is shared with the first."""
    return {
        "hypotheses_key": f"{NAMESPACE}/{look}_hypotheses",
        "results_key": f"{NAMESPACE}/{look}_object_results",
        "touches_key": f"{NAMESPACE}/{look}_probe_touches",
        "contacts_key": f"{NAMESPACE}/{look}_contacts",
        "rejected_key": f"{NAMESPACE}/{look}_rejected",
    }


FINAL_KEYS = look_keys("final")
OBJECT_BUDGET_S = 150.0  # robot time per object beyond its localization's own budget
LATER_LOOKS = ("final", "last")


def failed_leaf(behaviour: py_trees.behaviour.Behaviour) -> tuple[str, str] | None:
    """The deepest failed node under `behaviour` (a leaf, or a decorator that failed its child)."""
    if behaviour.status != Status.FAILURE:
        return None
    for child in behaviour.children:
        found = failed_leaf(child)
        if found is not None:
            return found
    return behaviour.name, behaviour.feedback_message


class Attempts(py_trees.decorators.Decorator):
    """Retry the child up to `attempts` times; every failed attempt's failing node is kept.

    A `py_trees.decorators.Retry` that remembers why: `reasons` holds "Node: message" per
    failed attempt, for the per-object report.
    """

    def __init__(
        self, name: str, child: py_trees.behaviour.Behaviour, attempts: int, final: tuple[str, ...] = ()
    ) -> None:
        super().__init__(name=name, child=child)
        self.attempts = attempts
        self.final = final  # nodes whose failure ends the attempts (retrying cannot help)
        self.reasons: list[str] = []
        self.tries = 0

    def initialise(self) -> None:
        self.reasons = []
        self.tries = 0

    def update(self) -> Status:
        status = self.decorated.status
        if status == Status.FAILURE:
            self.tries += 1
            leaf = failed_leaf(self.decorated)
            name = ""
            if leaf is not None:
                name, message = leaf
                self.reasons.append(f"{name}: {message}" if message else name)
            if self.tries >= self.attempts or name in self.final:
                self.feedback_message = f"gave up after {self.tries} attempts"
                return Status.FAILURE
            self.feedback_message = f"attempt {self.tries + 1} of {self.attempts}"
            self.decorated.stop(Status.INVALID)
            return Status.RUNNING
        if status == Status.SUCCESS:
            self.tries += 1
            self.feedback_message = f"done in {self.tries} attempts"
        return status


class MaybeDecorator(py_trees.decorators.Decorator):
    """A decorator that may leave its child unticked for a whole run (`runs_child` says)."""

    def runs_child(self) -> bool:
        return True

    def tick(self):
        """As `Decorator.tick`, except that the child is ticked only if `runs_child()`."""
        if self.status != Status.RUNNING:
            self.initialise()
        if self.runs_child():
            yield from self.decorated.tick()
        new_status = self.update()
        if new_status != Status.RUNNING:
            self.stop(new_status)
        self.status = new_status
        yield self


class OnRetry(MaybeDecorator):
    """Run the child only on a retry (the attempts node has failed before): else SUCCESS at once."""

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, attempts: Attempts) -> None:
        super().__init__(name=name, child=child)
        self.attempts_node = attempts
        self._skip = False

    def initialise(self) -> None:
        self._skip = self.attempts_node.tries == 0

    def runs_child(self) -> bool:
        return not self._skip

    def update(self) -> Status:
        if self._skip:
            self.feedback_message = "first attempt"
            return Status.SUCCESS
        self.feedback_message = self.decorated.feedback_message
        return self.decorated.status


class OnFirst(OnRetry):
    """Run the child on the first attempt at a target its probes have not pinned down yet."""

    def __init__(
        self,
        name: str,
        child: py_trees.behaviour.Behaviour,
        attempts: Attempts,
        target_key: str,
        hypotheses_key: str,
    ) -> None:
        super().__init__(name=name, child=child, attempts=attempts)
        self.bb = self.attach_blackboard_client(name)
        self.bb.register_key("target", Access.READ, remap_to=target_key)
        self.bb.register_key("hypotheses", Access.READ, remap_to=hypotheses_key)

    def initialise(self) -> None:
        target = self.bb.target
        hypotheses = self.bb.get("hypotheses") if self.bb.exists("hypotheses") else None
        found = next((h for h in hypotheses or [] if h.name == target.name), None)
        pinned = found is None or getattr(found, "localized", True)
        self._skip = self.attempts_node.tries > 0 or pinned

    def update(self) -> Status:
        status = super().update()
        if self._skip:
            self.feedback_message = "localized already"
        return status


class ForEachObject(MaybeDecorator):
    """Run the child once per hypothesis: the target key holds the current one.

    A child's failure is recorded and the next object taken (give up and go on); SUCCESS
    when every hypothesis had its turn, nearest `order_from` first. Reads: hypotheses.
    Writes: target, results. `pending`: only the hypotheses not localized yet; one that
    lies within an object localized since is that object, and is passed over; one that its
    probes did not find (`not_found`: the reasons, among them one left to be clustered again,
    something unfound having stood in its probes' way) is no failure to report; one cleared is
    marked sure (it was held and carried), so that its outline explains the contacts near
    it when they are clustered again. `append`: add to the results of an earlier round.
    """

    def __init__(
        self,
        name: str,
        child: py_trees.behaviour.Behaviour,
        attempts: Attempts,
        hypotheses_key: str,
        target_key: str,
        results_key: str,
        order_from: tuple[float, float],
        default_height: float = 0.3,
        pending: bool = False,
        append: bool = False,
        duplicate_m: float = 0.02,
        not_found: tuple[str, ...] = (),
        coverage_key: str | None = None,
    ) -> None:
        super().__init__(name=name, child=child)
        self.pending = pending
        self.append = append
        self.duplicate_m = duplicate_m
        self.not_found = not_found
        self.default_height = default_height
        self.attempts_node = attempts
        self.order_from = order_from
        self.bb = self.attach_blackboard_client(name)
        self.bb.register_key("hypotheses", Access.WRITE, remap_to=hypotheses_key)
        self.bb.register_key("target", Access.WRITE, remap_to=target_key)
        self.bb.register_key("results", Access.WRITE, remap_to=results_key)
        self._coverage_key = coverage_key
        if coverage_key is not None:
            self.bb.register_key("coverage", Access.WRITE, remap_to=coverage_key)
        self._queue: list[ObjectEstimate] = []
        self._has_target = False
        self._robot = None
        self._start = 0.0

    def setup(self, **kwargs: Any) -> None:
        self._robot = kwargs.get("robot")

    def _hypotheses(self) -> list[Any]:
        return list(self.bb.get("hypotheses") or []) if self.bb.exists("hypotheses") else []

    def initialise(self) -> None:
        hypotheses = self._hypotheses()
        if self.pending:
            hypotheses = [h for h in hypotheses if not getattr(h, "localized", False)]
        estimates = [as_estimate(h, f"object_{i}", self.default_height) for i, h in enumerate(hypotheses)]
        bx, by = self.order_from
        self._queue = sorted(estimates, key=lambda e: math.hypot(e.center_xy[0] - bx, e.center_xy[1] - by))
        if not (self.append and self.bb.exists("results") and self.bb.results is not None):
            self.bb.results = []
        self._has_target = self._next()

    def _next(self) -> bool:
        while self._queue:
            target = self._queue.pop(0)
            if self.pending and self._dropped_or_localized_at(target):
                continue  # what the sweep felt there was an object pinned down (and taken) since
            self.bb.target = target
            self._start = self._robot.time if self._robot is not None else 0.0
            return True
        return False

    def _dropped_or_localized_at(self, target: ObjectEstimate) -> bool:
        hypotheses = self._hypotheses()
        if all(h.name != target.name for h in hypotheses):
            return True
        return explained_at(target.center_xy, hypotheses, self.duplicate_m)

    def _taken(self, name: str) -> None:
        """The object was held and carried away: its outline is sure, and the ground it stood on
        holds nothing now (the later looks' sweeps and landings pass there briskly)."""
        taken = next((h for h in self._hypotheses() if h.name == name and h.localized), None)
        if taken is None:
            return
        self.bb.hypotheses = [
            taken.with_(confidence=max(taken.confidence, 1.0)) if h is taken else h
            for h in self._hypotheses()
        ]
        coverage = self.bb.get("coverage") if self._coverage_key and self.bb.exists("coverage") else None
        if coverage is not None:
            coverage.mark_taken(taken.position, taken.size, taken.yaw)

    def runs_child(self) -> bool:
        return self._has_target

    def update(self) -> Status:
        if not self._has_target:
            self.feedback_message = "no hypotheses to clear"
            return Status.SUCCESS
        status = self.decorated.status
        if status == Status.RUNNING:
            target = self.bb.target
            self.feedback_message = f"{target.name}: {self.decorated.feedback_message}"
            return Status.RUNNING
        if status in (Status.SUCCESS, Status.FAILURE):
            target = self.bb.target
            node = self.attempts_node
            reasons = list(node.reasons)
            if status == Status.FAILURE and not reasons:
                leaf = failed_leaf(self.decorated)
                if leaf is not None:
                    reasons.append(f"{leaf[0]}: {leaf[1]}" if leaf[1] else leaf[0])
            now = self._robot.time if self._robot is not None else 0.0
            dropped = len(reasons) == 1 and reasons[0] in self.not_found
            if status == Status.SUCCESS and self.pending:
                self._taken(target.name)
            self.bb.results = (
                self.bb.results
                if dropped
                else [
                    *self.bb.results,
                    {
                        "hypothesis": target.name,
                        "estimate_xy": [round(v, 4) for v in target.center_xy],
                        "cleared": status == Status.SUCCESS,
                        "attempts": max(node.tries, 1),
                        "failures": reasons,
                        "robot_time_s": round(now - self._start, 2),
                    },
                ]
            )
            if self._next():
                self.decorated.stop(Status.INVALID)
                return Status.RUNNING
            cleared = sum(r["cleared"] for r in self.bb.results)
            self.feedback_message = f"cleared {cleared} of {len(self.bb.results)}"
            return Status.SUCCESS
        return Status.RUNNING


def _hypotheses_key(look: str) -> str:
    return KEYS["hypotheses_key"] if look == "first" else look_keys(look)["hypotheses_key"]


def _explore_keys(look: str, hypotheses_key: str) -> dict[str, str]:
    prefix = f"{NAMESPACE}/" if look == "first" else f"{NAMESPACE}/{look}_"
    return {
        "contacts_key": f"{prefix}contacts",
        "coverage_key": f"{NAMESPACE}/coverage",
        "hypotheses_key": hypotheses_key,
        "labels_key": f"{prefix}contact_clusters",
        "touches_key": f"{prefix}probe_touches",
        "rejected_key": f"{prefix}rejected",
        "phases_key": f"{prefix}phases",
        "workcell_key": f"{NAMESPACE}/workcell",
    }


def explore_subtree(
    scenario: Scenario, workcell: Workcell, hypotheses_key: str, look: str = "first"
) -> py_trees.behaviour.Behaviour:
    """Explore: issue 4's cane sweep and contact clustering, under this task's keys.

    Each hypothesis is localized later, just before its grasp (`object_subtree`). The first
    look leaves the shadows behind the objects it found for the later looks ("final",
    "last": each with its own keys), which go on from the coverage map once the objects
    found before are in the bin: cane-tip passes over only what is left unexplored.

    The first and final looks sweep each pass from both ends and do not hop over what they
    meet (`skills.sweep`): what lies between is the next look's, swept once the objects met
    are gone, and a hop's slow landing on ground no sweep has shown free is saved (the first
    look's cane arc in three_objects seed 8: 42 s with hops, 27 s without). The last look
    hops: nothing looks after it.
    """
    from tasks.explore_table import explore_subtree as issue4_explore

    keys = _explore_keys(look, hypotheses_key)
    return issue4_explore(
        scenario,
        workcell,
        hypotheses_key,
        keys,
        shadows=False,
        resume=look != "first",
        localize=False,
        hop=look == "last",
    )


def cluster_again(
    scenario: Scenario, workcell: Workcell, look: str = "first"
) -> py_trees.behaviour.Behaviour:
    """Cluster again the contacts that the objects a look pinned down do not explain (one
    clustered in with another object's): what they become is cleared in turn."""
    from tasks.explore_table import cluster_node

    keys = _explore_keys(look, _hypotheses_key(look))
    return cluster_node("Cluster New Contacts", scenario, workcell, keys)


def _only(keys: dict[str, str], names: tuple[str, ...]) -> dict[str, str]:
    return {k: keys[k] for k in names}


def object_subtree(
    workcell: Workcell,
    grasp: GraspParams,
    place: PlaceParams,
    localize: LocalizeParams,
    keys: dict[str, str],
    attempts: int,
    budget_s: float,
) -> tuple[py_trees.behaviour.Behaviour, Attempts]:
    """Localize (a hypothesis the sweep left), approach, grasp, verify, place; a retry first
    lets go and localizes the object afresh.

    Within a budget of robot time per object.
    """
    pick_and_place = py_trees.composites.Sequence(
        "Pick And Place",
        memory=True,
        children=[
            grasp_sequence(workcell, grasp, _only(keys, GRASP_KEYS)),
            VerifyGrasp("Object Held?", keys["grip_key"], keys["log_key"], grasp.touch_n, grasp.min_weight_n),
            place_sequence(workcell, grasp, place, _only(keys, (*GRASP_KEYS, "placed_key"))),
        ],
    )
    attempt = py_trees.composites.Sequence("Attempt", memory=True, children=[])
    retry = Attempts("Attempts", attempt, attempts, final=(WHERE_IT_STANDS, FOUND_IT))
    # A retry needs where the object stands now: for a cylinder one closing direction pins that
    # down to about 2 mm (three take 10 s more for the footprint, known already). A box the
    # failed grasp may have turned gets every direction (three_objects seed 74: a box turned
    # 14 deg slipped out twice on the carry, relocalized in one direction at its old yaw).
    once = localize.model_copy(update={"round_directions": 1})
    again = py_trees.composites.Sequence(
        "Retry",
        memory=True,
        children=[
            LetGo("Let Go", workcell, grasp, **_only(keys, GRASP_KEYS)),
            relocalize_subtree(workcell, once, keys),
        ],
    )
    first = OnFirst(
        "On First",
        relocalize_subtree(workcell, localize, keys, first=True),
        retry,
        keys["target_key"],
        keys["hypotheses_key"],
    )
    attempt.add_children([first, OnRetry("On Retry", again, retry), pick_and_place])
    return SimTimeout("Object Budget", retry, duration_s=budget_s), retry


def clearing(
    scenario: Scenario, workcell: Workcell, look: str = "first", again: bool = False
) -> ForEachObject:
    """For each hypothesis of a look (`again`: each one clustered again since): localize it,
    pick it and place it in the bin."""
    grasp = skill_params(scenario, "grasp", GraspParams)
    place = skill_params(scenario, "place", PlaceParams)
    localize = skill_params(scenario, "localize", LocalizeParams)
    keys = {**KEYS, **(look_keys(look) if look != "first" else {})}
    per_object, attempts = object_subtree(
        workcell, grasp, place, localize, keys, attempts=3, budget_s=OBJECT_BUDGET_S + localize.budget_s
    )
    names = {
        "first": "For Each Object",
        "final": "For Each Object Left",
        "last": "For Each Object Found Last",
    }
    return ForEachObject(
        names[look] + (" Again" if again else ""),
        per_object,
        attempts,
        keys["hypotheses_key"],
        keys["target_key"],
        keys["results_key"],
        # Nearest the base first: each one taken away clears the way to those behind it.
        (0.0, 0.0),
        workcell.max_object_height,
        pending=True,
        append=again,
        duplicate_m=localize.duplicate_m,
        not_found=(f"{FOUND_IT}: {NOT_FOUND}", f"{FOUND_IT}: {BLOCKED}"),
        coverage_key=keys["coverage_key"],
    )


def look_subtree(scenario: Scenario, workcell: Workcell, look: str = "first") -> py_trees.behaviour.Behaviour:
    """One look: explore, clear what it found, cluster again what that left unexplained, clear it."""
    names = {"first": ("Explored", "First Look"), "final": ("Explored Again", "Look Again")}
    explored, name = names.get(look, ("Explored Last", "Last Look"))
    return py_trees.composites.Sequence(
        name,
        memory=True,
        children=[
            py_trees.decorators.FailureIsSuccess(
                explored, explore_subtree(scenario, workcell, _hypotheses_key(look), look)
            ),
            clearing(scenario, workcell, look),
            cluster_again(scenario, workcell, look),
            clearing(scenario, workcell, look, again=True),
        ],
    )


class ClearedAny(py_trees.behaviour.Behaviour):
    """Whether a look put any object in the bin: what it took away may have hidden another
    (the shadow behind it was swept before, with it standing there)."""

    def __init__(self, name: str, results_key: str) -> None:
        super().__init__(name)
        self.bb = self.attach_blackboard_client(name)
        self.bb.register_key("results", Access.READ, remap_to=results_key)

    def update(self) -> Status:
        results = self.bb.get("results") if self.bb.exists("results") else None
        cleared = sum(bool(r["cleared"]) for r in results or [])
        self.feedback_message = f"{cleared} cleared"
        return Status.SUCCESS if cleared else Status.FAILURE


def build(scenario: Scenario, workcell: Workcell) -> py_trees.behaviour.Behaviour:
    # Once the final look's objects are gone, a last look over the shadows they cast then.
    last_look = py_trees.composites.Sequence(
        "Then",
        memory=True,
        children=[
            ClearedAny("Cleared Any?", FINAL_KEYS["results_key"]),
            look_subtree(scenario, workcell, "last"),
        ],
    )
    final_look = py_trees.composites.Sequence(
        "Final Look",
        memory=True,
        children=[
            look_subtree(scenario, workcell, "final"),
            py_trees.decorators.FailureIsSuccess("Looked Last", last_look),
        ],
    )
    return py_trees.composites.Sequence(
        "Clear Table",
        memory=True,
        children=[
            CalibrateSkin(),
            look_subtree(scenario, workcell),
            py_trees.decorators.FailureIsSuccess("Looked Again", final_look),
        ],
    )


def evaluate(
    verdict: dict[str, Any], results: dict[str, Any], status: Status
) -> tuple[str, str, dict[str, Any]]:
    """Success: every object in the bin and none broken; per-object attempts and failures reported."""
    first = [{**r, "look": "first"} for r in results.get("object_results") or []]
    last = [{**r, "look": look} for look in LATER_LOOKS for r in results.get(f"{look}_object_results") or []]
    per_object = first + last
    log: GraspLog | None = results.get("log")
    objects = verdict["objects"]
    binned = sum(o["in_bin"] for o in objects)
    # What became of each object not in the bin: the latest look's failures first, then objects
    # the robot let go of in the bin that the judge finds outside it, then objects no look found
    # (the judge's count of objects not in the bin decides how many).
    failures = [
        {"hypothesis": r["hypothesis"], "reason": r["failures"][-1] if r["failures"] else "unknown"}
        for r in [*reversed(last), *first]
        if not r["cleared"]
    ]
    outside = max(0, sum(bool(r["cleared"]) for r in per_object) - binned)
    failures += [{"hypothesis": None, "reason": "Place In Bin: released, but not in the bin"}] * outside
    left = len(objects) - binned
    failures = failures[:left] + [{"hypothesis": None, "reason": "Explore: object not found"}] * max(
        0, left - len(failures)
    )
    hypotheses = [
        *(results.get("hypotheses") or []),
        *(h for look in LATER_LOOKS for h in results.get(f"{look}_hypotheses") or []),
    ]
    broken = [o["name"] for o in objects if o["broken"]]
    extra = {
        "objects": objects,
        "contacts": verdict.get("contacts", []),
        "objects_in_bin": binned,
        "object_estimates": [
            {"name": h.name, "center_xy": [round(v, 4) for v in h.center_xy], "height_m": round(h.height, 4)}
            for h in (as_estimate(x) for x in hypotheses)
        ],
        "object_results": per_object,
        "failures": failures,
        "grasp_attempts": log.attempts if log else 0,
        "grasps_held": log.held if log else 0,
        "grasp_events": log.events if log else [],
        "phases_s": {
            **(results.get("phases") or {}),
            **{
                f"{look} {k}": v
                for look in LATER_LOOKS
                for k, v in (results.get(f"{look}_phases") or {}).items()
            },
        },
    }
    if status != Status.SUCCESS:
        return "failure", "", extra
    if broken:
        return "failure", f"broken: {', '.join(broken)}", extra
    if binned < len(objects):
        not_binned = [o["name"] for o in objects if not o["in_bin"]]
        first = failures[0]["reason"] if failures else "not in the bin"
        return "failure", f"{first} ({', '.join(not_binned)} not in the bin)", extra
    return "success", "", extra


register(
    Task(
        name="clear_table",
        description="explore, then grasp every object and put it in the bin; success when the table is clear",
        build=build,
        evaluate=evaluate,
        namespace=NAMESPACE,
    )
)

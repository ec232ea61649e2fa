"""clear_table: find every object by touch, grasp it, carry it to the bin, release it.

What it is: the seed system end to end (seed 002). The robot, knowing only its
workcell, calibrates its skin, explores the table (sweeps, clusters the contacts
into hypotheses), then for each hypothesis: plans a grasp, approaches, descends,
closes (with or without haptic feedback: the `grasp.haptic_feedback` parameter the
`haptic` and `blind` variants set), lifts, verifies the grasp by touch and weight,
carries the object to the bin and confirms the release. A failed attempt is tried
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

import numpy as np
import py_trees
from py_trees.common import Access, Status

from skills.calibrate import CalibrateSkin
from skills.grasp import GraspLog, grasp_sequence
from skills.grasp_plan import GraspParams, ObjectEstimate, as_estimate
from skills.place import PlaceParams, place_sequence
from skills.sim_timeout import SimTimeout
from skills.sweep import SweepTable
from skills.sweep_plan import SweepParams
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
}
PLACED_KEY = f"{NAMESPACE}/placed"
RESULTS_KEY = f"{NAMESPACE}/object_results"
CONTACTS_KEY = f"{NAMESPACE}/contacts"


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

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, attempts: int) -> None:
        super().__init__(name=name, child=child)
        self.attempts = attempts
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
            if leaf is not None:
                name, message = leaf
                self.reasons.append(f"{name}: {message}" if message else name)
            if self.tries >= self.attempts:
                self.feedback_message = f"gave up after {self.tries} attempts"
                return Status.FAILURE
            self.feedback_message = f"attempt {self.tries + 1} of {self.attempts}"
            self.decorated.stop(Status.INVALID)
            return Status.RUNNING
        if status == Status.SUCCESS:
            self.tries += 1
            self.feedback_message = f"done in {self.tries} attempts"
        return status


class ForEachObject(py_trees.decorators.Decorator):
    """Run the child once per hypothesis: the target key holds the current one.

    A child's failure is recorded and the next object taken (give up and go on); SUCCESS
    when every hypothesis had its turn. Reads: hypotheses. Writes: target, results.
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
    ) -> None:
        super().__init__(name=name, child=child)
        self.attempts_node = attempts
        self.order_from = order_from
        self.bb = self.attach_blackboard_client(name)
        self.bb.register_key("hypotheses", Access.READ, remap_to=hypotheses_key)
        self.bb.register_key("target", Access.WRITE, remap_to=target_key)
        self.bb.register_key("results", Access.WRITE, remap_to=results_key)
        self._queue: list[ObjectEstimate] = []
        self._has_target = False
        self._robot = None
        self._start = 0.0

    def setup(self, **kwargs: Any) -> None:
        self._robot = kwargs.get("robot")

    def initialise(self) -> None:
        hypotheses = self.bb.get("hypotheses") if self.bb.exists("hypotheses") else []
        estimates = [as_estimate(h, f"object_{i}") for i, h in enumerate(hypotheses or [])]
        bx, by = self.order_from
        # Nearest the bin first: the carries are short and the arm leaves the far side untouched.
        self._queue = sorted(estimates, key=lambda e: math.hypot(e.center_xy[0] - bx, e.center_xy[1] - by))
        self.bb.results = []
        self._has_target = self._next()

    def _next(self) -> bool:
        if not self._queue:
            return False
        self.bb.target = self._queue.pop(0)
        self._start = self._robot.time if self._robot is not None else 0.0
        return True

    def tick(self):
        """As `Decorator.tick`, except that with no hypothesis at all the child is never ticked."""
        if self.status != Status.RUNNING:
            self.initialise()
        if self._has_target:
            yield from self.decorated.tick()
        new_status = self.update()
        if new_status != Status.RUNNING:
            self.stop(new_status)
        self.status = new_status
        yield self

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
            self.bb.results = [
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
            if self._next():
                self.decorated.stop(Status.INVALID)
                return Status.RUNNING
            cleared = sum(r["cleared"] for r in self.bb.results)
            self.feedback_message = f"cleared {cleared} of {len(self.bb.results)}"
            return Status.SUCCESS
        return Status.RUNNING


class HypothesesFromContacts(py_trees.behaviour.Behaviour):
    """Explore (stand-in until issue 4's explore subtree lands): contacts -> hypotheses.

    Greedy clustering of the sweep's contact points in the table plane; each cluster
    becomes an object of the expected size class, standing a radius beyond the touched
    surface along the pad's motion, as tall as the highest touch from above (else the
    size class's height). Rough on purpose: the haptic grasp corrects what it finds.
    Reads: contacts. Writes: hypotheses.
    """

    def __init__(
        self, name: str, contacts_key: str, hypotheses_key: str, max_height: float, radius: float = 0.035
    ) -> None:
        super().__init__(name)
        self.radius = radius
        self.max_height = max_height
        self.bb = self.attach_blackboard_client(name)
        self.bb.register_key("contacts", Access.READ, remap_to=contacts_key)
        self.bb.register_key("hypotheses", Access.WRITE, remap_to=hypotheses_key)

    def update(self) -> Status:
        contacts = list(self.bb.get("contacts") if self.bb.exists("contacts") else [])
        # Where each contact's object may stand: its leading surface pushed a radius ahead.
        segments = [self._centres(c) for c in contacts]
        clusters: list[list[int]] = []
        for i, seg in enumerate(segments):
            linked = [k for k, cl in enumerate(clusters) if min(_gap(seg, segments[j]) for j in cl) < 0.04]
            merged = [i] + [j for k in linked for j in clusters[k]]
            clusters = [cl for k, cl in enumerate(clusters) if k not in linked] + [merged]
        hypotheses = []
        for n, cluster in enumerate(clusters):
            centre = _closest_point([segments[i] for i in cluster])
            spread_yaw, spread = _spread(np.vstack([segments[i] for i in cluster]))
            tops = [contacts[i].point[2] for i in cluster if contacts[i].source == "lower"]
            height = max(tops) if tops else self.max_height
            hypotheses.append(
                ObjectEstimate(
                    f"object_{n}",
                    (float(centre[0]), float(centre[1])),
                    (2 * self.radius, 2 * self.radius),
                    0.0,
                    float(height),
                    round=True,
                    confidence=min(1.0, len(cluster) / 3),
                    uncertainty_m=min(0.05, spread),
                    uncertain_yaw=spread_yaw,
                    height_known=bool(tops),
                )
            )
        self.bb.hypotheses = hypotheses
        self.feedback_message = f"{len(hypotheses)} hypotheses from {len(contacts)} contacts"
        return Status.SUCCESS

    def _centres(self, contact: Any) -> np.ndarray:
        points = contact.candidate_points()[:, :2]
        direction = np.asarray(contact.direction[:2], dtype=float)
        norm = float(np.linalg.norm(direction))
        if contact.source == "lower" or norm < 1e-6:
            return points
        return points + self.radius * direction / norm


def _gap(a: np.ndarray, b: np.ndarray) -> float:
    """Least distance between two sampled point sets (m)."""
    return float(np.min(np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)))


def _spread(points: np.ndarray) -> tuple[float, float]:
    """The direction (yaw) the points spread along most, and half their extent along it."""
    centred = points - points.mean(axis=0)
    if len(points) < 2 or float(np.abs(centred).max()) < 1e-6:
        return 0.0, 0.0
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    axis = vt[0]
    along = centred @ axis
    return math.atan2(axis[1], axis[0]), float(along.max() - along.min()) / 2


def _closest_point(sets: list[np.ndarray]) -> np.ndarray:
    """The point nearest all the sets at once (least sum of squared distances), on a 5 mm grid."""
    every = np.vstack(sets)
    lo, hi = every.min(axis=0) - 0.02, every.max(axis=0) + 0.02
    xs = np.arange(lo[0], hi[0] + 1e-9, 0.005)
    ys = np.arange(lo[1], hi[1] + 1e-9, 0.005)
    grid = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    cost = np.zeros(len(grid))
    for points in sets:
        cost += np.min(np.linalg.norm(grid[:, None, :] - points[None, :, :], axis=2), axis=1) ** 2
    return grid[int(np.argmin(cost))]


def explore_subtree(
    scenario: Scenario, workcell: Workcell, hypotheses_key: str
) -> py_trees.behaviour.Behaviour:
    """Issue 4's exploration when it is there; else the sweep and a stand-in clustering (named so)."""
    sweep_params = skill_params(scenario, "sweep", SweepParams)
    sweep = SweepTable("Sweep Table", workcell, sweep_params, contacts_key=CONTACTS_KEY)
    return py_trees.composites.Sequence(
        "Explore (stand-in)",
        memory=True,
        children=[
            SimTimeout("Sweep Budget", sweep, duration_s=scenario.budget.robot_time_s * 0.4),
            HypothesesFromContacts(
                "Cluster Contacts (stand-in)", CONTACTS_KEY, hypotheses_key, workcell.max_object_height
            ),
        ],
    )


def object_subtree(
    workcell: Workcell, grasp: GraspParams, place: PlaceParams, attempts: int, budget_s: float
) -> tuple[py_trees.behaviour.Behaviour, Attempts]:
    """Approach, grasp, verify, place: retried from the corrected estimate, within a budget."""
    pick_and_place = py_trees.composites.Sequence(
        "Pick And Place",
        memory=True,
        children=[
            grasp_sequence(workcell, grasp, KEYS),
            VerifyGrasp("Object Held?", KEYS["grip_key"], KEYS["log_key"], grasp.touch_n, grasp.min_weight_n),
            place_sequence(workcell, grasp, place, {**KEYS, "placed_key": PLACED_KEY}),
        ],
    )
    retry = Attempts("Attempts", pick_and_place, attempts)
    return SimTimeout("Object Budget", retry, duration_s=budget_s), retry


def build(scenario: Scenario, workcell: Workcell) -> py_trees.behaviour.Behaviour:
    grasp = skill_params(scenario, "grasp", GraspParams)
    place = skill_params(scenario, "place", PlaceParams)
    per_object, attempts = object_subtree(workcell, grasp, place, attempts=4, budget_s=150.0)
    each = ForEachObject(
        "For Each Object",
        per_object,
        attempts,
        KEYS["hypotheses_key"],
        KEYS["target_key"],
        RESULTS_KEY,
        workcell.bin_position,
    )
    return py_trees.composites.Sequence(
        "Clear Table",
        memory=True,
        children=[CalibrateSkin(), explore_subtree(scenario, workcell, KEYS["hypotheses_key"]), each],
    )


def evaluate(
    verdict: dict[str, Any], results: dict[str, Any], status: Status
) -> tuple[str, str, dict[str, Any]]:
    """Success: every object in the bin and none broken; per-object attempts and failures reported."""
    per_object = results.get("object_results") or []
    log: GraspLog | None = results.get("log")
    objects = verdict["objects"]
    failures = [
        {"hypothesis": r["hypothesis"], "reason": r["failures"][-1] if r["failures"] else "unknown"}
        for r in per_object
        if not r["cleared"]
    ]
    hypotheses = results.get("hypotheses") or []
    missing = len(objects) - len(hypotheses)
    if missing > 0:
        failures += [{"hypothesis": None, "reason": "Explore: object not found"}] * missing
    binned = sum(o["in_bin"] for o in objects)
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

"""explore_table: find every standing object on the table by touch, and pin each one down.

What it is: the robot, knowing only its workcell, calibrates its skin at rest, sweeps
the table (the stretched arm as a cane, then cane-tip passes into the shadows the cane
could not see behind the objects that stopped it; see `skills.sweep`), clusters the
contacts into object hypotheses (`skills.clustering`), and probes each hypothesis
(`skills.localize`): wrist pad 8 feels its near side and its top, the fingertip taxels
its outline from four directions. It ends with a list of hypotheses, each with a
position, an oriented footprint (size, yaw), a height and a confidence.
The `ee_only` variant is the paper's baseline: the same, searching with the
end-effector alone (`skills.sweep_ee`: straight guarded lines of the gripper over the
table, the wrist F/T and the finger taxels its only touch sensors, no arm pad).

Randomized: object positions, yaws, sizes, masses and frictions (per the scenario),
pad baselines, drift and noise.

Success: every object was found (a hypothesis within 5 cm of its centre, the judge's
matching), none was knocked over or pushed more than 2 cm, and the tree finished. The
report has, per object, the position, size, yaw and height errors of its hypothesis,
the hypotheses that match nothing (false positives), the robot time of each phase,
and what the top-view plot needs (`tasks.plots.plot_contacts`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import py_trees
from py_trees.common import Access, Status

from skills.calibrate import CalibrateSkin
from skills.clustering import ClusterContacts, ClusterParams
from skills.localize import LocalizeHypotheses, LocalizeParams
from skills.sim_timeout import SimTimeout
from skills.sweep import SweepTable
from skills.sweep_ee import EndEffectorSweep
from skills.sweep_plan import SweepParams
from skills.workcell import Workcell
from tasks.gentle import disturbance
from tasks.params import skill_params
from tasks.registry import Task, register
from worlds.scenario import Scenario

NAMESPACE = "/explore_table"
KEYS = {
    "contacts_key": f"{NAMESPACE}/contacts",
    "coverage_key": f"{NAMESPACE}/coverage",
    "hypotheses_key": f"{NAMESPACE}/hypotheses",
    "labels_key": f"{NAMESPACE}/contact_clusters",
    "touches_key": f"{NAMESPACE}/probe_touches",
    "rejected_key": f"{NAMESPACE}/rejected",
    "phases_key": f"{NAMESPACE}/phases",
    "workcell_key": f"{NAMESPACE}/workcell",
}


class NoteWorkcell(py_trees.behaviour.Behaviour):
    """Write the workcell the robot knows to the blackboard (for the report and the plot)."""

    def __init__(self, workcell: Workcell, key: str) -> None:
        super().__init__("Note Workcell")
        self.workcell = workcell
        self.bb = self.attach_blackboard_client(self.name)
        self.bb.register_key("workcell", Access.WRITE, remap_to=key)

    def update(self) -> Status:
        w = self.workcell
        self.bb.workcell = {
            "table_center": list(w.table_center),
            "table_size": list(w.table_size),
            "table_height": w.table_height,
            "region_x": list(w.region_x),
            "region_y": list(w.region_y),
            "bin_position": list(w.bin_position),
            "bin_size": list(w.bin_size),
        }
        self.feedback_message = "noted"
        return Status.SUCCESS


class PhaseClock(py_trees.decorators.Decorator):
    """Run the child and note the robot time it took under `phases_key` (name -> seconds).

    A child that ran out of its sim-time budget (a `SimTimeout` saying "timed out") counts as
    done: the phase hands on what it found so far. Any other failure is a failure.
    """

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, phases_key: str) -> None:
        super().__init__(name=name, child=child)
        self.bb = self.attach_blackboard_client(name)
        self.bb.register_key("phases", Access.WRITE, remap_to=phases_key)
        self._robot = None
        self._start = 0.0

    def setup(self, **kwargs) -> None:
        self._robot = kwargs["robot"]

    def initialise(self) -> None:
        assert self._robot is not None
        self._start = self._robot.time

    def update(self) -> Status:
        status = self.decorated.status
        self.feedback_message = self.decorated.feedback_message
        if status == Status.FAILURE and self.feedback_message.startswith("timed out"):
            status = Status.SUCCESS
        if status in (Status.SUCCESS, Status.FAILURE):
            assert self._robot is not None
            phases = dict(self.bb.get("phases") or {}) if self.bb.exists("phases") else {}
            phases[self.name] = round(self._robot.time - self._start, 2)
            self.bb.phases = phases
        return status


def cluster_node(name: str, scenario: Scenario, workcell: Workcell, keys: dict[str, str]) -> ClusterContacts:
    """The clustering of the contacts under `keys` into hypotheses (those localized kept)."""
    return ClusterContacts(
        name,
        skill_params(scenario, "cluster", ClusterParams),
        contacts_key=keys["contacts_key"],
        coverage_key=keys["coverage_key"],
        hypotheses_key=keys["hypotheses_key"],
        labels_key=keys["labels_key"],
        table_z=workcell.table_height,
        rejected_key=keys["rejected_key"],
        members_key=keys.get("members_key", f"{keys['labels_key']}_members"),
        max_height=workcell.max_object_height,
    )


def explore_subtree(
    scenario: Scenario,
    workcell: Workcell,
    hypotheses_key: str | None = None,
    keys: dict | None = None,
    shadows: bool = True,
    resume: bool = False,
    hand_off: bool = False,
    localize: bool = True,
    hop: bool = True,
) -> py_trees.behaviour.Behaviour:
    """Sweep, cluster and localize: contacts -> localized hypotheses on `hypotheses_key`.

    What clear_table (or any task) plugs in to find the objects; the skin must already be
    calibrated. Whole-body: the cane sweeps the table, the contacts become hypotheses, the
    gripper pins them down, and only then do cane-tip passes look into the shadows behind
    them (their footprints and heights known, the tips' raised forearms can pass over the
    short ones), and whatever those find is clustered and localized in turn. End-effector
    only (`sweep.mode: ee_only`): the gripper's lines over the table are the search, then
    the same localization, and the shadow sweep goes back over the stretches the lines left
    between objects. Sim-time budgets are shares of the scenario's robot-time budget.
    `shadows` False stops after the first sweep's hypotheses are localized (clear_table
    looks again once the objects found are gone, and nothing shadows the rest any more).
    `resume` True: a look that goes on from an earlier one's coverage map (under
    `coverage_key`) once the objects it found are gone: only passes (of the cane, or its
    tips) over what that look left unexplored. `hand_off` True: the localizations leave the
    open fingers around the last object they pinned down (clear_table grasps it from there).
    `localize` False: the sweep and the clustering only (clear_table pins each hypothesis down
    just before it grasps it, then clusters again what the objects it found do not explain).
    `hop` False: the cane's passes sweep from both ends and leave what lies between the objects
    they meet to a later look (`SweepTable`).
    """
    k = dict(KEYS if keys is None else keys)
    if hypotheses_key is not None:
        k["hypotheses_key"] = hypotheses_key
    budget = scenario.budget.robot_time_s
    sweep_params = skill_params(scenario, "sweep", SweepParams)
    localize_params = skill_params(scenario, "localize", LocalizeParams)

    def sweep(name: str, phase: str, share: float) -> py_trees.behaviour.Behaviour:
        whole_body = sweep_params.mode == "whole_body"
        kind = SweepTable if whole_body else EndEffectorSweep
        hops = {"hop": hop} if whole_body else {}  # the gripper's straight lines never hop
        behaviour = kind(
            name,
            workcell,
            sweep_params,
            contacts_key=k["contacts_key"],
            coverage_key=k["coverage_key"],
            phase=phase,  # type: ignore[arg-type]
            hypotheses_key=k["hypotheses_key"],
            **hops,
        )
        return PhaseClock(
            name.lower(), SimTimeout(f"{name} Budget", behaviour, budget * share), k["phases_key"]
        )

    def cluster(name: str) -> py_trees.behaviour.Behaviour:
        return cluster_node(name, scenario, workcell, k)

    def pin_down(name: str, share: float) -> py_trees.behaviour.Behaviour:
        behaviour = LocalizeHypotheses(
            name,
            workcell,
            localize_params,
            hypotheses_key=k["hypotheses_key"],
            touches_key=k["touches_key"],
            rejected_key=k["rejected_key"],
            coverage_key=k["coverage_key"],
            hand_off=hand_off,
        )
        return PhaseClock(
            name.lower(), SimTimeout(f"{name} Budget", behaviour, budget * share), k["phases_key"]
        )

    # The first sweep is the cane's (whole body) or the gripper's lines (end-effector only);
    # either way what it found is pinned down before the tips look into what is left.
    first = "cane" if sweep_params.mode == "whole_body" else "all"
    if resume:
        first = "gaps" if sweep_params.mode == "whole_body" else "tips"
    children = [sweep("Sweep", first, 0.25), cluster("Cluster Contacts")]
    if not localize:
        return py_trees.composites.Sequence("Explore", memory=True, children=children)
    children.append(pin_down("Localize", 0.3))
    if shadows:
        children.append(sweep("Shadow Sweep", "tips", 0.06))
    # Contacts that the objects localized do not explain (one clustered in with another
    # object's, or felt in a shadow) are clustered again and pinned down in turn.
    children += [cluster("Cluster New Contacts"), pin_down("Localize New", 0.2)]
    return py_trees.composites.Sequence("Explore", memory=True, children=children)


def build(scenario: Scenario, workcell: Workcell) -> py_trees.behaviour.Behaviour:
    return py_trees.composites.Sequence(
        "Explore Table",
        memory=True,
        children=[
            NoteWorkcell(workcell, KEYS["workcell_key"]),
            CalibrateSkin(),
            explore_subtree(scenario, workcell),
        ],
    )


def evaluate(
    verdict: dict[str, Any], results: dict[str, Any], status: Status
) -> tuple[str, str, dict[str, Any]]:
    """The judge's matching of hypotheses to objects, per object, plus what the plot needs."""
    hypotheses = [h.as_dict() for h in results.get("hypotheses") or []]
    matching = verdict.get("hypotheses") or {"matches": [], "false_positives": []}
    labels = results.get("contact_clusters") or []
    contacts = verdict.get("contacts", [])
    names = [h["name"] for h in hypotheses]
    for i, contact in enumerate(contacts):
        k = labels[i] if i < len(labels) else -1
        contact["cluster"] = int(k)
        contact["hypothesis"] = names[k] if 0 <= k < len(names) else None
    objects = verdict["objects"]
    by_name = {m["object"]: m for m in matching["matches"]}
    for obj in objects:
        obj["match"] = by_name.get(obj["name"], {"found": False})
    found = [o["name"] for o in objects if o["match"].get("found")]
    missed = [o["name"] for o in objects if not o["match"].get("found")]
    coverage = results.get("coverage")
    touches = results.get("probe_touches") or []
    errors = {
        key: [m[key] for m in matching["matches"] if m.get("found") and key in m]
        for key in ("position_error_m", "size_error", "yaw_error_deg", "height_error_m")
    }
    extra = {
        "objects": objects,
        "found": found,
        "missed": missed,
        "false_positives": matching["false_positives"],
        "hypotheses": hypotheses,
        "rejected": list(results.get("rejected") or []),
        "n_contacts": len(contacts),
        "contacts": contacts,
        "probe_touches": [[round(t.point[0], 4), round(t.point[1], 4)] for t in touches],
        "coverage": coverage.as_dict() if coverage is not None else None,
        "workcell": results.get("workcell"),
        "phases_s": results.get("phases") or {},
        "explore": {
            "found": len(found),
            "objects": len(objects),
            "false_positives": len(matching["false_positives"]),
            **{f"{k}_median": (round(float(np.median(v)), 4) if v else None) for k, v in errors.items()},
        },
    }
    if status != Status.SUCCESS:
        return "failure", "", extra
    disturbed = disturbance(objects)
    if disturbed:
        return "failure", disturbed, extra
    if missed:
        return "failure", f"not found: {', '.join(missed)}", extra
    return "success", "", extra


register(
    Task(
        name="explore_table",
        description="sweep, cluster, localize by touch; success when every object is found gently",
        build=build,
        evaluate=evaluate,
        namespace=NAMESPACE,
    )
)

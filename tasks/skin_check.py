"""skin_check: calibrate the skin, sweep the table, and record every contact.

What it is: the first real task and the platform's smoke test. The robot,
knowing only its workcell, calibrates its pads at rest, then sweeps the
stretched arm across the table in cane-like arcs; every touch stops the arm,
is recorded (pad, time, configuration, estimated point), and the sweep passes
over the object and goes on.
Randomized: object positions (and yaw, sizes, masses where the scenario gives
ranges), pad baselines, drift and noise.
Success: the sweep covered every arc without a protective stop, and no object
was knocked over or pushed more than 2 cm. Which objects were felt is reported
(the judge labels each contact with the object it was on: ground truth, in the
report only); an object hidden behind another along the arm can be missed by a
single sweep shape, which is what the explore_table task goes on to fix.
"""

from __future__ import annotations

from typing import Any

import py_trees
from py_trees.common import Status

from skills.calibrate import CalibrateSkin
from skills.sim_timeout import SimTimeout
from skills.sweep import SweepTable
from skills.sweep_plan import SweepParams
from skills.workcell import Workcell
from tasks.gentle import disturbance
from tasks.params import skill_params
from tasks.registry import Task, register
from worlds.scenario import Scenario

NAMESPACE = "/skin_check"


def build(scenario: Scenario, workcell: Workcell) -> py_trees.behaviour.Behaviour:
    sweep_params = skill_params(scenario, "sweep", SweepParams)
    sweep = SweepTable("Sweep Table", workcell, sweep_params, contacts_key=f"{NAMESPACE}/contacts")
    return py_trees.composites.Sequence(
        "Skin Check",
        memory=True,
        children=[
            CalibrateSkin(),
            SimTimeout("Sweep Budget", sweep, duration_s=scenario.budget.robot_time_s * 0.9),
        ],
    )


def evaluate(
    verdict: dict[str, Any], results: dict[str, Any], status: Status
) -> tuple[str, str, dict[str, Any]]:
    """Judge the contacts against the truth (the judge's verdict carries the labels)."""
    contacts = results.get("contacts", [])
    labelled = verdict.get("contacts", [])
    touched = {c["object"] for c in labelled if c["object"] is not None}
    names = [o["name"] for o in verdict["objects"]]
    for obj in verdict["objects"]:
        obj["touched"] = obj["name"] in touched
    extra = {
        "contacts": labelled,
        "n_contacts": len(contacts),
        "touched": sorted(touched),
        "untouched": [n for n in names if n not in touched],
        "objects": verdict["objects"],
    }
    if status != Status.SUCCESS:
        return "failure", "", extra
    disturbed = disturbance(verdict["objects"])
    if disturbed:
        return "failure", disturbed, extra
    return "success", "", extra


register(
    Task(
        name="skin_check",
        description="calibrate, sweep the table, record every contact; success when every object was felt",
        build=build,
        evaluate=evaluate,
        namespace=NAMESPACE,
    )
)

"""Relocalize the target before a retry: a failed grasp may have moved it, so probe it afresh.

A retry from the old estimate meets the object where it stood before the touch that
failed; issue 4's localization, run on that one hypothesis (the other objects still on
the table as known obstacles), finds where it stands now. If the probes find nothing,
the object is gone from there (pushed away or fallen) and retrying it is pointless:
the subtree fails with `GONE`.

Blackboard: reads the target `ObjectEstimate`, exploration's hypotheses and the
per-object results (which objects are cleared); writes the refined target.
"""

from __future__ import annotations

import math

import py_trees
from py_trees.common import Access, Status

from skills.grasp_plan import as_estimate
from skills.hypothesis import Hypothesis
from skills.localize import LocalizeHypotheses, LocalizeParams
from skills.workcell import Workcell

GONE = "nothing there any more"
RETRY_UNCERTAINTY_M = (0.04, 0.04)  # how far a failed grasp may have moved it (two sigma)
MAX_DRIFT_M = 0.15  # an estimate further than this from where the object was found is not believed


class _Keys(py_trees.behaviour.Behaviour):
    def __init__(self, name: str, keys: dict[str, str]) -> None:
        super().__init__(name)
        self.bb = self.attach_blackboard_client(name)
        self.bb.register_key("target", Access.WRITE, remap_to=keys["target_key"])
        self.bb.register_key("probe", Access.WRITE, remap_to=keys["relocalize_key"])


class PrepareRelocalize(_Keys):
    """The target as a hypothesis still to localize, among the objects not cleared yet."""

    def __init__(self, name: str, keys: dict[str, str]) -> None:
        super().__init__(name, keys)
        self.bb.register_key("hypotheses", Access.READ, remap_to=keys["hypotheses_key"])
        self.bb.register_key("results", Access.READ, remap_to=keys["results_key"])

    def update(self) -> Status:
        target = self.bb.target
        results = self.bb.get("results") if self.bb.exists("results") else []
        cleared = {r["hypothesis"] for r in results or [] if r["cleared"]}
        hypotheses = self.bb.get("hypotheses") if self.bb.exists("hypotheses") else []
        others = [h for h in hypotheses or [] if h.name != target.name and h.name not in cleared]
        position = target.center_xy
        first = next((h for h in hypotheses or [] if h.name == target.name), None)
        if first is not None and math.dist(position, first.position) > MAX_DRIFT_M:
            # A failed grasp moves an object a few cm, not across the table: where it was found.
            position = first.position
        guess = Hypothesis(
            name=target.name,
            position=position,
            size=target.size_xy,
            yaw=target.yaw,
            uncertainty=RETRY_UNCERTAINTY_M,
            # Probed round: a turn by the failed grasp changes nothing the grasp needs; a box's
            # yaw it may have changed (`LocalizeParams.round_directions`).
            shape="cylinder" if first is not None and first.shape == "cylinder" else "unknown",
        )
        self.bb.probe = [guess, *others]
        self.feedback_message = f"{target.name} near ({position[0]:.3f}, {position[1]:.3f})"
        return Status.SUCCESS


class AdoptRelocalized(_Keys):
    """The target where the probes found it; FAILURE (`GONE`) if they found nothing."""

    def __init__(self, name: str, keys: dict[str, str], default_height: float) -> None:
        super().__init__(name, keys)
        self.default_height = default_height

    def update(self) -> Status:
        target = self.bb.target
        found = next((h for h in self.bb.get("probe") or [] if h.name == target.name), None)
        if found is None or not found.localized:
            self.feedback_message = GONE
            return Status.FAILURE
        self.bb.target = as_estimate(found, target.name, self.default_height)
        x, y = found.position
        self.feedback_message = f"{target.name} at ({x:.3f}, {y:.3f})"
        return Status.SUCCESS


def relocalize_subtree(
    workcell: Workcell, params: LocalizeParams, keys: dict[str, str]
) -> py_trees.behaviour.Behaviour:
    """Prepare, localize the one hypothesis, adopt it: a Sequence named "Relocalize".

    `keys`: target_key, hypotheses_key, results_key, relocalize_key (scratch list),
    touches_key, rejected_key, coverage_key.
    """
    localize = LocalizeHypotheses(
        "Probe Again",
        workcell,
        params,
        hypotheses_key=keys["relocalize_key"],
        touches_key=keys["touches_key"],
        rejected_key=keys["rejected_key"],
        coverage_key=keys["coverage_key"],
    )
    return py_trees.composites.Sequence(
        "Relocalize",
        memory=True,
        children=[
            PrepareRelocalize("Target To Probe", keys),
            localize,
            AdoptRelocalized("Where It Stands", keys, workcell.max_object_height),
        ],
    )

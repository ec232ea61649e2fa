"""Localize the target just before its grasp, and again before a retry.

clear_table pins each hypothesis the sweep left down just before it grasps it: issue 4's
localization, run on that one hypothesis (the other objects still on the table as
obstacles), leaves the open fingers around it at the grasp height, and the grasp goes on
from there (localizing every hypothesis first, then grasping each, took the arm from one
to the next and back, and down to each one twice). The refined hypothesis replaces the
sweep's; one the probes did not find is dropped (`NOT_FOUND`).

A retry from the old estimate meets the object where it stood before the touch that
failed; the same localization finds where it stands now. If the probes find nothing,
the object is gone from there (pushed away or fallen) and retrying it is pointless:
the subtree fails with `GONE`.

Blackboard: reads the target `ObjectEstimate`, exploration's hypotheses and the
per-object results (which objects are cleared); writes the refined target (and, the
first time, the refined hypothesis).
"""

from __future__ import annotations

import math

import py_trees
from py_trees.common import Access, Status

from skills.grasp_plan import as_estimate
from skills.hypothesis import Hypothesis
from skills.localize import LocalizeHypotheses, LocalizeParams
from skills.localize.outline import explained_at
from skills.workcell import Workcell

GONE = "nothing there any more"
NOT_FOUND = "not found where the sweep felt it"
BLOCKED = "an object not found yet stood in the way of its probes"
RETRY_UNCERTAINTY_M = (0.04, 0.04)  # how far a failed grasp may have moved it (two sigma)
MAX_DRIFT_M = 0.15  # an estimate further than this from where the object was found is not believed


class _Keys(py_trees.behaviour.Behaviour):
    def __init__(self, name: str, keys: dict[str, str]) -> None:
        super().__init__(name)
        self.bb = self.attach_blackboard_client(name)
        self.bb.register_key("target", Access.WRITE, remap_to=keys["target_key"])
        self.bb.register_key("probe", Access.WRITE, remap_to=keys["relocalize_key"])


class PrepareRelocalize(_Keys):
    """The target as a hypothesis still to localize, among the objects not cleared yet.

    `first`: the sweep's hypothesis itself; else a guess around the last estimate.
    """

    def __init__(self, name: str, keys: dict[str, str], first: bool = False) -> None:
        super().__init__(name, keys)
        self.first = first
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
        if self.first and first is not None:
            self.bb.probe = [first, *others]
            self.feedback_message = f"{target.name} as the sweep left it"
            return Status.SUCCESS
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
    """The target where the probes found it; FAILURE (`GONE`) if they found nothing.

    `first`: the refined hypothesis replaces the sweep's (FAILURE `NOT_FOUND`: dropped), and
    the sweep's others centred within its outline (`duplicate_m` beyond) are that object too:
    dropped (seed 8: two of the can's, one left standing in the way of its grasp).
    """

    def __init__(
        self,
        name: str,
        keys: dict[str, str],
        default_height: float,
        first: bool = False,
        duplicate_m: float = 0.02,
    ) -> None:
        super().__init__(name, keys)
        self.default_height = default_height
        self.first = first
        self.duplicate_m = duplicate_m
        if first:
            self.bb.register_key("hypotheses", Access.WRITE, remap_to=keys["hypotheses_key"])

    def update(self) -> Status:
        target = self.bb.target
        found = next((h for h in self.bb.get("probe") or [] if h.name == target.name), None)
        if self.first:
            others = [
                h
                for h in self.bb.get("hypotheses") or []
                if h.name != target.name
                and not (found and not h.localized and explained_at(h.position, [found], self.duplicate_m))
            ]
            # Not localized but kept: the probes were stopped by something else (`BLOCKED`).
            self.bb.hypotheses = sorted([*others, found] if found else others, key=lambda h: h.name)
        if found is None or not found.localized:
            self.feedback_message = (BLOCKED if found else NOT_FOUND) if self.first else GONE
            return Status.FAILURE
        self.bb.target = as_estimate(found, target.name, self.default_height)
        x, y = found.position
        self.feedback_message = f"{target.name} at ({x:.3f}, {y:.3f})"
        return Status.SUCCESS


FOUND_IT = "Found It"
WHERE_IT_STANDS = "Where It Stands"


def relocalize_subtree(
    workcell: Workcell, params: LocalizeParams, keys: dict[str, str], first: bool = False
) -> py_trees.behaviour.Behaviour:
    """Prepare, localize the one hypothesis, adopt it: a Sequence named "Relocalize", or
    with `first` "Localize Target" (its probes hand the open fingers on to the grasp).

    `keys`: target_key, hypotheses_key, results_key, relocalize_key (scratch list),
    touches_key, rejected_key, coverage_key, and with `first` contacts_key (the look's
    contacts, which its cane-tip landings stopped on something add to).
    """
    localize = LocalizeHypotheses(
        "Localize" if first else "Probe Again",
        workcell,
        params,
        hypotheses_key=keys["relocalize_key"],
        touches_key=keys["touches_key"],
        rejected_key=keys["rejected_key"],
        coverage_key=keys["coverage_key"],
        hand_off=first,
        first_only=True,
        contacts_key=keys.get("contacts_key") if first else None,
    )
    return py_trees.composites.Sequence(
        "Localize Target" if first else "Relocalize",
        memory=True,
        children=[
            PrepareRelocalize("Target To Probe", keys, first),
            localize,
            AdoptRelocalized(
                FOUND_IT if first else WHERE_IT_STANDS,
                keys,
                workcell.max_object_height,
                first,
                params.duplicate_m,
            ),
        ],
    )

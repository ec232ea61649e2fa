"""Contacts become object hypotheses: where could the object each contact felt stand?

A contact says an object touched the pad somewhere on its leading surface (its
candidate points), on the outer side of the pad's surface there. So the
object's *centre* lies a little beyond one of those points along the surface
normal: between the narrowest and the widest object's half-width of the size
class. That is a contact's *support*: a strip of possible centres, long where the
pad was long. Where the supports of several contacts overlap, one object explains
them all.

Negative evidence counts too: a cell the sweeps passed over freely (coverage)
cannot hold an object's centre, so it is removed from every support. A pad blip
(a contact with no object) is swept over by the very next pass and leaves no
support: it never becomes a hypothesis.

The clustering itself is scikit-learn's: the cells with support, weighted by how
many contacts agree there, are clustered with DBSCAN or mean-shift
(`ClusterParams.method`; `bench/explore.py --clustering` measures both), and
each contact joins the cluster its support overlaps most. A cluster becomes a
`Hypothesis`: the centre of its best-agreed cells, an oriented footprint from
the touch points and the spread of the possible centres, a height where a pad
landed on it from above, and a confidence from how many contacts agree, from how
many directions.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

import numpy as np
import py_trees
from py_trees.common import Access, Status
from pydantic import BaseModel, ConfigDict, Field
from sklearn.cluster import DBSCAN, MeanShift

from skills.contact import Contact
from skills.hypothesis import Hypothesis


class ClusterParams(BaseModel):
    """Clustering settings (scenario: `skills: {cluster: {...}}`)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    method: Literal["dbscan", "meanshift"] = "dbscan"
    cell_m: float = Field(0.01, gt=0.0)  # grid of possible centres
    min_half_width: float = Field(0.02, gt=0.0)  # the size class, as half-widths (m)
    max_half_width: float = Field(0.06, gt=0.0)
    tolerance_m: float = Field(0.015, ge=0.0)  # stopping overshoot and pad compression (m)
    dbscan_eps_m: float = Field(0.015, gt=0.0)
    meanshift_bandwidth_m: float = Field(0.04, gt=0.0)
    min_cells: int = Field(3, ge=1)  # fewer possible centres than this is no object
    merge_m: float = Field(0.08, ge=0.0)  # hypotheses closer than this are one object


def region_grid(region_x: tuple[float, float], region_y: tuple[float, float], cell: float) -> np.ndarray:
    """Cell centres (n, 2) over the region where object centres may be."""
    xs = np.arange(region_x[0] + cell / 2, region_x[1], cell)
    ys = np.arange(region_y[0] + cell / 2, region_y[1], cell)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    return np.stack([gx.ravel(), gy.ravel()], axis=1)


def support(contact: Contact, cells: np.ndarray, params: ClusterParams) -> np.ndarray:
    """Which cells could hold the centre of the object this contact touched (bool, per cell)."""
    points = contact.candidate_points()[:, :2]
    normals = contact.candidate_normals()[:, :2]
    length = np.linalg.norm(normals, axis=1)
    flat = length > 0.3  # a surface facing sideways: the centre lies beyond it
    out = np.zeros(len(cells), dtype=bool)
    lo, hi, tol = params.min_half_width, params.max_half_width, params.tolerance_m
    box_lo = points.min(axis=0) - hi - tol
    box_hi = points.max(axis=0) + hi + tol
    near = np.all((cells >= box_lo) & (cells <= box_hi), axis=1)
    if not near.any():
        return out
    p = cells[near]
    best = np.full(len(p), np.inf)
    if flat.any():
        u = normals[flat] / length[flat, None]
        a = points[flat] + lo * u
        rel = p[:, None, :] - a[None, :, :]
        t = np.clip(np.einsum("nkd,kd->nk", rel, u), 0.0, hi - lo)
        d = np.linalg.norm(rel - t[:, :, None] * u[None, :, :], axis=2)
        best = np.minimum(best, d.min(axis=1))
    if (~flat).any():  # pressed from above: the centre is under the pad, within a half-width
        d = np.linalg.norm(p[:, None, :] - points[~flat][None, :, :], axis=2) - hi
        best = np.minimum(best, np.maximum(d, 0.0).min(axis=1))
    out[np.flatnonzero(near)] = best <= tol
    return out


def _clusters(cells: np.ndarray, weight: np.ndarray, params: ClusterParams) -> np.ndarray:
    """Cluster label per supported cell (-1: none), by the configured method."""
    if params.method == "dbscan":
        model = DBSCAN(eps=params.dbscan_eps_m, min_samples=max(1, params.min_cells))
        return model.fit(cells, sample_weight=weight).labels_
    # Mean-shift has no weights: repeat each cell by its weight.
    reps = np.repeat(np.arange(len(cells)), np.maximum(weight.astype(int), 1))
    model = MeanShift(bandwidth=params.meanshift_bandwidth_m, bin_seeding=True, cluster_all=True)
    labels = model.fit(cells[reps]).labels_
    out = np.full(len(cells), -1)
    for k in range(len(cells)):
        out[k] = np.bincount(labels[reps == k]).argmax()
    return out


def cluster_contacts(
    contacts: Sequence[Contact],
    cells: np.ndarray,
    free: np.ndarray | None = None,
    params: ClusterParams | None = None,
    table_z: float = 0.0,
    apart: Sequence[Sequence[int]] = (),
) -> tuple[list[Hypothesis], list[int]]:
    """Object hypotheses from contacts, and each contact's hypothesis index (-1: noise).

    Args:
        contacts: what the sweeps felt.
        cells: (n, 2) grid of possible object centres (the region).
        free: (n,) cells the sweeps passed over freely; None when unknown.
        params: settings.
        table_z: the table's height (heights are reported above it).
        apart: groups of contact indices that must not share a hypothesis (the robot probed
            them as one object and found none there: they touched different ones).
    """
    params = params or ClusterParams()
    free = np.zeros(len(cells), dtype=bool) if free is None else np.asarray(free, dtype=bool)
    if not contacts:
        return [], []
    masks = np.array([support(c, cells, params) & ~free for c in contacts])
    votes = masks.sum(axis=0)
    # Each contact keeps only its best-agreed part: where most other contacts agree with it.
    best = np.zeros_like(masks)
    for i, m in enumerate(masks):
        if m.any():
            best[i] = m & (votes == votes[m].max())
    keep = best.any(axis=0)
    if not keep.any():
        return [], [-1] * len(contacts)
    labels = np.full(len(cells), -1)
    labels[keep] = _clusters(cells[keep], votes[keep].astype(float) ** 2, params)
    assignment = []
    for i in range(len(contacts)):
        ids = labels[best[i] & (labels >= 0)]
        assignment.append(int(np.bincount(ids).argmax()) if len(ids) else -1)
    # A contact whose best-agreed cells the clustering left as noise, though it has a support
    # of its own, is regrouped with the others by what they can share.
    loose = [i for i, k in enumerate(assignment) if k < 0 and masks[i].sum() >= params.min_cells]
    if loose:
        top = max(assignment) + 1 if assignment else 0
        for i in loose:
            assignment[i] = top  # one more cluster, split by consistency below
    rivals = {i: k for k, group in enumerate(apart) for i in group}
    hypotheses, final = _hypotheses(contacts, cells, masks, assignment, params, table_z, rivals)
    return hypotheses, final


def _hypotheses(contacts, cells, masks, assignment, params, table_z, rivals):
    """One hypothesis per cluster that contacts joined; near ones merged (never rivals)."""
    groups: dict[int, list[int]] = {}
    for i, k in enumerate(assignment):
        if k >= 0:
            groups.setdefault(k, []).append(i)
    raw = []
    for cluster in groups.values():
        # Contacts whose possible centres do not overlap cannot have touched one object.
        for members in _consistent(cluster, masks, params.min_cells, rivals):
            common = np.logical_and.reduce(masks[members])
            if common.sum() < params.min_cells:  # no single place explains them all: the best-agreed one
                region = masks[members].sum(axis=0)
                common = region == region.max()
            if common.sum() < params.min_cells:
                continue
            raw.append((members, common))
    # Merge hypotheses whose centres are closer than an object could be to another.
    merged: list[tuple[list[int], np.ndarray]] = []
    for members, common in sorted(raw, key=lambda r: -len(r[0])):
        centre = cells[common].mean(axis=0)
        for j, (m2, c2) in enumerate(merged):
            if _rivals(m2, members, rivals):
                continue
            if np.linalg.norm(cells[c2].mean(axis=0) - centre) < params.merge_m:
                both = c2 & common
                merged[j] = (m2 + members, both if both.sum() >= params.min_cells else c2 | common)
                break
        else:
            merged.append((list(members), common))
    hypotheses, final = [], [-1] * len(contacts)
    for k, (members, common) in enumerate(merged):
        for i in members:
            final[i] = k
        hypotheses.append(_describe(k, [contacts[i] for i in members], cells[common], params, table_z))
    return hypotheses, final


def _rivals(a: list[int], b: list[int], rivals: dict[int, int]) -> bool:
    """Whether two groups of contacts hold two known to have touched different objects."""
    mine = {rivals[i] for i in a if i in rivals}
    return any(rivals.get(i) in mine for i in b)


def _consistent(
    members: list[int], masks: np.ndarray, min_cells: int, rivals: dict[int, int] | None = None
) -> list[list[int]]:
    """Split contacts into groups that one object can explain: a common region of possible centres.

    The most telling contacts (the smallest supports) first; each joins the first group it
    still shares at least `min_cells` possible centres with and holds none of its rivals,
    or starts a new one.
    """
    rivals = rivals or {}
    groups: list[tuple[list[int], np.ndarray]] = []
    for i in sorted(members, key=lambda i: int(masks[i].sum())):
        for k, (group, common) in enumerate(groups):
            if _rivals(group, [i], rivals):
                continue
            both = common & masks[i]
            if both.sum() >= min_cells:
                groups[k] = ([*group, i], both)
                break
        else:
            groups.append(([i], masks[i].copy()))
    return [group for group, _ in groups]


def _touch_points(contacts: list[Contact], centre: np.ndarray, params: ClusterParams) -> np.ndarray:
    """Per contact, the candidate point most consistent with an object at `centre`."""
    out = []
    for c in contacts:
        pts = c.candidate_points()
        d = np.linalg.norm(pts[:, :2] - centre[None, :], axis=1)
        target = 0.5 * (params.min_half_width + params.max_half_width)
        out.append(pts[int(np.argmin(np.abs(d - target)))])
    return np.array(out)


def _describe(
    index: int, contacts: list[Contact], centres: np.ndarray, params: ClusterParams, table_z: float
) -> Hypothesis:
    """Position, oriented footprint, height and confidence of one cluster."""
    centre = centres.mean(axis=0)
    touches = _touch_points(contacts, centre, params)
    # The footprint: the possible centres' spread plus the object around them, from the touches.
    spread = centres - centre
    cov = np.cov(spread.T) if len(spread) > 2 else np.eye(2) * 1e-4
    evals, evecs = np.linalg.eigh(cov)
    major = evecs[:, 1]
    yaw = math.atan2(major[1], major[0])
    axes = np.stack([major, evecs[:, 0]])
    reach = np.abs((touches[:, :2] - centre) @ axes.T).max(axis=0) if len(touches) else np.zeros(2)
    half = np.clip(reach, params.min_half_width, params.max_half_width)
    size = (float(2 * half[0]), float(2 * half[1]))
    uncertainty = tuple(float(2 * math.sqrt(max(v, 0.0))) for v in evals[::-1])
    directions = {
        (round(c.direction[0], 1), round(c.direction[1], 1), round(c.direction[2], 1)) for c in contacts
    }
    tops = [c.point[2] for c in contacts if c.source == "lower"]
    height = float(max(tops) - table_z) if tops else None
    lowest_side = [min(p[2] for p in c.candidate_points()) - table_z for c in contacts if c.source != "lower"]
    n = len(contacts)
    confidence = 1.0 - math.exp(-0.6 * n) * (0.7 if len(directions) > 1 else 1.0)
    confidence *= 1.0 / (1.0 + max(uncertainty) / 0.05)
    return Hypothesis(
        name=f"h{index}",
        position=(float(centre[0]), float(centre[1])),
        size=size,
        yaw=yaw,
        height=height,
        min_height=float(max(lowest_side)) if lowest_side else None,
        confidence=float(min(max(confidence, 0.0), 1.0)),
        n_contacts=n,
        uncertainty=uncertainty,
        axis=(float(major[0]), float(major[1])),
    )


class ClusterContacts(py_trees.behaviour.Behaviour):
    """Turn the contacts felt so far into hypotheses (the sweep's coverage as negative evidence).

    Reads: `contacts_key` (list[Contact]), `coverage_key` (CoverageMap), and the hypotheses
    already on `hypotheses_key`: localized ones are kept, and contacts they explain (within
    `explained_m` of their footprint, by default the stop's tolerance) are not clustered
    again; one pinned by a side at most (`Hypothesis.explains` False) explains none, and is
    replaced by what its contacts become, if anything. `rejected_key`: names of
    hypotheses probing found nothing at; their contacts touched different objects (they
    are not grouped together again), or, a lone contact, nothing worth probing again.
    Writes: `hypotheses_key` (list[Hypothesis]), `labels_key` (cluster index per contact, -1 noise),
    `members_key` (which contacts each hypothesis came from, and what rejections taught).
    Names are never reused, so a rejected name means one group of contacts.
    """

    def __init__(
        self,
        name: str,
        params: ClusterParams | None = None,
        contacts_key: str = "/explore/contacts",
        coverage_key: str = "/explore/coverage",
        hypotheses_key: str = "/explore/hypotheses",
        labels_key: str = "/explore/contact_clusters",
        table_z: float = 0.0,
        explained_m: float | None = None,
        rejected_key: str = "/explore/rejected",
        members_key: str | None = None,
        max_height: float | None = None,
    ) -> None:
        super().__init__(name)
        self.params = params or ClusterParams()
        self.table_z = table_z
        # A pad that touched an outline stopped on it or a little into it, never further off
        # than its overshoot and compression: 2 cm off, another object stood there (seed 203).
        self.explained_m = self.params.tolerance_m if explained_m is None else explained_m
        self.max_height = max_height  # a touch entirely above the tallest object's top is no object
        self.bb = self.attach_blackboard_client(name)
        self.bb.register_key("contacts", Access.READ, remap_to=contacts_key)
        self.bb.register_key("coverage", Access.READ, remap_to=coverage_key)
        self.bb.register_key("hypotheses", Access.WRITE, remap_to=hypotheses_key)
        self.bb.register_key("labels", Access.WRITE, remap_to=labels_key)
        self.bb.register_key("rejected", Access.READ, remap_to=rejected_key)
        self.bb.register_key("members", Access.WRITE, remap_to=members_key or f"{labels_key}_members")

    def update(self) -> Status:
        contacts = list(self.bb.get("contacts") or []) if self.bb.exists("contacts") else []
        known = list(self.bb.get("hypotheses") or []) if self.bb.exists("hypotheses") else []
        kept = [h for h in known if h.explains]
        unsure = [h for h in known if h.localized and not h.explains]
        coverage = self.bb.get("coverage") if self.bb.exists("coverage") else None
        if coverage is None:
            self.feedback_message = "no coverage map: nothing swept"
            self.bb.hypotheses, self.bb.labels = kept, [-1] * len(contacts)
            return Status.SUCCESS
        cells = np.stack([coverage.x, coverage.y], axis=1)
        memory = self._learn()
        dropped = set(memory["dropped"])
        fresh = [
            i
            for i, c in enumerate(contacts)
            if i not in dropped
            and not self._too_high(c)
            and not any(_explains(h, c, self.explained_m) for h in kept)
        ]
        where = {i: j for j, i in enumerate(fresh)}
        apart = [[where[i] for i in group if i in where] for group in memory["apart"]]
        hypotheses, assignment = cluster_contacts(
            [contacts[i] for i in fresh],
            cells,
            coverage.free,
            self.params,
            self.table_z,
            [group for group in apart if len(group) > 1],
        )
        used = {h.name for h in kept} | set(memory["used"])
        renamed = []
        n = 0
        for h in hypotheses:
            while f"h{n}" in used:
                n += 1
            renamed.append(h.with_(name=f"h{n}"))
            used.add(f"h{n}")
        labels = [-1] * len(contacts)
        names = [h.name for h in kept] + [h.name for h in renamed]
        for i, c in enumerate(contacts):
            for k, h in enumerate(kept):
                if _explains(h, c, self.explained_m):
                    labels[i] = k
        for j, i in enumerate(fresh):
            if assignment[j] >= 0:
                labels[i] = len(kept) + assignment[j]
        groups = {
            h.name: [i for j, i in enumerate(fresh) if assignment[j] == k] for k, h in enumerate(renamed)
        }
        # Probed but pinned by one side at most: its contacts were clustered again; it stays
        # only if they went into no new hypothesis (nothing better stands for that object).
        taken = {i for j, i in enumerate(fresh) if assignment[j] >= 0}
        stays = [h for h in unsure if not set(memory["groups"].get(h.name, ())) & taken]
        memory["groups"] = {**memory["groups"], **groups}
        memory["used"] = sorted(used)
        self.bb.members = memory
        self.bb.hypotheses = kept + renamed + stays
        self.bb.labels = labels
        listed = ", ".join(names)
        self.feedback_message = f"{len(renamed)} new from {len(fresh)} contacts, {len(kept)} known: {listed}"
        return Status.SUCCESS

    def _too_high(self, contact: Contact) -> bool:
        if self.max_height is None:
            return False
        lowest = float(contact.candidate_points()[:, 2].min())
        return lowest > self.table_z + self.max_height + 0.02

    def _learn(self) -> dict:
        """What earlier passes left (their groups) and what probing them taught (rejections)."""
        memory = self.bb.get("members") if self.bb.exists("members") else None
        memory = dict(memory or {"groups": {}, "apart": [], "dropped": [], "used": [], "learnt": []})
        rejected = list(self.bb.get("rejected") or []) if self.bb.exists("rejected") else []
        for name in rejected:
            if name in memory["learnt"] or name not in memory["groups"]:
                continue
            group = memory["groups"][name]
            if len(group) > 1:
                memory["apart"] = [*memory["apart"], list(group)]
            else:
                memory["dropped"] = [*memory["dropped"], *group]
            memory["learnt"] = [*memory["learnt"], name]
        return memory


def _explains(h: Hypothesis, contact: Contact, margin: float) -> bool:
    """Whether a localized hypothesis accounts for a contact: a candidate point on its outline."""
    pts = contact.candidate_points()[:, :2] - np.asarray(h.position)
    c, s = math.cos(h.yaw), math.sin(h.yaw)
    local = np.abs(pts @ np.array([[c, -s], [s, c]]))
    half = np.asarray(h.size) / 2
    outside = np.linalg.norm(np.maximum(local - half, 0.0), axis=1)
    return bool(outside.min() <= margin)

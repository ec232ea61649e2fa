"""Which part of the table the sweeps have felt: a grid of possible object centres.

A cell of the region is *covered* when a low pad has passed over it freely: an
object of the size class standing there (centre in the cell, half-width at least
`object_min_half_width`, top above `min_object_height`) would have been met.
A sweep that stops on a touch covers only the stretch it travelled. Cells close
to a felt contact point are *explained* by that contact's object. What is
neither is *unexplored*: the sweep plans its next cane-tip pass over the largest
unexplored stretch within the reach of one tip shape, and marks those cells as
tried for that shape, so that a pass blocked again by an object does not repeat.

Everything here comes from the robot's own joint angles and its model: no truth.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from skills.sweep_plan import (
    LANDING_REACH_M,
    ArmShape,
    SweepParams,
    footprint,
    heading,
    object_reach,
    pad_samples,
    pan_for,
    pose_footprint,
)
from skills.workcell import Workcell

FREE_MARGIN_M = 0.015  # stopping overshoot and pad compression: a touched object's centre may be this near
PASS_OVERHEAD_S = 5.0  # a pass's move over, landing and rise, about
SPLIT_RAD = 0.12  # unexplored cells further apart than this in angle get separate passes
MIN_FREE_STRETCH_RAD = math.radians(4.0)  # a shorter stretch over free ground is not worth a stop and start


@dataclass(frozen=True)
class PassPlan:
    """A cane-tip pass: the shape, the headings to sweep from and to, and the cells it is for."""

    shape: ArmShape
    heading_from: float
    heading_to: float
    cells: np.ndarray  # indices into the grid
    needed: np.ndarray  # per cell, the heading that puts it under the shape's low pads

    @property
    def n_cells(self) -> int:
        return len(self.cells)

    def cells_within(self, a: float, b: float, margin: float) -> int:
        """How many of its cells a sweep over headings a..b would pass over."""
        lo, hi = sorted((a, b))
        return int(np.count_nonzero((self.needed >= lo - margin) & (self.needed <= hi + margin)))


class CoverageMap:
    """Cells of the region (possible object centres) and what the sweeps know of each."""

    def __init__(self, workcell: Workcell, params: SweepParams, pads: tuple[int, ...] = tuple(range(11))):
        self.params = params
        self.pads = pads
        self.reach = object_reach(workcell)
        c = params.cell_m
        xs = np.arange(workcell.region_x[0] + c / 2, workcell.region_x[1], c)
        ys = np.arange(workcell.region_y[0] + c / 2, workcell.region_y[1], c)
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        self.nx, self.ny = len(xs), len(ys)
        self.x, self.y = gx.ravel(), gy.ravel()
        self.r = np.hypot(self.x, self.y)
        self.phi = np.arctan2(self.y, self.x)
        n = len(self.x)
        self.covered = np.zeros(n, dtype=bool)
        self.free = np.zeros(n, dtype=bool)  # certainly no object centre: covered with a safety margin
        self.explained = np.zeros(n, dtype=bool)
        self.tried: dict[str, np.ndarray] = {}

    # -- what the sweeps did ---------------------------------------------------------------------
    def _footprint(self, shape: ArmShape, strict: bool = False):
        p = self.params
        grow = max(0.0, p.object_min_half_width - FREE_MARGIN_M) if strict else p.object_min_half_width
        return footprint(shape, p.min_object_height, grow, self.pads)

    def _reach(
        self, shape: ArmShape, strict: bool = False, cells: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Per cell (all, or those indexed) and disc: whether the disc's ring reaches the cell's
        radius, and the angular half-span."""
        return self._ring(self._footprint(shape, strict), cells)

    def _ring(self, fp, cells: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """`_reach` for any footprint (a shape's low discs, or its raised ones)."""
        r = (self.r if cells is None else self.r[cells])[:, None]
        rho, w = fp.rho[None, :], fp.width[None, :]
        ok = np.abs(r - rho) <= w
        cos = np.clip((r * r + rho * rho - w * w) / (2 * r * np.maximum(rho, 1e-6)), -1.0, 1.0)
        return ok, np.where(ok, np.arccos(cos), -1.0)

    def _mark(self, hit: np.ndarray, strict: bool) -> int:
        """Strict: the cells are free (no object centre there at all); else covered. The newly covered."""
        if strict:
            self.free |= hit
            return 0
        new = int((hit & ~self.covered).sum())
        self.covered |= hit
        return new

    def mark_sweep(self, shape: ArmShape, pan_a: float, pan_b: float) -> int:
        """Cover what the shape's low discs passed over while the base turned from pan_a to pan_b.

        Only the cells not marked yet are measured: a marked one stays so.
        """
        new = 0
        for strict in (False, True):
            fp = self._footprint(shape, strict)
            if len(fp.rho) == 0:
                return 0
            cells = np.flatnonzero(~(self.free if strict else self.covered))
            hit = np.zeros(len(self.x), dtype=bool)
            hit[cells] = self._swept(fp, cells, heading(pan_a), heading(pan_b))
            new += self._mark(hit, strict)
        return new

    def _swept(self, fp, cells: np.ndarray, heading_a: float, heading_b: float) -> np.ndarray:
        """Per cell (indexed): whether a disc of fp passes over it while the heading turns a..b."""
        lo, hi = sorted((heading_a, heading_b))
        ok, half = self._ring(fp, cells)
        rel = np.remainder(self.phi[cells, None] - fp.phi[None, :] - lo + math.pi, math.tau) - math.pi
        return (ok & (rel >= -half) & (rel <= (hi - lo) + half)).any(axis=1)

    def mark_reaches(self, shapes: list[ArmShape], pan: float) -> int:
        """Cover what the shapes' low discs passed over at one pan (a reach changed, the base still).

        `shapes` are samples of the travelled stretch, closer than the discs are wide. A cell
        marked already, or hit by an earlier sample, stays so: only the others are measured.
        """
        new = 0
        for strict in (False, True):
            marked = self.free if strict else self.covered
            hit = np.zeros(len(self.x), dtype=bool)
            for shape in shapes:
                fp = self._footprint(shape, strict)
                if len(fp.rho) == 0:
                    continue
                cells = np.flatnonzero(~(marked | hit))
                hit[cells] = self.near_discs(cells, fp, heading(pan)).any(axis=1)
            new += self._mark(hit, strict)
        return new

    def near_discs(self, cells: np.ndarray, fp, head: float) -> np.ndarray:
        """(cells, discs): whether each cell's centre lies in each disc of fp turned to `head`.

        The distance is `np.linalg.norm` of the difference, written out on the two
        coordinates (the same sum of the same squares, without the third axis).
        """
        angle = fp.phi + head
        dx = self.x[cells][:, None] - fp.rho * np.cos(angle)
        dy = self.y[cells][:, None] - fp.rho * np.sin(angle)
        return np.sqrt(dx * dx + dy * dy) <= fp.width

    def mark_band(self, start: np.ndarray, stop: np.ndarray, half_width: float) -> int:
        """Cover what a tool's straight front passed over: from start to stop (x, y), half_width across.

        An object of the size class centred less than its half-width beyond the front, or
        beside the front's ends, would have been met (less the stopping margin where certain).
        """
        start, stop = np.asarray(start, float)[:2], np.asarray(stop, float)[:2]
        d = stop - start
        length = float(np.linalg.norm(d))
        if length < 1e-6:
            return 0
        d /= length
        rel = np.stack([self.x - start[0], self.y - start[1]], axis=1)
        along, across = rel @ d, np.abs(rel @ np.array([-d[1], d[0]]))
        new = 0
        for strict in (False, True):
            r = self.params.object_min_half_width
            grow = max(0.0, r - FREE_MARGIN_M) if strict else r
            hit = (along >= 0.0) & (along <= length + grow) & (across <= half_width + grow)
            new += self._mark(hit, strict)
        return new

    def explain(self, points: list[tuple[float, float, float]]) -> None:
        """Cells this close to a felt point belong to the object felt there."""
        if self.params.explained_m <= 0:
            return
        for x, y, _ in points:
            self.explained |= np.hypot(self.x - x, self.y - y) <= self.params.explained_m

    def landing_clear(
        self, shape: ArmShape, pan: float, points: np.ndarray, distance: float, max_height: float
    ) -> bool:
        """Whether the shape lowered at `pan` keeps its pads `distance` clear of objects felt.

        `points` (k, 3): where objects stand, z their top above the table (inf where unknown);
        a pad whose bottom stays above a top by `distance` may pass over it.
        """
        if len(points) == 0:
            return True
        return self._clear(
            footprint(shape, max_height, 0.0, self.pads, inset=False), heading(pan), points, distance
        )

    def landing_free(self, shape: ArmShape, pan: float, max_height: float, reach_m: float) -> bool:
        """Whether the sweeps have shown the ground under the shape lowered at `pan` free.

        Every possible object centre within `reach_m` (the size class's largest half-extent) of
        a pad that ends below the tallest top must be covered; ground outside the region holds
        no object. There the arm may come down briskly: nothing can stand under it.
        """
        fp = footprint(shape, max_height, reach_m, self.pads, inset=False)
        return self._free_under(fp, np.flatnonzero(~self.covered), pan)

    def free_descent(self, q_from: np.ndarray, q_to: np.ndarray, max_height: float, reach_m: float) -> float:
        """How far (0 to 1) along the joint line q_from to q_to (a lowering, the base still)
        `landing_free` holds at every pose: no pad below the tallest top within `reach_m` of
        ground the sweeps have not shown free.

        Down to there the arm may come briskly, as it moves above everything: nothing it could
        meet stands under the pads low enough to meet it. Poses are tested a centimetre of pad
        travel apart, from the top; the first one that fails ends the free part.
        """
        uncovered = np.flatnonzero(~self.covered)
        if len(uncovered) == 0:
            return 1.0
        ends = [np.vstack([points for _, points, _, _ in pad_samples(q)]) for q in (q_from, q_to)]
        travel = float(np.max(np.linalg.norm(ends[1] - ends[0], axis=1)))
        tree = self._tree(uncovered)
        free = 0.0
        for s in np.linspace(0.0, 1.0, max(2, math.ceil(travel / 0.01) + 1)):
            q = q_from + s * (q_to - q_from)
            fp = pose_footprint(q, max_height, reach_m, self.pads, inset=False)
            if not self._free_at(fp, uncovered, tree, float(q[0])):
                break
            free = float(s)
        return free

    def _free_under(self, fp, uncovered: np.ndarray, pan: float) -> bool:
        """No cell not covered (only these can spoil it) lies in a disc of fp at `pan`."""
        return not self.near_discs(uncovered, fp, heading(pan)).any()

    def _tree(self, cells: np.ndarray) -> cKDTree:
        """A k-d tree of the cells' centres, for `_free_at`."""
        return cKDTree(np.stack([self.x[cells], self.y[cells]], axis=1))

    def _free_at(self, fp, uncovered: np.ndarray, tree: cKDTree, pan: float) -> bool:
        """`_free_under`, asking a k-d tree of the uncovered cells for each disc's nearest.

        A sweep's free stretches test its every half degree (about 150 headings) against every
        uncovered cell and disc: tested all against all, a tenth of an episode's CPU (seed 7,
        under cProfile). A disc whose nearest cell is within a hair of it gets `near_discs`'s
        exact test: on that cell first (almost always decisive), on all if it lies in the hair.
        """
        if len(uncovered) == 0:
            return True
        angle = fp.phi + heading(pan)
        cx, cy = fp.rho * np.cos(angle), fp.rho * np.sin(angle)
        hair = 1e-9
        bound = float(fp.width.max()) + hair
        dist, nearest = tree.query(np.stack([cx, cy], axis=1), distance_upper_bound=bound)

        def in_disc(k: int, cells: np.ndarray) -> bool:
            dx, dy = self.x[cells] - cx[k], self.y[cells] - cy[k]
            return bool((np.sqrt(dx * dx + dy * dy) <= fp.width[k]).any())

        for k in np.flatnonzero(dist <= fp.width + hair):
            if in_disc(k, uncovered[[nearest[k]]]) or in_disc(k, uncovered):
                return False
        return True

    def free_stretches(
        self, shape: ArmShape, pan_a: float, pan_b: float, max_height: float, reach_m: float, min_free: float
    ) -> list[tuple[float, bool]]:
        """The sweep from pan_a to pan_b cut where the ground under it turns free or not.

        (end pan, free) per stretch, in order. Free: at every pan of the stretch, sampled
        every half degree, `landing_free` holds (nothing can stand within `reach_m` of a low
        pad): there the arm may swing briskly. A free stretch shorter than `min_free` (rad) is
        not worth the stop and start and sweeps at the gentle pace with its neighbours.
        """
        n = max(2, math.ceil(abs(pan_b - pan_a) / math.radians(0.5)) + 1)
        pans = np.linspace(pan_a, pan_b, n)
        fp = footprint(shape, max_height, reach_m, self.pads, inset=False)
        uncovered = np.flatnonzero(~self.covered)
        tree = self._tree(uncovered)
        at = [self._free_at(fp, uncovered, tree, float(pan)) for pan in pans]
        free = [a and b for a, b in itertools.pairwise(at)]  # per step between samples
        stretches: list[tuple[float, bool]] = []
        k = 0
        for is_free, group in itertools.groupby(free):
            k += len(list(group))
            end = float(pans[k])
            if is_free and abs(end - (stretches[-1][0] if stretches else pan_a)) < min_free:
                is_free = False
            if stretches and stretches[-1][1] == is_free:
                stretches[-1] = (end, is_free)
            else:
                stretches.append((end, is_free))
        return stretches

    @staticmethod
    def _clear(fp, head: float, points: np.ndarray, distance: float) -> bool:
        angle = fp.phi + head
        discs = np.stack([fp.rho * np.cos(angle), fp.rho * np.sin(angle)], axis=1)
        pts = np.asarray(points, dtype=float)
        gaps = np.linalg.norm(discs[:, None, :] - pts[None, :, :2], axis=2) - fp.width[:, None]
        under = fp.bottom[:, None] < pts[None, :, 2] + distance
        return bool(not np.any((gaps < distance) & under))

    def safe_intervals(
        self,
        shape: ArmShape,
        heading_from: float,
        heading_to: float,
        points: np.ndarray,
        distance: float,
        max_height: float,
    ) -> list[tuple[float, float]]:
        """The parts of a pass whose raised pads keep `distance` from known contact points.

        A pad whose bottom is above the shortest object's top but below the tallest one's
        (a tip's forearm) would meet a tall object near its top, where the lightest tip
        over before they press a pad past its threshold: such pads must not sweep over
        objects already felt. Returns (from, to) heading intervals in the pass's direction.
        """
        step = math.radians(0.5)
        n = max(2, math.ceil(abs(heading_to - heading_from) / step) + 1)
        headings = np.linspace(heading_from, heading_to, n)
        if len(points) == 0:
            return [(heading_from, heading_to)]
        p = self.params
        mid = footprint(shape, max_height, 0.0, self.pads, inset=False, above=p.min_object_height)
        if len(mid.rho) == 0:
            return [(heading_from, heading_to)]
        safe = [self._clear(mid, h, points, distance) for h in headings]
        intervals: list[tuple[float, float]] = []
        start = None
        for k, (h, ok) in enumerate(zip(headings, safe, strict=True)):
            if ok and start is None:
                start = h
            if not ok and start is not None:
                intervals.append((start, headings[k - 1]))
                start = None
        if start is not None:
            intervals.append((start, headings[-1]))
        return [(a, b) for a, b in intervals if abs(b - a) >= math.radians(2.0)]

    def room_beyond(
        self,
        shape: ArmShape,
        heading: float,
        direction: float,
        points: np.ndarray,
        distance: float,
        max_height: float,
        max_angle: float,
    ) -> float:
        """How far past `heading`, in `direction` (+1 or -1), a pass may back away to land with its
        raised pads still clear of known contact points (`safe_intervals`' rule), up to
        `max_angle`: the heading it may reach, `heading` itself where there is no room."""
        beyond = self.safe_intervals(
            shape, heading, heading + direction * max_angle, points, distance, max_height
        )
        if beyond and abs(beyond[0][0] - heading) < 1e-9:
            return beyond[0][1]
        return heading

    def explain_footprint(
        self, position: tuple[float, float], size: tuple[float, float], yaw: float, grow: float
    ) -> None:
        """Cells inside a known object's footprint (grown) are its own: nothing else stands there."""
        self.explained |= self._within(position, size, yaw, grow)

    def mark_taken(self, position: tuple[float, float], size: tuple[float, float], yaw: float) -> int:
        """The ground an object stood on before the robot carried it away: no other object's centre.

        Another object stands at least its own half-width (the size class's smallest) off this
        one's outline, less the stopping margin the outline may be off by: within that, the
        cells are covered and free, as if a pad had passed over them. The newly covered.
        """
        hit = self._within(position, size, yaw, max(0.0, self.params.object_min_half_width - FREE_MARGIN_M))
        self._mark(hit, strict=True)
        return self._mark(hit, strict=False)

    def _within(self, position: tuple[float, float], size: tuple[float, float], yaw: float, grow: float):
        """The cells (a mask) inside a footprint grown by `grow`."""
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = self.x - position[0], self.y - position[1]
        along, across = np.abs(dx * c + dy * s), np.abs(-dx * s + dy * c)
        return (along <= size[0] / 2 + grow) & (across <= size[1] / 2 + grow)

    # -- what is left ----------------------------------------------------------------------------
    @property
    def unexplored(self) -> np.ndarray:
        return ~self.covered & ~self.explained

    def fraction_covered(self) -> float:
        return float(np.mean(self.covered | self.explained)) if len(self.covered) else 1.0

    def next_pass(
        self,
        shapes: list[ArmShape],
        arm_heading: float,
        by_rate: bool = False,
        tallest: float | None = None,
        among: np.ndarray | None = None,
    ) -> PassPlan | None:
        """The pass over the largest unexplored stretch a shape can still try, or None.

        `by_rate`: the most cells per second of sweeping instead (shapes of different reach
        compete: a cane pass covers every radius but its far end sweeps a longer way).
        `tallest` (the size class's tallest top): a tip pass whose raised forearm would sweep
        over unexplored ground that a shorter tip can still try waits for that tip's pass
        (explore seed 149: the 0.62 m tip's forearm met an unfelt bottle 23 cm up, at 0.14 N,
        and tipped it). `among`: only these cells (a mask) count.
        """
        best: PassPlan | None = None
        best_score = -math.inf
        for shape in shapes:
            for score, plan in self._shape_plans(shape, arm_heading, by_rate, tallest, among):
                if score > best_score:
                    best, best_score = plan, score
        if best is not None and tallest is not None and best.shape.kind == "tip":
            shorter = [s for s in shapes if s.kind == "tip" and s.a < best.shape.a]
            beneath = self.beneath_raised(best, tallest)
            if shorter and beneath.any():
                first = self.next_pass(shorter, arm_heading, by_rate, tallest, among=beneath)
                if first is not None:
                    return first
        return best

    def _shape_plans(
        self,
        shape: ArmShape,
        arm_heading: float,
        by_rate: bool,
        tallest: float | None,
        among: np.ndarray | None,
    ) -> list[tuple[float, PassPlan]]:
        """One shape's passes over the unexplored stretches it can still try, each with its score
        (`next_pass`): cells, or cells per second by rate."""
        tried = self.tried.setdefault(shape.name, np.zeros(len(self.r), dtype=bool))
        ok, half = self._reach(shape)
        reachable = ok.any(axis=1)
        todo = np.flatnonzero(self.unexplored & reachable & ~tried & (True if among is None else among))
        if len(todo) < self.params.min_unexplored_cells:
            return []
        fp = self._footprint(shape)
        # The heading that puts the cell under the middle of the discs that reach its radius.
        weights = ok[todo].astype(float)
        offset = (weights * fp.phi[None, :]).sum(axis=1) / weights.sum(axis=1)
        needed = self.phi[todo] - offset
        order = np.argsort(needed)
        groups = np.split(order, np.flatnonzero(np.diff(needed[order]) > SPLIT_RAD) + 1)
        groups = [g for g in groups if len(g) >= self.params.min_unexplored_cells]

        def plan_over(group: np.ndarray) -> PassPlan:
            cells = todo[group]
            margin = math.radians(self.params.margin_deg) + float(np.max(half[cells][ok[cells]]))
            a, b = float(needed[group].min()) - margin, float(needed[group].max()) + margin
            if abs(arm_heading - b) < abs(arm_heading - a):
                a, b = b, a
            return PassPlan(shape, a, b, cells, needed[group])

        if not by_rate:
            return [(float(len(g)), plan_over(g)) for g in groups]
        # Neighbouring stretches are one pass where sweeping on between them (briskly over free
        # ground) costs less than another pass's landing and rise.
        runs: list[tuple[np.ndarray, PassPlan, float]] = []
        for group in groups:
            plan = plan_over(group)
            seconds = self._pass_seconds(plan, fp, tallest)
            if runs:
                run, _, run_s = runs[-1]
                joined = plan_over(np.concatenate([run, group]))
                joined_s = self._pass_seconds(joined, fp, tallest)
                if joined_s < run_s + seconds:
                    runs[-1] = (np.concatenate([run, group]), joined, joined_s)
                    continue
            runs.append((group, plan, seconds))
        return [(plan.n_cells / seconds, plan) for _, plan, seconds in runs]

    def beneath_raised(self, plan: PassPlan, tallest: float) -> np.ndarray:
        """Unexplored cells (a mask) where an object of the size class would meet the pass's
        raised pads (bottom above the shortest top, below the tallest), high up, where the
        lightest tip over before they press a pad past its threshold. Its own low reach too:
        the forearm's pads lead the wrist's (seed 149's bottle stood there)."""
        p = self.params
        raised = footprint(
            plan.shape, tallest, p.object_min_half_width, self.pads, inset=False, above=p.min_object_height
        )
        out = np.zeros(len(self.x), dtype=bool)
        if len(raised.rho) == 0:
            return out
        cells = np.flatnonzero(self.unexplored)
        out[cells] = self._swept(raised, cells, plan.heading_from, plan.heading_to)
        return out

    def _pass_seconds(self, plan: PassPlan, fp, tallest: float | None = None) -> float:
        """About how long a pass takes: its landing and rise, and its outermost pad's way (with
        `tallest`, the size class's tallest top: briskly where the ground under it is free)."""
        p, outer = self.params, self._outer(fp)
        a, b = plan.heading_from, plan.heading_to
        if tallest is None:
            return PASS_OVERHEAD_S + abs(b - a) * outer / p.speed_m_s
        stretches = self.free_stretches(
            plan.shape, pan_for(a), pan_for(b), tallest, LANDING_REACH_M + FREE_MARGIN_M, MIN_FREE_STRETCH_RAD
        )
        sweep, start = 0.0, pan_for(a)
        for end, free in stretches:
            sweep += abs(end - start) * outer / (p.free_speed_m_s if free else p.speed_m_s)
            start = end
        return PASS_OVERHEAD_S + sweep

    def _outer(self, fp) -> float:
        """The radius whose pad sets a pass's pace: its outermost, or the region's farthest point
        if nearer (no pad beyond it sets the pace, `skills.sweep.speed_scale`)."""
        outer = float(np.max(fp.rho + fp.width)) if len(fp.rho) else 1.0
        return min(outer, self.reach)

    def mark_tried(self, plan: PassPlan) -> None:
        self.tried.setdefault(plan.shape.name, np.zeros(len(self.r), dtype=bool))[plan.cells] = True

    def as_dict(self) -> dict:
        """For the episode record and the plot: the grid, and its covered cells as a hex bit mask."""
        c = self.params.cell_m
        return {
            "cell_m": c,
            "x0": round(float(self.x.min()), 4),
            "y0": round(float(self.y.min()), 4),
            "nx": self.nx,
            "ny": self.ny,
            "covered_hex": np.packbits(self.covered).tobytes().hex(),
            "fraction": round(self.fraction_covered(), 4),
        }


def covered_cells(coverage: dict) -> np.ndarray:
    """The covered cell centres (k, 2) of a coverage record written by `CoverageMap.as_dict`."""
    n = coverage["nx"] * coverage["ny"]
    bits = np.unpackbits(np.frombuffer(bytes.fromhex(coverage["covered_hex"]), dtype=np.uint8))[:n]
    ix, iy = np.divmod(np.arange(n), coverage["ny"])
    xy = np.stack(
        [coverage["x0"] + ix * coverage["cell_m"], coverage["y0"] + iy * coverage["cell_m"]], axis=1
    )
    return xy[bits.astype(bool)]

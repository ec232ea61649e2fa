"""The judge: the only reader of ground truth, and it only scores.

Skills never import this module (a test checks it). It watches the episode
(fragile objects break when a robot link presses them harder than their break
force; how far each object was pushed; whether it fell) and says at the end
where every object is.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from worlds.scene import PlacedObject, World

TOPPLE_TILT_DEG = 30.0
TRACK_STEP_M = 0.005  # an object's track gets a point each time it moved this far
FOUND_M = 0.05  # a hypothesis this close to an object's centre stands for it


@dataclass
class _Watch:
    max_displacement: float = 0.0
    max_force: float = 0.0
    broken_at: float | None = None
    toppled_at: float | None = None
    track: list[tuple[float, np.ndarray]] = field(default_factory=list)  # (time, position) as it moved
    pose: tuple | None = None  # the pose last judged: a body at rest (asleep) gives it exactly again


class Judge:
    def __init__(self, world: World, robot_body: int) -> None:
        self.world = world
        self._c = world.client
        self._robot = robot_body
        self._watch = {o.name: _Watch() for o in world.objects}
        self._fragile = [o for o in world.objects if o.break_force_n is not None]
        self._watched = [(o, self._watch[o.name]) for o in world.objects]
        b = world.scenario.world.bin
        self._bin = (tuple(b.position), tuple(b.size))
        # Bound once: BulletClient builds a new partial on every attribute access.
        self._base_pose = self._c.getBasePositionAndOrientation
        self._matrix = self._c.getMatrixFromQuaternion

    def post_step(self, time: float) -> None:
        """After every physics step: a fragile object breaks the instant it is pressed too hard."""
        for obj in self._fragile:
            watch = self._watch[obj.name]
            if watch.broken_at is not None:
                continue
            per_link: dict[int, float] = {}
            for cp in self._c.getContactPoints(bodyA=self._robot, bodyB=obj.body):
                per_link[cp[3]] = per_link.get(cp[3], 0.0) + cp[9]
            force = max(per_link.values(), default=0.0)
            watch.max_force = max(watch.max_force, force)
            if force > obj.break_force_n:
                watch.broken_at = time
                self._c.changeVisualShape(obj.body, -1, rgbaColor=(0.9, 0.1, 0.1, 1))

    def control_update(self, time: float) -> None:
        """Once per control period: how far objects were pushed, whether they fell."""
        for obj, watch in self._watched:
            pose = self._base_pose(obj.body)
            if pose == watch.pose:  # the very same pose: nothing below could change
                continue
            watch.pose = pose
            xyz, orn = pose
            pos = np.array(xyz)
            if not watch.track or _norm(pos - watch.track[-1][1]) > TRACK_STEP_M:
                watch.track.append((time, pos))
            if not self._in_bin(xyz):
                moved = math.dist(xyz[:2], obj.initial_position[:2])
                watch.max_displacement = max(watch.max_displacement, moved)
                # The tilt only matters until the object has toppled (or lies in the bin).
                if watch.toppled_at is None and self._tilt(orn) > TOPPLE_TILT_DEG:
                    watch.toppled_at = time

    def _pose(self, obj: PlacedObject) -> tuple[np.ndarray, float]:
        """Position, and tilt of the object's z axis from the vertical (deg)."""
        xyz, orn = self._base_pose(obj.body)
        return np.array(xyz), self._tilt(orn)

    def _tilt(self, orn: tuple[float, float, float, float]) -> float:
        """The tilt (deg) of a body's z axis from the vertical, in floats (numpy costs more)."""
        up_z = self._matrix(orn)[8]  # row-major 3x3: element (2, 2) is the z of the object's z axis
        # min/max is np.clip on one float (NaN stays NaN), without numpy's dispatch.
        return math.degrees(math.acos(min(max(up_z, -1.0), 1.0)))

    def _in_bin(self, pos: np.ndarray | tuple[float, float, float]) -> bool:
        (x, y), (sx, sy, sz) = self._bin
        z0 = self.world.table_height
        return bool(abs(pos[0] - x) < sx / 2 and abs(pos[1] - y) < sy / 2 and z0 < pos[2] < z0 + sz + 0.05)

    def _position_at(self, obj: PlacedObject, time: float | None) -> np.ndarray:
        """Where the object stood at `time` (now if None): objects move, into the bin too."""
        track = self._watch[obj.name].track
        if time is None or not track:
            return self._pose(obj)[0]
        k = bisect.bisect_right([t for t, _ in track], time) - 1
        return track[max(k, 0)][1]

    def nearest_object(self, point: np.ndarray, time: float | None = None) -> tuple[str | None, float]:
        """Which object a world point is on at `time` (distance from its surface, approximately)."""
        best, best_d = None, math.inf
        for obj in self.world.objects:
            pos = self._position_at(obj, time)
            radius = 0.5 * min(obj.footprint)
            d = max(0.0, math.dist(point[:2], pos[:2]) - radius)
            if point[2] > pos[2] + obj.height / 2:
                d = math.hypot(d, point[2] - pos[2] - obj.height / 2)
            if d < best_d:
                best, best_d = obj.name, d
        return best, best_d

    def label_contacts(self, contacts: list[dict], match_m: float = 0.05) -> list[dict]:
        """Each contact with the object it was on, for the report.

        A contact is a dict with a "point" and optionally a "segment" (the line along a pad
        where the touch may have been) or "candidates" (every point where it may have been):
        the distance is the least over them.
        """
        labelled = []
        for contact in contacts:
            if contact.get("candidates"):
                points = np.asarray(contact["candidates"], dtype=float)
            else:
                ends = np.asarray(contact.get("segment", [contact["point"]] * 2), dtype=float)
                points = ends[0] + np.linspace(0, 1, 21)[:, None] * (ends[1] - ends[0])
            candidates = [self.nearest_object(p, contact.get("time_s")) for p in points]
            name, distance = min(candidates, key=lambda c: c[1])
            on = name if distance <= match_m else None
            labelled.append({**contact, "object": on, "distance_m": round(distance, 4)})
        return labelled

    def object_report(self, obj: PlacedObject) -> dict:
        pos, tilt = self._pose(obj)
        watch = self._watch[obj.name]
        _, orn = self._c.getBasePositionAndOrientation(obj.body)
        yaw = self._c.getEulerFromQuaternion(orn)[2]
        return {
            "name": obj.name,
            "shape": obj.shape,
            "footprint_m": [round(v, 4) for v in obj.footprint],
            "height_m": round(obj.height, 4),
            "mass_kg": round(obj.mass, 4),
            "initial_position": [round(v, 4) for v in obj.initial_position],
            "position": [round(float(v), 4) for v in pos],
            "yaw_deg": round(math.degrees(yaw), 2),
            "moved_m": round(math.dist(pos[:2], obj.initial_position[:2]), 4),
            "max_moved_m": round(watch.max_displacement, 4),
            "in_bin": self._in_bin(pos),
            "toppled": bool(
                watch.toppled_at is not None or (tilt > TOPPLE_TILT_DEG and not self._in_bin(pos))
            ),
            "fragile": obj.break_force_n is not None,
            "broken": watch.broken_at is not None,
            "max_force_n": round(watch.max_force, 2) if obj.break_force_n is not None else None,
            "toppled_at_s": None if watch.toppled_at is None else round(watch.toppled_at, 3),
            "broken_at_s": None if watch.broken_at is None else round(watch.broken_at, 3),
        }

    def evaluate(self) -> dict:
        """Per object: where it is, whether it is in the bin, fell, moved or broke."""
        reports = [self.object_report(o) for o in self.world.objects]
        return {
            "objects": reports,
            "in_bin": sum(r["in_bin"] for r in reports),
            "toppled": sum(r["toppled"] for r in reports),
            "broken": sum(r["broken"] for r in reports),
            "max_moved_m": max((r["max_moved_m"] for r in reports), default=0.0),
        }

    def match_hypotheses(self, hypotheses: list[dict], found_m: float = FOUND_M) -> dict:
        """Which hypothesis stands for which true object, and how far off it is.

        One hypothesis per object at most, the nearest pairs first (an optimal assignment on
        centre distance); a pair counts when its centres are within `found_m`. A hypothesis is a
        dict with "name", "position" (x, y), "size" (along its own x, y), "yaw_deg", "height" and
        "shape", as `Hypothesis.as_dict` writes it.

        Returns per object: the hypothesis, position error (m), footprint size error (mean
        relative error of the two sides, axes paired by the yaw), yaw error (deg, boxes only,
        modulo the rectangle's symmetry) and height error (m); and the unmatched hypotheses.
        """
        objects = self.world.objects
        now = []
        for obj in objects:
            pos, orn = self._c.getBasePositionAndOrientation(obj.body)
            now.append((np.array(pos[:2]), self._c.getEulerFromQuaternion(orn)[2]))
        cost = np.full((len(objects), len(hypotheses)), 1e3)
        for i, (xy, _) in enumerate(now):
            for j, h in enumerate(hypotheses):
                cost[i, j] = float(np.linalg.norm(np.asarray(h["position"][:2], dtype=float) - xy))
        pairs = {}
        if cost.size:
            rows, cols = linear_sum_assignment(cost)
            pairs = {int(i): int(j) for i, j in zip(rows, cols, strict=True) if cost[i, j] <= found_m}
        matches = []
        for i, (obj, (_, yaw)) in enumerate(zip(objects, now, strict=True)):
            entry: dict = {"object": obj.name, "found": i in pairs}
            if i in pairs:
                h = hypotheses[pairs[i]]
                entry.update(hypothesis=h["name"], position_error_m=round(float(cost[i, pairs[i]]), 4))
                entry.update(_shape_errors(obj, yaw, h))
            matches.append(entry)
        used = set(pairs.values())
        false_positives = [h["name"] for j, h in enumerate(hypotheses) if j not in used]
        return {"matches": matches, "false_positives": false_positives}


def _norm(v: np.ndarray) -> float:
    """`np.linalg.norm` of a 1-D float vector, computed the way it does (sqrt of v . v), minus its checks."""
    return math.sqrt(v.dot(v))


def _shape_errors(obj: PlacedObject, yaw: float, h: dict) -> dict:
    """Size, yaw and height errors of a hypothesis against the object it stands for."""
    true = np.asarray(obj.footprint, dtype=float)
    size = np.asarray(h["size"][:2], dtype=float)
    out: dict = {}
    round_object = obj.shape == "cylinder"
    if round_object:
        out["size_error"] = round(float(np.mean(np.abs(size - true) / true)), 4)
    else:
        h_yaw = math.radians(float(h.get("yaw_deg", 0.0)))
        best = None
        for k in range(4):  # the rectangle looks the same turned by 180; by 90 with its sides swapped
            sides = size if k % 2 == 0 else size[::-1]
            turn = abs(math.remainder(h_yaw + k * math.pi / 2 - yaw, math.pi))
            err = float(np.mean(np.abs(sides - true) / true))
            if best is None or turn < best[0] - 1e-9:
                best = (turn, err)
        assert best is not None
        out["size_error"] = round(best[1], 4)
        if h.get("shape") == "box":
            out["yaw_error_deg"] = round(math.degrees(best[0]), 2)
    if h.get("height") is not None:
        out["height_error_m"] = round(abs(float(h["height"]) - obj.height), 4)
    return out

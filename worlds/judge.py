"""The judge: the only reader of ground truth, and it only scores.

Skills never import this module (a test checks it). It watches the episode
(fragile objects break when a robot link presses them harder than their break
force; how far each object was pushed; whether it fell) and says at the end
where every object is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from worlds.scene import PlacedObject, World

TOPPLE_TILT_DEG = 30.0


@dataclass
class _Watch:
    max_displacement: float = 0.0
    max_force: float = 0.0
    broken_at: float | None = None
    toppled_at: float | None = None


class Judge:
    def __init__(self, world: World, robot_body: int) -> None:
        self.world = world
        self._c = world.client
        self._robot = robot_body
        self._watch = {o.name: _Watch() for o in world.objects}
        self._fragile = [o for o in world.objects if o.break_force_n is not None]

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
        for obj in self.world.objects:
            watch = self._watch[obj.name]
            pos, tilt = self._pose(obj)
            if not self._in_bin(pos):
                moved = math.dist(pos[:2], obj.initial_position[:2])
                watch.max_displacement = max(watch.max_displacement, moved)
            if watch.toppled_at is None and tilt > TOPPLE_TILT_DEG and not self._in_bin(pos):
                watch.toppled_at = time

    def _pose(self, obj: PlacedObject) -> tuple[np.ndarray, float]:
        pos, orn = self._c.getBasePositionAndOrientation(obj.body)
        up = np.array(self._c.getMatrixFromQuaternion(orn)).reshape(3, 3)[:, 2]
        return np.array(pos), math.degrees(math.acos(float(np.clip(up[2], -1.0, 1.0))))

    def _in_bin(self, pos: np.ndarray) -> bool:
        b = self.world.scenario.world.bin
        (x, y), (sx, sy, sz) = b.position, b.size
        z0 = self.world.table_height
        return bool(abs(pos[0] - x) < sx / 2 and abs(pos[1] - y) < sy / 2 and z0 < pos[2] < z0 + sz + 0.05)

    def nearest_object(self, point: np.ndarray) -> tuple[str | None, float]:
        """Which object a world point is on (distance from its surface, approximately)."""
        best, best_d = None, math.inf
        for obj in self.world.objects:
            pos, _ = self._pose(obj)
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
            candidates = [self.nearest_object(p) for p in points]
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

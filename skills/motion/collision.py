"""The planner's collision model: the robot's primitives and the known obstacles in python-fcl.

Every shape of every link of `robots.model.MODEL` and every skin pad becomes an fcl
primitive (fcl cylinders run along their z axis like URDF cylinders; boxes take full
sides), placed by walking the link chain: ``T_child = T_parent @ T(origin_xyz) @
R(origin_rpy) @ joint motion``. The fingers move with the gripper width (each finger
slides width / 2 along its ±y axis in the gripper body's frame).

A check is a numpy broadphase and a python-fcl narrowphase: the kinematics is one short
chain of 4x4 products, all shape poses come from one batched product, their world
axis-aligned boxes from one more, and the pairs whose boxes overlap go to `fcl.collide`.
Dense path checks batch many configurations (`first_invalid`), and there the
separating-axis test of each pair's own oriented boxes (`boxes_apart`) first drops most
of them (neighbouring links' boxes overlap far more often than the links): on an
episode's checks, 96 % of the pairs that reached fcl were the robot's own, and fcl found
82 of 170,000 touching. Replaying three_objects seed 11's 1776 checks, the least of 7
interleaved replays took 1.23 s without it and 0.88 s with it; replayed the same way, the
checks of bench/motion.py's random problems, where most hit something early, took 4 %
longer. fcl's own managers would call a Python callback for every overlapping box pair.

Clearance: against obstacles, the robot's shapes are inflated by the clearance
(cylinder radius + c and length + 2c, box sides + 2c: each contains the true c-offset
of its shape), which costs one plain collision test per pair, where
``fcl.distance < clearance`` costs about twice as much (measured 1.3 us vs 2.9 us).
Self-collision uses the true shapes.

Self-collision is checked between non-adjacent bodies only. Excluded, once per robot
model, with the rule recorded (`excluded_self_pairs`):

- "adjacent links": the same link or a parent and child link (the nearest ancestors
  that have shapes), counting a pad as part of the link it wraps: they touch at the
  joint by construction;
- "tool parts": the F/T sensor, gripper body, fingers, fingertips and the gripper's
  pad among themselves (rigid, and the fingers meet by design when closed);
- "by construction" / "cannot touch": pairs whose relative pose has at most one degree
  of freedom (the joints between them, minus a joint that only spins a body made of
  cylinders on its axis; or the gripper width) are swept over it (0.5 degree or 1 mm
  steps): touching everywhere is by construction, apart everywhere by more than the
  step can hide (step / 2 x lever arm + 1 mm) means they can never touch;
- "touching at most random configurations": what remains and touches in at least half
  of 200 seeded random configurations within the joint limits.

The base never moves, so the base against an obstacle (the table it stands on) is a
property of the workcell, not of a configuration, and is not checked.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import fcl
import numpy as np

from robots.model import (
    ARM_JOINTS,
    HOME,
    LOWER_LIMIT,
    MAX_HALF_STROKE,
    MODEL,
    TOOL_LINKS,
    UPPER_LIMIT,
    RobotModel,
    Shape,
)
from skills.motion.obstacles import BoxObstacle

MAX_GRIPPER_WIDTH = 2 * MAX_HALF_STROKE
TOOL_BODIES = frozenset({"ft_sensor", *TOOL_LINKS})
# Pairs touching in at least this share of the random configurations touch by construction.
_CONSTRUCTION_SHARE = 0.5
_CONSTRUCTION_SAMPLES = 200
_CONSTRUCTION_SEED = 20240611
_BATCH = 64  # configurations per batched check
_SWEEP_SAMPLES = 720  # 0.5 degree steps for pairs with one relative joint


def _rpy_matrix(rpy: Sequence[float]) -> np.ndarray:
    """URDF rpy (fixed axes x, then y, then z): Rz(yaw) @ Ry(pitch) @ Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _pose(xyz: Sequence[float], rpy: Sequence[float]) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = _rpy_matrix(rpy)
    pose[:3, 3] = xyz
    return pose


def _half_extents(shape: Shape, inflate: float = 0.0) -> np.ndarray:
    """Half sides of the shape's box in its own frame (a cylinder's box: r, r, length / 2)."""
    if shape.kind == "cylinder":
        radius, length = shape.size
        return np.array([radius, radius, length / 2]) + inflate
    return np.asarray(shape.size, float) / 2 + inflate


def _geometry(shape: Shape, inflate: float = 0.0) -> fcl.CollisionGeometry:
    if shape.kind == "cylinder":
        radius, length = shape.size
        return fcl.Cylinder(radius + inflate, length + 2 * inflate)
    if shape.kind == "box":
        return fcl.Box(*(s + 2 * inflate for s in shape.size))
    raise ValueError(f"unknown shape kind {shape.kind!r}")


_APART_MARGIN_M = 1e-6
"""A pair is left out of the narrowphase only if its boxes are this far apart: fcl's own
tolerance (libccd's, for cylinders) is far below it, so fcl would never call such a pair
touching."""

_I1, _I2 = [1, 2, 0], [2, 0, 1]  # the other two axes of each axis, in cyclic order


def boxes_apart(pose_a: np.ndarray, pose_b: np.ndarray, half_a: np.ndarray, half_b: np.ndarray) -> np.ndarray:
    """(m,) booleans: are oriented boxes a and b (poses (m, 4, 4), half sides (m, 3)) apart?

    The separating-axis test of two boxes (Gottschalk's 15 axes: each box's three, and their
    nine cross products), batched. Every primitive lies inside its box (a cylinder's is
    r, r, length / 2), so boxes apart means shapes apart: the pairs whose world-aligned boxes
    overlap but whose own boxes do not (most, for a robot's neighbouring links) need no fcl call.
    """
    rot_a, rot_b = pose_a[:, :3, :3], pose_b[:, :3, :3]
    r = np.einsum("mki,mkj->mij", rot_a, rot_b)  # r[i, j]: a's axis i dotted with b's axis j
    t = np.einsum("mki,mk->mi", rot_a, pose_b[:, :3, 3] - pose_a[:, :3, 3])  # b's centre in a's frame
    ar = np.abs(r) + 1e-9  # the usual guard: near-parallel axes give a cross product near zero
    gap_a = np.abs(t) - half_a - np.einsum("mij,mj->mi", ar, half_b)
    gap_b = np.abs(np.einsum("mij,mi->mj", r, t)) - half_b - np.einsum("mij,mi->mj", ar, half_a)
    # axis a_i x b_j: |t[i2] r[i1, j] - t[i1] r[i2, j]| against both boxes' projections on it
    reach = np.abs(t[:, _I2, None] * r[:, _I1, :] - t[:, _I1, None] * r[:, _I2, :])
    reach -= half_a[:, _I1, None] * ar[:, _I2, :] + half_a[:, _I2, None] * ar[:, _I1, :]
    reach -= half_b[:, None, _I1] * ar[:, :, _I2] + half_b[:, None, _I2] * ar[:, :, _I1]
    gap = np.maximum(np.maximum(gap_a.max(axis=1), gap_b.max(axis=1)), reach.reshape(-1, 9).max(axis=1))
    return gap > _APART_MARGIN_M


@dataclass(frozen=True, eq=False)
class _Part:
    """One primitive of the robot: which body it belongs to and where it sits."""

    body: str
    frame: int  # 0: base, k: arm link k (moved by joint k - 1)
    local: np.ndarray  # 4x4 in that frame at gripper width 0
    slide: np.ndarray  # d(local translation) / d(gripper width): nonzero on the fingers
    shape: Shape


class _Chain:
    """Forward kinematics: the world frames of the base and the six arm links.

    Every other link is a fixed offset from one of those frames, or (the fingers) an
    offset that slides linearly with the gripper width: walking the link chain once at
    construction folds ``T(origin_xyz) @ R(origin_rpy)`` and the prismatic motion into
    per-link offsets.
    """

    def __init__(self, model: RobotModel) -> None:
        # link -> (frame, offset at width 0, translation per unit width)
        self.link_frame: dict[str, tuple[int, np.ndarray, np.ndarray]] = {}
        offsets = []
        for link in model.links:
            origin = _pose(link.origin_xyz, link.origin_rpy)
            if link.parent is None:
                self.link_frame[link.name] = (0, np.eye(4), np.zeros(3))
                continue
            frame, parent_offset, parent_slide = self.link_frame[link.parent]
            offset = parent_offset @ origin
            if link.joint_type == "fixed":
                self.link_frame[link.name] = (frame, offset, parent_slide)
            elif link.joint_type == "revolute":
                index = ARM_JOINTS.index(link.joint) if link.joint in ARM_JOINTS else -1
                if index != len(offsets) or frame != index or tuple(link.axis) != (0.0, 0.0, 1.0):
                    raise ValueError(
                        f"{link.name}: expected arm joint {len(offsets)} about z after frame {index}"
                    )
                offsets.append(offset)
                self.link_frame[link.name] = (index + 1, np.eye(4), np.zeros(3))
            elif link.joint_type == "prismatic":
                if np.any(parent_slide):
                    raise ValueError(f"{link.name}: nested prismatic joints are not supported")
                # each finger moves half the width along its axis
                slide = offset[:3, :3] @ np.asarray(link.axis, float) / 2
                self.link_frame[link.name] = (frame, offset, slide)
            else:
                raise ValueError(f"{link.name}: unknown joint type {link.joint_type!r}")
        if len(offsets) != 6:
            raise ValueError(f"expected six arm joints, found {len(offsets)}")
        self._offsets = np.array(offsets)
        self._rz = np.tile(np.eye(4), (6, 1, 1))

    def frames(self, base: np.ndarray, q: Sequence[float]) -> np.ndarray:
        """World frames (7, 4, 4): the base, then arm link k at index k + 1."""
        c, s = np.cos(q), np.sin(q)
        rz = self._rz  # reused scratch: only its rotation block changes
        rz[:, 0, 0] = c
        rz[:, 0, 1] = -s
        rz[:, 1, 0] = s
        rz[:, 1, 1] = c
        local = np.matmul(self._offsets, rz)
        out = np.empty((7, 4, 4))
        out[0] = frame = base
        for k in range(6):
            frame = np.dot(frame, local[k])  # np.dot: a third of the overhead of @ on 4x4
            out[k + 1] = frame
        return out

    def frames_many(self, base: np.ndarray, qs: np.ndarray) -> np.ndarray:
        """World frames (n, 7, 4, 4) for n configurations at once."""
        n = len(qs)
        rz = np.tile(np.eye(4), (n, 6, 1, 1))
        c, s = np.cos(qs), np.sin(qs)
        rz[..., 0, 0] = c
        rz[..., 0, 1] = -s
        rz[..., 1, 0] = s
        rz[..., 1, 1] = c
        local = np.matmul(self._offsets[None], rz)
        out = np.empty((n, 7, 4, 4))
        out[:, 0] = frame = np.broadcast_to(base, (n, 4, 4))
        for k in range(6):
            frame = np.matmul(frame, local[:, k])
            out[:, k + 1] = frame
        return out


class _Robot:
    """Everything about the robot's shapes that does not depend on the obstacles."""

    def __init__(self, model: RobotModel) -> None:
        self.chain = _Chain(model)
        parts: list[_Part] = []
        placed = [(link.name, link.name, s) for link in model.links for s in link.shapes]
        placed += [(pad.link, pad.parent, pad.shape) for pad in model.pads]
        for body, link, shape in placed:
            frame, offset, slide = self.chain.link_frame[link]
            parts.append(_Part(body, frame, offset @ _pose(shape.xyz, shape.rpy), slide, shape))
        self.parts = parts
        self.part_frame = np.array([p.frame for p in parts])
        self.part_local = np.array([p.local for p in parts])
        self.part_slide = np.zeros_like(self.part_local)
        self.part_slide[:, :3, 3] = [p.slide for p in parts]
        self.part_half = np.array([_half_extents(p.shape) for p in parts])
        self.bodies = list(dict.fromkeys(p.body for p in parts))
        self.body_parent = self._body_parents(model)
        self.moving = np.array([p.frame > 0 for p in parts])
        self._width = None
        self._local = self.part_local

    def _body_parents(self, model: RobotModel) -> dict[str, str | None]:
        links = {link.name: link for link in model.links}
        has_shapes = {p.body for p in self.parts}
        parents: dict[str, str | None] = {}
        for body in self.bodies:
            pad = next((p for p in model.pads if p.link == body), None)
            up = pad.parent if pad is not None else links[body].parent
            while up is not None and up not in has_shapes:
                up = links[up].parent
            parents[body] = up
        return parents

    def local(self, width: float) -> np.ndarray:
        if width != self._width:
            self._local = self.part_local + width * self.part_slide
            self._width = width
        return self._local

    def poses(self, base: np.ndarray, q: Sequence[float], width: float) -> np.ndarray:
        frames = self.chain.frames(base, q)
        return np.matmul(frames.take(self.part_frame, axis=0), self.local(width))

    def poses_many(self, base: np.ndarray, qs: np.ndarray, width: float) -> np.ndarray:
        frames = self.chain.frames_many(base, qs)
        return np.matmul(frames.take(self.part_frame, axis=1), self.local(width)[None])


@functools.cache
def _robot(model: RobotModel) -> _Robot:
    return _Robot(model)


def _pair_key(a: str, b: str) -> tuple[str, str]:
    return (a, b) if a < b else (b, a)


def _coaxial(part: _Part, point: np.ndarray, axis: np.ndarray) -> bool:
    """Is the part a cylinder on this axis (so turning about the axis does not move it)?"""
    if part.shape.kind != "cylinder" or np.any(part.slide):
        return False
    own_axis, own_point = part.local[:3, 2], part.local[:3, 3]
    return bool(
        np.linalg.norm(np.cross(own_axis, axis)) < 1e-9
        and np.linalg.norm(np.cross(own_point - point, axis)) < 1e-9
    )


def _relative_joints(robot: _Robot, a: list[_Part], b: list[_Part]) -> list[int]:
    """The arm joints that change the relative pose of two bodies (each body on one frame)."""
    fa, fb = sorted((a[0].frame, b[0].frame))
    low, high = (a, b) if a[0].frame == fa else (b, a)
    joints = list(range(fa, fb))
    offsets = robot.chain._offsets
    # turning the last joint spins the far body about its own frame's z axis
    if joints and all(_coaxial(p, np.zeros(3), np.array([0.0, 0.0, 1.0])) for p in high):
        joints.pop()
    # turning the first joint spins the far side about an axis fixed in the near body's frame
    if joints and all(_coaxial(p, offsets[fa][:3, 3], offsets[fa][:3, 2]) for p in low):
        joints.pop(0)
    return joints


def _min_distance(objects_a, objects_b) -> float:
    request = fcl.DistanceRequest()
    best = math.inf
    for oa in objects_a:
        for ob in objects_b:
            d = fcl.distance(oa, ob, request, fcl.DistanceResult())
            best = min(best, d)
    return best


def _sweep_rule(robot: _Robot, body_a: str, body_b: str) -> str | None:
    """Decide a pair whose relative motion has at most one degree of freedom, by sweeping it.

    Returns "by construction" (touching everywhere), "cannot touch" (apart everywhere by
    more than the sweep's resolution can hide) or None (undecided: check it).
    """
    a = [p for p in robot.parts if p.body == body_a]
    b = [p for p in robot.parts if p.body == body_b]
    joints = _relative_joints(robot, a, b)
    sliding = any(np.any(p.slide) for p in a + b)
    if len(joints) + sliding > 1:
        return None
    q0 = np.array(HOME, float)
    if sliding:
        widths = np.linspace(0.0, MAX_GRIPPER_WIDTH, 161)
        poses = np.array([robot.poses(np.eye(4), q0, w) for w in widths])
        step = widths[1] / 2  # a finger moves half the width
        lever = 1.0
    elif joints:
        angles = np.linspace(-math.pi, math.pi, _SWEEP_SAMPLES, endpoint=False)
        qs = np.tile(q0, (len(angles), 1))
        qs[:, joints[0]] = angles
        poses = robot.poses_many(np.eye(4), qs, MAX_GRIPPER_WIDTH)
        step = angles[1] - angles[0]
        frames = robot.chain.frames(np.eye(4), q0)
        origin = frames[joints[0] + 1][:3, 3]
        index = [robot.parts.index(p) for p in a + b]
        lever = max(
            float(np.linalg.norm(poses[0, i, :3, 3] - origin) + np.linalg.norm(robot.part_half[i]))
            for i in index
        )
    else:
        poses = robot.poses(np.eye(4), q0, MAX_GRIPPER_WIDTH)[None]
        step, lever = 0.0, 0.0
    ia = [robot.parts.index(p) for p in a]
    ib = [robot.parts.index(p) for p in b]
    objects = {i: fcl.CollisionObject(_geometry(robot.parts[i].shape), fcl.Transform()) for i in ia + ib}
    apart = step / 2 * lever + 1e-3
    # Poses where the parts' enclosing spheres are already further apart than that need no
    # exact distance: it can only be larger (the margin is far above fcl's tolerance).
    radius = _enclosing_radius(robot)
    centres = poses[:, :, :3, 3]
    gaps = np.linalg.norm(centres[:, ia][:, :, None] - centres[:, ib][:, None], axis=-1)
    gaps -= radius[ia][:, None] + radius[ib][None, :]
    surely_apart = gaps.min(axis=(1, 2)) > apart + _SPHERE_MARGIN_M
    touching_everywhere = apart_everywhere = True
    for pose, far in zip(poses, surely_apart, strict=True):
        if far:
            touching_everywhere = False
            continue
        for i, obj in objects.items():
            obj.setRotation(pose[i, :3, :3])
            obj.setTranslation(pose[i, :3, 3])
        distance = _min_distance([objects[i] for i in ia], [objects[i] for i in ib])
        touching_everywhere &= distance <= 0.0
        apart_everywhere &= distance > apart
        if not (touching_everywhere or apart_everywhere):
            return None  # neither rule can hold: the rest of the sweep would not change that
    return "by construction" if touching_everywhere else "cannot touch"


_SPHERE_MARGIN_M = 1e-4  # enclosing spheres this far apart: the shapes surely do not touch


def _enclosing_radius(robot: _Robot) -> np.ndarray:
    """Per part, the radius of a sphere about its pose's origin that holds the whole shape."""
    return np.linalg.norm(robot.part_half, axis=1)


def _construction_pairs(robot: _Robot, candidates: Iterable[tuple[str, str]]) -> set[tuple[str, str]]:
    """Candidate pairs in contact in most seeded random configurations: adjacent by construction.

    A pair whose enclosing spheres are apart cannot collide: only the others go to fcl.
    """
    candidates = set(candidates)
    objects = [fcl.CollisionObject(_geometry(p.shape), fcl.Transform()) for p in robot.parts]
    rng = np.random.default_rng(_CONSTRUCTION_SEED)
    qs = rng.uniform(LOWER_LIMIT, UPPER_LIMIT, (_CONSTRUCTION_SAMPLES, 6))
    pairs = [
        (i, j)
        for i, j in itertools.combinations(range(len(robot.parts)), 2)
        if _pair_key(robot.parts[i].body, robot.parts[j].body) in candidates
    ]
    request = fcl.CollisionRequest()
    first, second = np.array(pairs, dtype=int).reshape(-1, 2).T
    radius = _enclosing_radius(robot)
    reach = radius[first] + radius[second] + _SPHERE_MARGIN_M
    counts: dict[tuple[str, str], int] = {}
    for q in qs:
        poses = robot.poses(np.eye(4), q, float(rng.uniform(0, MAX_GRIPPER_WIDTH)))
        for obj, pose in zip(objects, poses, strict=True):
            obj.setRotation(pose[:3, :3])
            obj.setTranslation(pose[:3, 3])
        centres = poses[:, :3, 3]
        may_touch = np.linalg.norm(centres[first] - centres[second], axis=1) <= reach
        touching = set()
        for (i, j), may in zip(pairs, may_touch.tolist(), strict=True):
            if not may:
                continue
            key = _pair_key(robot.parts[i].body, robot.parts[j].body)
            if key not in touching and fcl.collide(objects[i], objects[j], request, fcl.CollisionResult()):
                touching.add(key)
        for key in touching:
            counts[key] = counts.get(key, 0) + 1
    return {k for k, n in counts.items() if n >= _CONSTRUCTION_SHARE * _CONSTRUCTION_SAMPLES}


@functools.cache
def excluded_self_pairs(model: RobotModel = MODEL) -> dict[tuple[str, str], str]:
    """The body pairs never checked for self-collision, each with the rule that excludes it.

    Keys are name-sorted pairs; the rules are described in the module docstring.
    """
    robot = _robot(model)
    pad_links = {pad.link: pad.parent for pad in model.pads}
    excluded: dict[tuple[str, str], str] = {}
    undecided = []
    for a, b in itertools.combinations(robot.bodies, 2):
        key = _pair_key(a, b)
        link_a, link_b = pad_links.get(a, a), pad_links.get(b, b)
        if (
            link_a == link_b
            or robot.body_parent.get(link_a) == link_b
            or robot.body_parent.get(link_b) == link_a
        ):
            excluded[key] = "adjacent links"
        elif a in TOOL_BODIES and b in TOOL_BODIES:
            excluded[key] = "tool parts"
        elif (rule := _sweep_rule(robot, a, b)) is not None:
            excluded[key] = rule
        else:
            undecided.append(key)
    for key in _construction_pairs(robot, undecided):
        excluded[key] = "touching at most random configurations"
    return excluded


class CollisionModel:
    """The robot (links, tool, pads) against itself and the obstacles it knows.

    Args:
        obstacles: initial obstacles (world frame).
        clearance: distance (m) the robot must keep from obstacles.
        base_pose: the robot base's 4x4 world pose; or give base_z for a base at (0, 0, base_z).
        base_z: see base_pose.
        model: the robot model.
    """

    def __init__(
        self,
        obstacles: Iterable[BoxObstacle] = (),
        clearance: float = 0.0,
        base_pose: np.ndarray | None = None,
        base_z: float | None = None,
        model: RobotModel = MODEL,
    ) -> None:
        if base_pose is not None and base_z is not None:
            raise ValueError("give base_pose or base_z, not both")
        self._base = np.eye(4)
        if base_pose is not None:
            self._base = np.array(base_pose, float)
            if self._base.shape != (4, 4):
                raise ValueError(f"base_pose must be 4x4, got shape {self._base.shape}")
        elif base_z is not None:
            self._base[2, 3] = base_z
        self._robot = robot = _robot(model)
        parts = robot.parts
        self.excluded_pairs = excluded_self_pairs(model)
        """Body pairs not checked for self-collision, with the rule that excludes each."""
        self._self_pairs = np.array(
            [
                (i, j)
                for i, j in itertools.combinations(range(len(parts)), 2)
                if parts[i].body != parts[j].body
                and _pair_key(parts[i].body, parts[j].body) not in self.excluded_pairs
            ],
            dtype=int,
        ).reshape(-1, 2)
        self._exact = [fcl.CollisionObject(_geometry(p.shape), fcl.Transform()) for p in parts]
        self._request = fcl.CollisionRequest()
        self._result = fcl.CollisionResult()  # reused while it records no hit
        self._obstacles: dict[str, BoxObstacle] = {}
        self._clearance = 0.0
        self._inflated = self._exact
        self.checks = 0
        """Configurations checked so far (a counter for planners and benchmarks)."""
        self.clearance = clearance
        self.set_obstacles(obstacles)

    # --- configuration -------------------------------------------------------------------

    @property
    def base_pose(self) -> np.ndarray:
        """The robot base's world pose (a copy)."""
        return self._base.copy()

    @property
    def clearance(self) -> float:
        """Distance (m) the robot keeps from obstacles."""
        return self._clearance

    @clearance.setter
    def clearance(self, value: float) -> None:
        if not value >= 0.0:
            raise ValueError(f"clearance must be >= 0, got {value}")
        if value != self._clearance:
            self._clearance = float(value)
            parts = self._robot.parts
            self._inflated = (
                [fcl.CollisionObject(_geometry(p.shape, value), fcl.Transform()) for p in parts]
                if value > 0
                else self._exact
            )
        if hasattr(self, "_obstacle_objects"):
            self._rebuild_obstacles()

    @property
    def obstacles(self) -> list[BoxObstacle]:
        """The obstacles, in the order they were added."""
        return list(self._obstacles.values())

    def set_obstacles(self, obstacles: Iterable[BoxObstacle]) -> None:
        """Replace all obstacles."""
        self._obstacles = {}
        for obstacle in obstacles:
            if obstacle.name in self._obstacles:
                raise ValueError(f"two obstacles named {obstacle.name!r}")
            self._obstacles[obstacle.name] = obstacle
        self._rebuild_obstacles()

    def add_obstacle(self, obstacle: BoxObstacle) -> None:
        """Add an obstacle, or replace the one with the same name."""
        self._obstacles[obstacle.name] = obstacle
        self._rebuild_obstacles()

    def remove_obstacle(self, name: str) -> None:
        """Remove an obstacle by name; KeyError lists the known names."""
        if name not in self._obstacles:
            raise KeyError(f"no obstacle named {name!r}; obstacles: {list(self._obstacles)}")
        del self._obstacles[name]
        self._rebuild_obstacles()

    def _rebuild_obstacles(self) -> None:
        """One broadphase over parts and obstacles: obstacle k is entry len(parts) + k."""
        obstacles = list(self._obstacles.values())
        self._obstacle_names = [o.name for o in obstacles]
        self._obstacle_objects = []
        poses, halves, exact_half = [], [], []
        for o in obstacles:
            pose = o.pose()
            box = fcl.CollisionObject(fcl.Box(*o.size), fcl.Transform(pose[:3, :3], pose[:3, 3]))
            self._obstacle_objects.append(box)
            poses.append(pose)
            exact_half.append(np.asarray(o.size, float) / 2)
            # the robot's boxes are not inflated: an obstacle's box grown by c*sqrt(3) covers it
            halves.append(np.abs(pose[:3, :3]) @ exact_half[-1] + self._clearance * math.sqrt(3))
        self._obstacle_pose = np.array(poses).reshape(-1, 4, 4)
        self._obstacle_center = self._obstacle_pose[:, :3, 3].copy()
        self._obstacle_half = np.array(halves).reshape(-1, 3)
        n = len(self._robot.parts)
        moving = np.flatnonzero(self._robot.moving)
        against = [(int(i), n + k) for k in range(len(obstacles)) for i in moving]
        pairs = np.concatenate((np.array(against, dtype=int).reshape(-1, 2), self._self_pairs))
        self._center_buffer = np.concatenate((np.zeros((n, 3)), self._obstacle_center))
        self._half_buffer = np.concatenate((np.zeros((n, 3)), self._obstacle_half))
        self._pair_a = np.ascontiguousarray(pairs[:, 0])
        self._pair_b = np.ascontiguousarray(pairs[:, 1])
        # Each pair's own boxes, as the narrowphase tests them: against an obstacle, the
        # robot's shape inflated by the clearance and the obstacle's exact box.
        against_obstacle = self._pair_b >= n
        self._pair_half_a = self._robot.part_half[self._pair_a] + self._clearance * against_obstacle[:, None]
        entry_half = np.concatenate((self._robot.part_half, np.array(exact_half).reshape(-1, 3)))
        self._pair_half_b = entry_half[self._pair_b]

    # --- queries -------------------------------------------------------------------------

    @property
    def part_names(self) -> list[str]:
        """The body (link or pad) each primitive belongs to."""
        return [p.body for p in self._robot.parts]

    def part_poses(self, q: Sequence[float], gripper_width: float = MAX_GRIPPER_WIDTH) -> np.ndarray:
        """World poses (k, 4, 4) of every robot primitive, in `part_names` order."""
        return self._robot.poses(self._base, np.asarray(q, float), gripper_width)

    @functools.cached_property
    def lever_arms(self) -> np.ndarray:
        """Per joint, a bound (m) on the distance of any robot point from that joint's axis.

        A joint move dq displaces no point of the robot by more than
        ``sum(abs(dq) * lever_arms)``: what dense path checks space their samples by.
        """
        robot = self._robot
        reach = [float(np.linalg.norm(o[:3, 3])) for o in robot.chain._offsets]
        arms = np.zeros(6)
        for k, part in enumerate(robot.parts):
            own = np.linalg.norm(part.local[:3, 3]) + np.linalg.norm(robot.part_half[k])
            own += np.linalg.norm(part.slide) * MAX_GRIPPER_WIDTH
            for joint in range(part.frame):  # joint j turns frames j + 1 and beyond
                arms[joint] = max(arms[joint], sum(reach[joint + 1 : part.frame]) + own)
        return arms

    def is_valid(self, q: Sequence[float], gripper_width: float = MAX_GRIPPER_WIDTH) -> bool:
        """True if the robot at q touches neither itself (non-adjacent bodies) nor an obstacle."""
        return self.first_collision(q, gripper_width) is None

    def first_collision(self, q: Sequence[float], gripper_width: float = MAX_GRIPPER_WIDTH) -> str | None:
        """The first colliding pair at q, e.g. ``"forearm_link - table"``, or None."""
        self.checks += 1
        poses = self._robot.poses(self._base, q, gripper_width)
        # the single-configuration broadphase, written out: buffers hold the obstacles' rows
        n = len(poses)
        center, half = self._center_buffer, self._half_buffer
        center[:n] = poses[:, :3, 3]
        np.einsum("sij,sj->si", np.abs(poses[:, :3, :3]), self._robot.part_half, out=half[:n])
        gap = np.abs(center.take(self._pair_a, axis=0) - center.take(self._pair_b, axis=0))
        gap -= half.take(self._pair_a, axis=0)
        gap -= half.take(self._pair_b, axis=0)
        near = (gap[:, 0] <= 0.0) & (gap[:, 1] <= 0.0) & (gap[:, 2] <= 0.0)
        # no separating-axis pass for one configuration: its numpy calls cost more than the
        # few fcl calls they would save (bench/motion.py: 47 us a random check without, 118 with)
        return self._narrow(poses, near)

    def first_invalid(
        self, qs: np.ndarray, gripper_width: float = MAX_GRIPPER_WIDTH
    ) -> tuple[int, str] | None:
        """The first configuration of a sequence (n, 6) in collision, as (index, pair), or None.

        Batched: the kinematics and the broadphase of all configurations in one go, so a
        dense path check costs a fraction of n separate `is_valid` calls.
        """
        qs = np.asarray(qs, float).reshape(-1, 6)
        for start in range(0, len(qs), _BATCH):
            chunk = qs[start : start + _BATCH]
            poses = self._robot.poses_many(self._base, chunk, gripper_width)
            near = self._broad(poses)
            self._drop_apart(poses, near)
            for k in range(len(chunk)):
                self.checks += 1
                if near[k].any() and (pair := self._narrow(poses[k], near[k])) is not None:
                    return start + k, pair
        return None

    def _broad(self, poses: np.ndarray) -> np.ndarray:
        """(n, pairs) booleans: do the world boxes of each candidate pair overlap?

        Entry-major arrays (entries, n, 3): gathering the pairs then copies whole blocks of
        n rows, where a gather along the middle axis took twice as long.
        """
        n, parts = len(poses), poses.shape[1]
        half = np.einsum("...ij,...j->...i", np.abs(poses[..., :3, :3]), self._robot.part_half)
        center = np.empty((parts + len(self._obstacle_center), n, 3))
        center[:parts] = poses[..., :3, 3].transpose(1, 0, 2)
        center[parts:] = self._obstacle_center[:, None, :]
        extent = np.empty_like(center)
        extent[:parts] = half.transpose(1, 0, 2)
        extent[parts:] = self._obstacle_half[:, None, :]
        gap = np.abs(center[self._pair_a] - center[self._pair_b])
        gap -= extent[self._pair_a]
        gap -= extent[self._pair_b]
        near = (gap[..., 0] <= 0.0) & (gap[..., 1] <= 0.0) & (gap[..., 2] <= 0.0)
        return np.ascontiguousarray(near.T)

    def _drop_apart(self, poses: np.ndarray, near: np.ndarray) -> None:
        """Clear the candidate pairs (n, pairs) whose own boxes are apart, in place."""
        config, pair = np.nonzero(near)
        if not len(pair):
            return
        a, b = self._pair_a[pair], self._pair_b[pair]
        n = len(self._robot.parts)
        obstacle = b >= n
        pose_b = poses[config, np.minimum(b, n - 1)]
        if obstacle.any():
            pose_b[obstacle] = self._obstacle_pose[b[obstacle] - n]
        apart = boxes_apart(poses[config, a], pose_b, self._pair_half_a[pair], self._pair_half_b[pair])
        near[config[apart], pair[apart]] = False

    def _narrow(self, poses: np.ndarray, near: np.ndarray) -> str | None:
        parts = self._robot.parts
        n = len(parts)
        placed_exact: set[int] = set()
        placed_inflated: set[int] = set()

        def place(objects: list[fcl.CollisionObject], placed: set[int], i: int) -> fcl.CollisionObject:
            obj = objects[i]
            if i not in placed:
                obj.setRotation(poses[i, :3, :3])
                obj.setTranslation(poses[i, :3, 3])
                placed.add(i)
            return obj

        for k in np.flatnonzero(near):
            i, j = int(self._pair_a[k]), int(self._pair_b[k])
            if j >= n:
                hit = fcl.collide(
                    place(self._inflated, placed_inflated, i),
                    self._obstacle_objects[j - n],
                    self._request,
                    self._result,
                )
                name = self._obstacle_names[j - n]
            else:
                hit = fcl.collide(
                    place(self._exact, placed_exact, i),
                    place(self._exact, placed_exact, j),
                    self._request,
                    self._result,
                )
                name = parts[j].body
            if hit:
                self._result = fcl.CollisionResult()  # a result accumulates hits: start afresh
                return f"{parts[i].body} - {name}"
        return None

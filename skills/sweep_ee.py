"""The end-effector-only sweep: the paper's baseline, searching with the gripper alone.

No arm pad takes part: the gripper's wrist force/torque sensor and its finger
taxels are the only touch sensors, for the guards and for the contacts. The tool
points down, tilted so that the fingertips lead and the gripper body trails above
and behind them, the fingers' lowest point just above the table and the fingers
opened less than the narrowest object is wide (nothing slips between them). It
sweeps straight guarded lines across the region, spaced so that no object of the
size class passes between two of them.

A push at the fingertips is small for a light object (a 0.1 kg bottle slides at
about 0.5 N), far below the wrist force's noise (0.5 N per control period); but it
acts 0.27 m below the sensor, so its torque stands five times further out of the
torque noise. The guard reads the push from the torque about the horizontal axis
across the motion, averaged over four control periods. Pushed that low, an
object slides before it can tip.

On a touch the line stops; the contact is the fingers' leading edge, back by the
stopping distance, anywhere across their width. The tool backs off and rises
above the tallest object expected. It never lands beyond an object on ground not
yet felt (the gripper body would come down on whatever stands there, a stiff
contact): it sweeps the line back from its other end, outside the region,
towards the object, feeling its far side. The gripper body is wider than the
fingers: beside them it keeps clear of every object felt so far (a line stops
short of one, and goes on from the other end). What lies between two objects on
one line is left to the shadow sweep after localization, when they are known
precisely. Its contacts and coverage feed the same clustering and localization
as the whole-body sweep's.

The tool must not tilt much: tilted, the wrist comes down to where tall objects
stand, and above the wrist sensor nothing in this mode would feel them.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass
from functools import lru_cache
from typing import Literal

import numpy as np
import py_trees
from py_trees.common import Status
from scipy.spatial import cKDTree

from robots import model as rm
from robots.kinematics import fk
from robots.robot import Guard, Robot, Trajectory
from robots.snapshot import MotionState, Snapshot
from skills.contact import Contact
from skills.coverage import CoverageMap
from skills.localize.steps import _decimate, _tool_speed_scales
from skills.motion.cartesian import straight_line
from skills.motion.collision import CollisionModel
from skills.motion.obstacles import table_obstacle
from skills.motion.planner import plan_to_pose
from skills.move import motion_kind, still_moving
from skills.probe_guards import window_load
from skills.sweep import _explained_by, search_client, timed
from skills.sweep_plan import SweepParams
from skills.workcell import Workcell

TIP = rm.FINGERTIP_PAD_SIZE[2] / 2  # TCP to the fingertips' lower end, along the tool axis (m)
FINGER_HALF_X = rm.FINGER_SIZE[0] / 2  # a finger's half-width across its pad (m)
UPRIGHT_BODY_M = rm.FINGER_LENGTH  # ending upright, the gripper body's bottom clears the hover height
CONTACT_UP_M = 0.02  # a push meets the fingers about this far above their lowest point (m)
DELAY_S = 0.042  # the push guard's four-period average: about two and a half periods late
STOP_S = 0.05  # the controller's stopping ramp (the robot's stop_time_s)
TAXEL_N = 0.4  # a finger pad's strongest 3 x 3 block this far above its reading at the start (N)
TOOL_PAD = -1  # Contact.pad of a touch the tool's wrist sensor felt: no pad


def _box(centre: tuple[float, float, float], half: tuple[float, float, float], n: int = 5) -> np.ndarray:
    g = np.linspace(-1.0, 1.0, n)
    return np.array([[a, b, c] for a in g for b in g for c in g]) * np.asarray(half) + np.asarray(centre)


@lru_cache(maxsize=8)
def _tool_points(width: float) -> tuple[np.ndarray, np.ndarray]:
    """Points filling the fingers and, apart, the rest of the tool up the wrist, in the TCP frame."""
    body_z = rm.TOOL_OFFSET - rm.FT_THICKNESS  # the TCP to the gripper body's flange end
    bx, by, bz = rm.GRIPPER_BODY_SIZE
    shell = rm.MODEL.pads[10].shape  # the body's pad, around it and under it
    fz, half_t = rm.FINGER_SIZE[2], rm.FINGER_THICKNESS / 2
    halves = (FINGER_HALF_X, half_t, fz / 2)
    fingers = np.vstack([_box((0.0, s * (width / 2 + half_t), TIP - fz / 2), halves) for s in (1.0, -1.0)])
    rest = np.vstack(
        [
            _box((0.0, 0.0, bz / 2 - body_z), (bx / 2, by / 2, bz / 2)),  # the gripper body
            _box((shell.xyz[0], shell.xyz[1], shell.xyz[2] - body_z), tuple(v / 2 for v in shell.size)),
            _box((0.0, 0.0, -rm.TOOL_OFFSET + rm.FT_THICKNESS / 2), (0.045, 0.045, rm.FT_THICKNESS / 2)),
            _box((0.0, 0.0, -rm.TOOL_OFFSET - 0.06), (0.06, 0.06, 0.06)),  # the wrist above the flange
        ]
    )
    return fingers, rest


def tool_rotation(direction: np.ndarray, side: np.ndarray, p: SweepParams) -> np.ndarray:
    """The tool's orientation for a line along `direction`, `side` the unexplored side (x, y units).

    The tool axis leans forward by the tilt (the fingertips lead) and, by the roll, towards
    the unexplored side (the gripper body then hangs over the side swept already).
    """
    d = np.array([direction[0], direction[1], 0.0])
    n = np.array([side[0], side[1], 0.0])
    z = math.tan(math.radians(p.ee_tilt_deg)) * d + math.tan(math.radians(p.ee_roll_deg)) * n
    z = z - np.array([0.0, 0.0, 1.0])
    z /= np.linalg.norm(z)
    y = n - (n @ z) * z
    y /= np.linalg.norm(y)
    return np.stack([np.cross(y, z), y, z], axis=1)


@dataclass(frozen=True)
class ToolFootprint:
    """Where the tool is, seen from above, relative to its TCP (line frame: along, across).

    `lowest`: the fingers' lowest point below the TCP (m). `lead`: how far ahead the fingers'
    lower ends reach; `band`: their extent across (towards the unexplored side positive).
    The body's front stays behind the fingers' (the tilt). `body`, `whole`: (k, 2) points of
    the tool below the
    tallest object expected, the fingers left out of `body` (it must keep clear of known
    objects; the fingers may touch them).
    """

    lowest: float
    lead: float
    band: tuple[float, float]
    body: np.ndarray
    whole: np.ndarray
    front: np.ndarray  # (m, 2): the fingers' leading profile, (along, across) per 1 cm across
    tips: np.ndarray  # (m, 2): the fingers' lower ends, what a lowering lands with

    @property
    def half(self) -> float:
        return 0.5 * (self.band[1] - self.band[0])

    @property
    def body_sparse(self) -> np.ndarray:
        return _sparse(self.body)

    @property
    def whole_sparse(self) -> np.ndarray:
        return _sparse(self.whole)

    @property
    def centre(self) -> float:
        return 0.5 * (self.band[0] + self.band[1])


def _sparse(points: np.ndarray, cell: float = 0.01) -> np.ndarray:
    """One point per cell of a top view: what keeping clear needs, at a fraction of the cost."""
    return np.unique(np.round(points / cell) * cell, axis=0)


@lru_cache(maxsize=8)
def tool_footprint(p: SweepParams, max_height: float) -> ToolFootprint:
    """The footprint of the line pose (the same in every line's own frame)."""
    R = tool_rotation(np.array([1.0, 0.0]), np.array([0.0, 1.0]), p)
    fingers, rest = _tool_points(p.ee_width_m)
    f, b = fingers @ R.T, rest @ R.T
    f = np.column_stack([f, fingers[:, 1]])  # which finger: its side along the closing axis
    lowest = float(f[:, 2].min())
    f[:, 2] -= lowest
    b[:, 2] -= lowest
    # The fingers below the shortest object's top meet whatever of the size class they pass.
    low = f[f[:, 2] <= p.min_object_height - p.ee_tip_height_m - 0.01]
    height = max_height - p.ee_tip_height_m
    body = b[b[:, 2] <= height][:, :2]
    ends = np.vstack([_lower_end(f[half]) for half in (f[:, 3] > 0, f[:, 3] < 0)])
    return ToolFootprint(
        lowest=-lowest,
        lead=float(low[:, 0].max()),
        band=(float(low[:, 1].min()), float(low[:, 1].max())),
        body=body,
        whole=np.vstack([body, f[f[:, 2] <= height][:, :2]]),
        front=_front(ends),
        tips=_sparse(ends),
    )


def _lower_end(points: np.ndarray, up: float = 0.03) -> np.ndarray:
    """A finger's points within `up` of its own lowest one (the roll raises one finger)."""
    return points[points[:, 2] <= points[:, 2].min() + up][:, :2]


def _front(points: np.ndarray, cell: float = 0.01) -> np.ndarray:
    """The leading profile of points (along, across): the foremost along, per cell across."""
    bins = np.round(points[:, 1] / cell).astype(int)
    out = [(float(points[bins == b, 0].max()), float(points[bins == b, 1].mean())) for b in np.unique(bins)]
    return np.array(out)


def tool_pose(
    xy: np.ndarray, direction: np.ndarray, side: np.ndarray, p: SweepParams, z_lowest: float
) -> np.ndarray:
    """The tool pose with its TCP over xy, the fingers' lowest point at z_lowest (world)."""
    pose = np.eye(4)
    pose[:3, :3] = tool_rotation(direction, side, p)
    pose[:3, 3] = (xy[0], xy[1], z_lowest + tool_footprint(p, 0.3).lowest)
    return pose


def in_line_frame(points: np.ndarray, direction: np.ndarray, side: np.ndarray) -> np.ndarray:
    """Line-frame (along, across) offsets (k, 2) to world (x, y) offsets."""
    return np.outer(points[:, 0], direction[:2]) + np.outer(points[:, 1], side[:2])


class ToolLine:
    """A straight tool line timed at a constant tool speed, with trapezoidal ramps at its ends.

    Joint-space timing at one speed scale lets the tool crawl where the joints move fast for
    the distance it covers (near the base); here the dense IK path is followed by its tool
    arc length, so the tool cruises at `speed` all along (less where a joint would exceed
    its limit). Satisfies the robot's Trajectory protocol.
    """

    def __init__(self, path: np.ndarray, base: np.ndarray, speed: float, accel: float = 0.5) -> None:
        path = np.asarray(path, dtype=float)
        tips = np.array([fk(q, rm.TOOL_OFFSET, base)[:3, 3] for q in path])
        flanges = np.array([fk(q, 0.0, base)[:3, 3] for q in path])
        seg = np.maximum(
            np.linalg.norm(np.diff(tips, axis=0), axis=1), np.linalg.norm(np.diff(flanges, axis=0), axis=1)
        )
        seg = np.maximum(seg, 1e-6)
        self._path = path
        self._s = np.concatenate([[0.0], np.cumsum(seg)])
        self._dq_ds = np.diff(path, axis=0) / seg[:, None]
        limit = float(
            np.min(0.9 * np.array(rm.MAX_VELOCITY) / np.maximum(np.abs(self._dq_ds).max(axis=0), 1e-9))
        )
        length = float(self._s[-1])
        v = min(speed, limit)
        ramp = v / accel
        if length < v * ramp:
            v = math.sqrt(accel * length)
            ramp = v / accel
        self._v, self._a, self._ramp, self._length = v, accel, ramp, length
        self._cruise = (length - v * ramp) / v if v > 0 else 0.0
        self.duration = 2 * ramp + self._cruise

    def _arc(self, t: float) -> tuple[float, float]:
        v, a, r = self._v, self._a, self._ramp
        t = min(max(t, 0.0), self.duration)
        if t < r:
            return 0.5 * a * t * t, a * t
        if t < r + self._cruise:
            return 0.5 * a * r * r + v * (t - r), v
        left = self.duration - t
        return self._length - 0.5 * a * left * left, a * left

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        s, ds = self._arc(t)
        k = int(min(max(np.searchsorted(self._s, s, side="right") - 1, 0), len(self._dq_ds) - 1))
        q = self._path[k] + (s - self._s[k]) * self._dq_ds[k]
        return q, self._dq_ds[k] * ds


@dataclass(frozen=True)
class Line:
    """One sweep line: the TCP goes from `start` to `end` (x, y) at sweep height; `side` is the
    unexplored side (unit x, y across the line): the lines are swept in order towards it."""

    start: tuple[float, float]
    end: tuple[float, float]
    side: tuple[float, float]

    @property
    def direction(self) -> np.ndarray:
        d = np.subtract(self.end, self.start)
        return d / max(float(np.linalg.norm(d)), 1e-12)

    @property
    def length(self) -> float:
        return float(np.linalg.norm(np.subtract(self.end, self.start)))

    def reversed(self) -> Line:
        return Line(self.end, self.start, self.side)


def plan_lines(workcell: Workcell, p: SweepParams) -> list[Line]:
    """Lines across the region along y, from the base outwards, alternating direction.

    A line meets every object of the size class whose centre lies within its fingers' band
    grown by the narrowest object's half-width; neighbouring bands so grown overlap. Each
    line starts and ends where no object can stand (outside the region by the widest
    object's half-diagonal and a margin): both ends are free ground to land on.
    """
    fp = tool_footprint(p, workcell.max_object_height)
    reach = fp.half + p.object_min_half_width - p.ee_overlap_m
    (x0, x1), (y0, y1) = workcell.region_x, workcell.region_y
    n = max(1, math.ceil((x1 - x0 - 2 * reach) / (2 * reach) - 1e-9) + 1)
    centres = np.linspace(x0 + reach, x1 - reach, n) if n > 1 else np.array([0.5 * (x0 + x1)])
    outside = p.ee_object_depth_m / 2 * math.sqrt(2) + 0.02  # the widest object's half-diagonal
    lines = []
    for k, c in enumerate(centres):
        x = float(c - fp.centre)  # the TCP, the band centred on c (the side is +x)
        a, b = y0 - outside - fp.lead, y1 + outside + fp.lead
        if k % 2:
            a, b = b, a
        lines.append(Line((x, a), (x, b), (1.0, 0.0)))
    return lines


def push_guard(
    p: SweepParams, base: np.ndarray, start: Snapshot, direction: np.ndarray | None, lowest: float
) -> Guard:
    """Stop on a push at the tool below the wrist, on any strong force, or on the taxels.

    A horizontal push f at the fingers shows in the torque about a horizontal axis as f times
    the sensor's height above the touch: against the motion (`direction`, x, y) about the axis
    across it; from the side (the gripper body passing an object) about the axis along it.
    The torque's horizontal part is averaged over four control periods, then its size read.
    `lowest`: the fingers' lowest point below the TCP.
    """
    lever = float(fk(start.q, 0.0, base)[2, 3] - fk(start.q, rm.TOOL_OFFSET, base)[2, 3]) + lowest
    lever = max(lever - CONTACT_UP_M, 0.05)
    history: deque[np.ndarray] = deque(maxlen=4)
    rest_taxels = np.asarray(start.taxels, dtype=float)
    across = None
    if direction is not None:
        d = np.array([direction[0], direction[1], 0.0])
        across = np.cross((0.0, 0.0, 1.0), d / max(float(np.linalg.norm(d)), 1e-12))

    def guard(snap: Snapshot) -> str | None:
        rot = fk(snap.q, 0.0, base)[:3, :3]
        torque = (rot @ snap.wrench[3:])[:2] / lever
        history.append(torque)
        mean = float(np.linalg.norm(np.mean(history, axis=0)))
        ahead = float(torque @ across[:2]) if across is not None else 0.0
        if mean > p.ee_push_n or ahead > 2 * p.ee_push_n:
            return f"wrist push {mean:.2f} N"
        f = float(np.linalg.norm(snap.wrench[:3]))  # compensated: zero but for contacts
        if f > p.ee_force_n:
            return f"wrist force {f:.1f} N"
        load = float(window_load(snap.taxels, rest_taxels).max())
        if load > TAXEL_N:
            return f"taxels {load:.2f} N"
        return None

    return guard


def _contact(
    points: list[np.ndarray], normal: np.ndarray, q: np.ndarray, time: float, source: str
) -> Contact:
    mid = points[len(points) // 2]
    axis = points[-1] - points[0]
    half = float(np.linalg.norm(axis)) / 2
    return Contact(
        pad=TOOL_PAD,
        time=time,
        q=tuple(float(v) for v in q),
        point=tuple(float(v) for v in mid),
        axis=tuple(float(v) for v in axis / max(2 * half, 1e-12)),
        half_length=half,
        sigma_across=0.008,
        direction=tuple(float(v) for v in normal),
        source=source,
        shape="tool",
        candidates=tuple(tuple(round(float(v), 5) for v in c) for c in points),
        normals=tuple(tuple(round(float(v), 4) for v in normal) for _ in points),
    )


def tool_contact(
    q: np.ndarray, time: float, line: Line, speed: float, p: SweepParams, base: np.ndarray, max_height: float
) -> Contact:
    """A touch the line felt: the fingers' leading edge at the stop, back by the stopping distance.

    The touch is anywhere across the fingers' band (the wrist cannot tell where), at the
    height of their lower ends; `sigma_across` is the stopping distance's spread.
    """
    fp = tool_footprint(p, max_height)
    tcp = fk(q, rm.TOOL_OFFSET, base)[:3, 3]
    d = np.array([*line.direction, 0.0])
    n = np.array([*line.side, 0.0])
    back = speed * (DELAY_S + 0.5 * STOP_S)  # where the fingers were when they met it
    z = base[2, 3] + p.ee_tip_height_m + 0.01
    points = [np.array([*(tcp[:2] + (a - back) * d[:2] + c * n[:2]), z]) for a, c in fp.front]
    return _contact(points, d, q, time, "sweep")


def landing_contact(
    q: np.ndarray, time: float, line: Line, p: SweepParams, base: np.ndarray, max_height: float
) -> Contact:
    """A top the lowering tool landed on: under the fingers' lower ends (pressed from above)."""
    fp = tool_footprint(p, max_height)
    tcp = fk(q, rm.TOOL_OFFSET, base)[:3, 3]
    xy = tcp[:2] + in_line_frame(fp.tips, line.direction, np.array(line.side))
    z = tcp[2] - fp.lowest
    points = [np.array([x, y, z]) for x, y in xy]
    return _contact(points, np.array([0.0, 0.0, -1.0]), q, time, "lower")


@dataclass
class _Move:
    what: str
    path: np.ndarray
    speed_m_s: float
    direction: np.ndarray | None  # the push guard's motion direction; None: a lowering's guard
    guarded: bool = True
    straight: bool = True  # a straight tool line at constant tool speed (else joint-space timing)


class EndEffectorSweep(py_trees.behaviour.Behaviour):
    """Sweep the region with the gripper alone and write every contact felt to `contacts_key`.

    The same blackboard contract as `skills.sweep.SweepTable`: writes `contacts_key`
    (list[Contact], appended as they come) and `coverage_key` (the CoverageMap). Phase
    "tips" (the shadow sweep after localization) has nothing to add: the lines left no
    shadows, every object met was passed over. SUCCESS when the lines are done; FAILURE
    on a protective stop.
    """

    def __init__(
        self,
        name: str,
        workcell: Workcell,
        params: SweepParams | None = None,
        contacts_key: str = "/explore/contacts",
        coverage_key: str | None = None,
        phase: Literal["all", "cane", "tips"] = "all",
        hypotheses_key: str | None = None,
    ) -> None:
        super().__init__(name)
        self.workcell = workcell
        self.params = params or SweepParams(mode="ee_only")
        self.phase = phase
        self.bb = search_client(self, contacts_key, coverage_key, hypotheses_key)
        self._coverage_key = coverage_key
        self._hypotheses_key = hypotheses_key
        self._robot: Robot | None = None
        self._world: CollisionModel | None = None
        self._steps: Iterator[_Move] | None = None
        self._step: _Move | None = None
        self._motion_id = -1
        self.motion_kind: str | None = None  # what the robot time goes to (`tasks.time_ledger`)
        self._result: tuple[bool, str, Snapshot] | None = None
        self.coverage: CoverageMap | None = None
        z0 = workcell.table_height
        self._z_low = z0 + self.params.ee_tip_height_m
        self._z_hover = z0 + workcell.max_object_height + self.params.hover_clearance_m
        self._low = False

    def setup(self, **kwargs) -> None:
        self._robot = kwargs["robot"]

    def initialise(self) -> None:
        assert self._robot is not None, "setup(robot=...) first"
        wc = self.workcell
        base = np.eye(4)
        base[:3, 3] = self._robot.base_position
        self._world = CollisionModel(
            [table_obstacle(wc.table_center, wc.table_size, wc.table_height)], base_pose=base
        )
        resume = self.phase == "tips"
        if not resume or not self.bb.exists("contacts") or self.bb.get("contacts") is None:
            self.bb.contacts = []
        known = self.bb.get("coverage") if self._coverage_key and self.bb.exists("coverage") else None
        self.coverage = known if resume and known is not None else CoverageMap(self.workcell, self.params)
        if self._coverage_key is not None:
            self.bb.coverage = self.coverage
        self._low = False
        self._steps = self._plan()
        self._advance()

    # -- the plan --------------------------------------------------------------------------------
    def _plan(self) -> Iterator[_Move]:
        for k, line in enumerate(plan_lines(self.workcell, self.params)):
            if self.phase != "tips":
                yield from self._line(f"line {k}", line)
                continue
            # After localization: the stretches the line hopped over, where the ground is not
            # known yet, now that the objects felt are known precisely.
            for a, b in self._unexplored(line):
                yield from self._again(f"line {k} again", line, a, b)
        yield from self._rise()
        yield from self._upright()

    def _upright(self) -> Iterator[_Move]:
        """End pointing straight down above everything: the pose the probing skills start from.

        Straight up first (the tool kept as it is), then the turn upright well above the
        tallest object: turning about the TCP swings the gripper body and the wrist.
        """
        assert self._world is not None
        if self._tcp()[2] < self._z_hover - 0.05:
            return  # not above everything: the sweep ended early, leave the arm be
        here = fk(self._q(), rm.TOOL_OFFSET, self._base())
        up = here.copy()
        up[2, 3] = self._z_hover + UPRIGHT_BODY_M + self._footprint().lowest
        yield from self._line_to("up", up, 0.3, None, guarded=False)
        y = np.array([here[0, 1], here[1, 1], 0.0])
        y /= max(float(np.linalg.norm(y)), 1e-9)
        pose = np.eye(4)
        pose[:3, 1], pose[:3, 2] = y, (0.0, 0.0, -1.0)
        pose[:3, 0] = np.cross(y, (0.0, 0.0, -1.0))
        pose[:3, 3] = up[:3, 3]
        turn = straight_line(
            self._world, self._q(), pose, keep_orientation=False, gripper_width=self.params.ee_width_m
        )
        if len(turn.path) >= 2:
            yield _Move("upright", turn.path, 0.3, None, guarded=False, straight=False)

    def _unexplored(self, line: Line) -> list[tuple[float, float]]:
        """(from, to) TCP positions along the line whose fingers would pass unexplored cells."""
        assert self.coverage is not None
        p, fp, cov = self.params, self._footprint(), self.coverage
        d, n = line.direction, np.array(line.side)
        rel = np.stack([cov.x - line.start[0], cov.y - line.start[1]], axis=1)
        along, across = rel @ d, rel @ n
        r = p.object_min_half_width
        near = (across >= fp.band[0] - r) & (across <= fp.band[1] + r) & cov.unexplored
        need = np.sort(along[near] - fp.lead)
        if len(need) < p.min_unexplored_cells:
            return []
        groups = np.split(need, np.flatnonzero(np.diff(need) > 0.05) + 1)
        out = []
        for g in groups:
            if len(g) >= p.min_unexplored_cells:
                out.append((max(0.0, float(g[0]) - r - 0.02), float(g[-1]) + r))
        return out

    def _line(self, label: str, line: Line) -> Iterator[_Move]:
        """Sweep one line from its start; on a touch, sweep it back from its other end.

        Positions along the line are distances s of the TCP from its start. The tool only
        ever lands at the line's ends, outside the region: the body behind the fingers then
        passes only over ground the fingers have just passed, and beside them over the side
        swept already, where it keeps clear of what was felt. A pass stopped by a touch, or
        where the body would come near an object felt, goes on from the other end towards
        it; what lies between two objects on one line is left to the shadow sweep.
        """
        fp, r = self._footprint(), self.params.object_min_half_width
        # Forward, until the fingers have passed the region's far side.
        region_end = self._region_along(line)
        stop = yield from self._pass(label, line, region_end - fp.lead + r)
        if stop is None:
            return
        back = line.reversed()
        # Backward, until the fingers' front would reach where the forward pass stopped.
        yield from self._pass(f"{label} back", back, line.length - stop - 2 * fp.lead)

    def _region_along(self, line: Line) -> float:
        """How far along the line the region's far side is (m)."""
        (x0, x1), (y0, y1) = self.workcell.region_x, self.workcell.region_y
        corners = np.array([(x, y) for x in (x0, x1) for y in (y0, y1)]) - np.array(line.start)
        return float(np.max(corners @ line.direction))

    def _pass(self, label: str, line: Line, s_end: float) -> Iterator[_Move]:
        """Land at the line's start and sweep towards s_end; where it stopped short, or None."""
        landed = yield from self._land(label, line, 0.0, s_end, free=True)
        if landed is None:
            return 0.0
        clear = self._clear_until(line, landed, s_end)
        touch = yield from self._sweep_to(label, line, clear)
        if touch is not None:
            return touch
        if clear < s_end - 0.01:  # the body would come near something felt
            yield from self._rise()
            return clear
        return None

    def _again(self, label: str, line: Line, s_from: float, s_to: float) -> Iterator[_Move]:
        """The shadow sweep's pass over a stretch left between objects: land clear, sweep on."""
        s: float | None = s_from
        while s is not None and s < s_to - 0.02:
            s = yield from self._land(label, line, s, s_to, free=False)
            if s is None:
                return
            clear = self._clear_until(line, s, s_to)
            touch = yield from self._sweep_to(label, line, clear)
            s = (touch if touch is not None else clear) + 0.01

    def _land(self, label: str, line: Line, s: float, length: float, free: bool) -> Iterator[_Move]:
        """Down onto the first spot from s on where the tool lands clear of what was felt; its s, or None."""
        p = self.params
        while True:
            spot = self._next_clear(line, s, length, known_ground=not (free and s == 0.0))
            if spot is None:
                return None
            if not (yield from self._over(label, line, spot)):
                return None
            low = self._pose(line, spot, self._z_low)
            speed = p.ee_free_lower_speed_m_s if free and spot == 0.0 else p.ee_lower_speed_m_s
            yield from self._line_to(f"{label}: lower", low, speed, None)
            touched, _, snap = self._last()
            self._low = True
            if not touched:
                return spot
            t = snap.motion.stop_time or snap.time
            self._record(landing_contact(snap.q, t, line, p, self._base(), self.workcell.max_object_height))
            yield from self._rise()
            s = spot + 0.05

    def _sweep_to(self, label: str, line: Line, s_end: float) -> Iterator[_Move]:
        """Along the line to s_end; on a touch, record it, back off, rise; the touch's s, or None."""
        p = self.params
        assert self.coverage is not None
        fp = self._footprint()
        d, n = line.direction, np.array(line.side)
        start = self._tcp()[:2]
        yield from self._line_to(f"{label}: sweep", self._pose(line, s_end, self._z_low), p.ee_speed_m_s, d)
        touched, _, snap = self._last()
        stop = fk(snap.q, rm.TOOL_OFFSET, self._base())[:2, 3]
        shift = fp.lead * d + fp.centre * n  # the TCP to the middle of the fingers' front
        self.coverage.mark_band(start + shift, stop + shift, fp.half)
        if not touched:
            return None
        t = snap.motion.stop_time or snap.time
        contact = tool_contact(
            snap.q, t, line, p.ee_speed_m_s, p, self._base(), self.workcell.max_object_height
        )
        self._record(contact)
        self.coverage.explain([contact.point])
        s_stop = float((stop - np.array(line.start)) @ d)
        back = self._pose(line, s_stop - p.ee_backoff_m, self._z_low)
        yield from self._line_to(f"{label}: back off", back, p.ee_speed_m_s, None, guarded=False)
        yield from self._rise()
        return s_stop

    def _over(self, label: str, line: Line, s: float) -> Iterator[_Move]:
        """Above everything expected, to the hover pose at s; False if no motion gets there."""
        assert self._robot is not None and self._world is not None
        p = self.params
        yield from self._rise()
        target = self._pose(line, s, self._z_hover)
        here = self._tcp()
        if here[2] < self._z_hover - 0.02 and not self._low:  # wherever another skill left it: up first
            up = fk(self._q(), rm.TOOL_OFFSET, self._base())
            up[2, 3] = self._z_hover + UPRIGHT_BODY_M
            yield from self._line_to("up", up, 0.3, None, guarded=False)
            here = self._tcp()
        if here[2] > self._z_hover - 0.02:  # a straight move above everything
            line_move = straight_line(
                self._world, self._q(), target, keep_orientation=False, gripper_width=p.ee_width_m
            )
            if line_move.ok:
                path = _decimate(line_move.path, self._base(), 0.01)
                yield _Move(f"{label}: over", path, p.ee_move_speed_m_s, None, guarded=False, straight=False)
                return True
        result = plan_to_pose(
            self._world, self._q(), target, time_budget_s=1.0, seed=0, gripper_width=p.ee_width_m
        )
        if not result.ok or result.path is None:
            self.feedback_message = f"{label}: cannot reach the line: {result.reason}"
            return False
        yield _Move(f"{label}: over", result.path, p.ee_move_speed_m_s, None, guarded=False, straight=False)
        return True

    # -- what the tool must keep clear of --------------------------------------------------------
    def _occupied(self) -> cKDTree | None:
        """Where the objects felt so far may stand (a tree of x, y points), or None if nothing was felt."""
        depth = self.params.ee_object_depth_m
        known = self._known()
        parts = []
        for h in known:  # a localized object: its footprint
            c, si = math.cos(h.yaw), math.sin(h.yaw)
            half = np.asarray(h.size) / 2
            g = np.array([(a, b) for a in np.linspace(-1, 1, 9) for b in np.linspace(-1, 1, 9)]) * half
            parts.append(g @ np.array([[c, si], [-si, c]]) + np.asarray(h.position))
        for c in self.bb.contacts:
            if any(_explained_by(h, c) for h in known):
                continue
            if c.source == "lower":  # a top: the object is around the spot the tool landed on
                g = np.linspace(-depth / 2, depth / 2, 7)
                ring = np.array([(a, b) for a in g for b in g])
                parts.append((c.candidate_points()[:, None, :2] + ring[None, :, :]).reshape(-1, 2))
            elif c.source == "sweep":  # beyond the touch, up to the widest object ahead or aside
                parts.append((c.candidate_points()[:, None, :2] + self._ahead(c.direction)).reshape(-1, 2))
        return cKDTree(np.concatenate(parts)) if parts else None

    def _clear(self, line: Line, s: float, points: np.ndarray, tree: cKDTree | None, gap: float) -> bool:
        if tree is None:
            return True
        origin = np.array(line.start) + s * line.direction
        xy = origin + in_line_frame(points, line.direction, np.array(line.side))
        distance, _ = tree.query(xy, k=1, distance_upper_bound=gap)
        return bool(np.all(np.isinf(distance)))

    def _next_clear(self, line: Line, s: float, length: float, known_ground: bool = True) -> float | None:
        """The first s from here on where the whole tool, lowered, keeps clear of what was felt
        (and, `known_ground`, lands on no ground the sweeps have not explored)."""
        tree, fp, gap = self._occupied(), self._footprint(), self.params.ee_body_clearance_m
        while s < length - 0.02:
            if self._clear(line, s, fp.whole_sparse, tree, gap) and (
                not known_ground or self._explored_under(line, s)
            ):
                return s
            s += 0.01
        return None

    def _explored_under(self, line: Line, s: float) -> bool:
        """Whether no object of the size class can stand unknown under the body lowered at s.

        The fingers may land on an unknown top (the wrist feels it, the object is only pressed
        down); the body, stiffer and wider, must not."""
        assert self.coverage is not None
        cov, fp = self.coverage, self._footprint()
        origin = np.array(line.start) + s * line.direction
        xy = origin + in_line_frame(fp.body_sparse, line.direction, np.array(line.side))
        distance, _ = cKDTree(xy).query(
            np.stack([cov.x, cov.y], axis=1), distance_upper_bound=self.params.ee_object_depth_m / 2
        )
        under = np.isfinite(distance)
        return not bool(np.any(cov.unexplored[under]))

    def _clear_until(self, line: Line, s: float, length: float) -> float:
        """How far along the line from s the body stays clear of what was felt (the fingers may touch)."""
        tree, fp, gap = self._occupied(), self._footprint(), self.params.ee_body_clearance_m
        while s < length:
            if not self._clear(line, min(s + 0.01, length), fp.body_sparse, tree, gap):
                return s
            s += 0.01
        return length

    def _ahead(self, direction: tuple[float, float, float]) -> np.ndarray:
        """Offsets (k, 2) where the object touched may be: up to its depth ahead of the touch,
        and half its width aside (the touch is somewhere along the fingers' front: an object
        reaching far beyond the band's ends would have met a neighbouring line's fingers)."""
        depth = self.params.ee_object_depth_m
        d = np.array(direction[:2]) / max(float(np.hypot(*direction[:2])), 1e-12)
        n = np.array([-d[1], d[0]])
        ahead = np.arange(0.0, depth + 1e-9, 0.01)
        aside = np.arange(-depth / 4, depth / 4 + 1e-9, 0.01)
        return np.array([a * d + b * n for a in ahead for b in aside])[None, :, :]

    def _known(self) -> list:
        """The localized hypotheses (objects known precisely), when the task hands them over."""
        if self._hypotheses_key is None or not self.bb.exists("hypotheses"):
            return []
        return [h for h in self.bb.get("hypotheses") or [] if h.localized]

    def _footprint(self) -> ToolFootprint:
        return tool_footprint(self.params, self.workcell.max_object_height)

    def _pose(self, line: Line, s: float, z_lowest: float) -> np.ndarray:
        xy = np.array(line.start) + s * line.direction
        return tool_pose(xy, line.direction, np.array(line.side), self.params, z_lowest)

    def _rise(self) -> Iterator[_Move]:
        if not self._low:
            return
        here = fk(self._q(), rm.TOOL_OFFSET, self._base())
        up = here.copy()
        up[2, 3] += self._z_hover - self._z_low
        yield from self._line_to("rise", up, 0.3, None, guarded=False)
        self._low = False

    def _line_to(
        self, what: str, pose: np.ndarray, speed: float, direction: np.ndarray | None, guarded: bool = True
    ) -> Iterator[_Move]:
        assert self._world is not None
        line = straight_line(self._world, self._q(), pose, gripper_width=self.params.ee_width_m)
        if len(line.path) < 2:
            assert self._robot is not None
            self._result = (False, f"no line: {line.reason}", self._robot.sense())
            return
        yield _Move(what, line.path, speed, direction, guarded)

    # -- helpers ---------------------------------------------------------------------------------
    def _record(self, contact: Contact) -> None:
        self.bb.contacts = [*self.bb.contacts, contact]

    def _last(self) -> tuple[bool, str, Snapshot]:
        assert self._result is not None
        return self._result

    def _base(self) -> np.ndarray:
        assert self._world is not None
        return self._world.base_pose

    def _q(self) -> np.ndarray:
        assert self._robot is not None
        return self._robot.commanded_q

    def _tcp(self) -> np.ndarray:
        return fk(self._q(), rm.TOOL_OFFSET, self._base())[:3, 3]

    # -- the tick --------------------------------------------------------------------------------
    def _advance(self) -> bool:
        assert self._robot is not None and self._steps is not None
        self._step = next(self._steps, None)
        if self._step is None:
            return False
        robot, step = self._robot, self._step
        if robot.sense().gripper_width > self.params.ee_width_m + 0.003:
            robot.set_gripper(self.params.ee_width_m)
        path = np.vstack([robot.commanded_q, step.path[1:]])
        if step.straight:
            trajectory: Trajectory = ToolLine(path, self._base(), step.speed_m_s)
        else:
            trajectory = timed(path, _tool_speed_scales(path, step.speed_m_s, self._base()))
        guard = (
            push_guard(self.params, self._base(), robot.sense(), step.direction, self._footprint().lowest)
            if step.guarded
            else None
        )
        self._motion_id = robot.execute(trajectory, guard)
        self.feedback_message = step.what
        self.motion_kind = motion_kind(step.what)
        return True

    def update(self) -> Status:
        robot = self._robot
        assert robot is not None
        if self._step is None:
            return Status.SUCCESS
        snap = robot.sense()
        waiting = still_moving(snap, self._motion_id)
        if waiting is Status.FAILURE:
            self.feedback_message = f"protective stop: {snap.motion.reason}"
        if waiting is not None:
            return waiting
        motion = snap.motion
        self._result = (motion.state is MotionState.GUARD_STOP, motion.reason, snap)
        return Status.RUNNING if self._advance() else Status.SUCCESS

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID and self._robot is not None:
            self._robot.stop(f"{self.name} cancelled")

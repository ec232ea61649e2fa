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
across the motion, averaged over three control periods. Pushed that low, an
object slides before it can tip.

On a touch the line stops; the contact is the fingers' leading edge, back by the
stopping distance, anywhere across their width. The tool backs off, rises above
the tallest object expected, hops past the object (guarded landing: a top met
from above is a contact too, and the landing moves on) and goes on along the
line. Its contacts and coverage feed the same clustering and localization as
the whole-body sweep's.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Literal

import numpy as np
import py_trees
from py_trees.common import Access, Status

from robots import model as rm
from robots.kinematics import fk
from robots.robot import Guard, Robot, Trajectory
from robots.snapshot import MotionState, Snapshot
from skills.contact import Contact
from skills.coverage import CoverageMap
from skills.localize import _decimate, _tool_speed_scale, window_load
from skills.motion.cartesian import straight_line
from skills.motion.collision import CollisionModel
from skills.motion.obstacles import table_obstacle
from skills.motion.planner import plan_to_pose
from skills.move import REST_SPEED
from skills.sweep import timed
from skills.sweep_plan import SweepParams
from skills.workcell import Workcell

TIP = rm.FINGERTIP_PAD_SIZE[2] / 2  # TCP to the fingertips' lower end, along the tool axis (m)
FINGER_HALF_X = rm.FINGER_SIZE[0] / 2  # a finger's half-width across its pad (m)
FINGER_OUT = rm.FINGER_SIZE[1] + rm.FINGERTIP_PAD_SIZE[1]  # pad face to the finger's outer face (m)
LEVER_M = rm.TOOL_OFFSET + TIP  # the F/T sensor's origin to the fingertips' lower end (m)
DELAY_S = 0.033  # the push guard's three-period average: about two periods late
PUSHED_M = 0.006  # how far a light object gives before the push reaches the guard's force
TAXEL_N = 0.4  # a finger pad's strongest 3 x 3 block this far above its reading at the start (N)
TOOL_PAD = -1  # Contact.pad of a touch the tool's wrist sensor felt: no pad


def swath_half(p: SweepParams) -> float:
    """Half the fingers' extent across the line (m): pads apart by the opening, plus the fingers."""
    return p.ee_width_m / 2 + FINGER_OUT


def front_lead(p: SweepParams) -> float:
    """How far ahead of the TCP (horizontally) the fingers' lowest leading edge is (m)."""
    t = math.radians(p.ee_tilt_deg)
    return TIP * math.sin(t) + FINGER_HALF_X * math.cos(t)


def tool_pose(xy: np.ndarray, direction: np.ndarray, p: SweepParams, z_lowest: float) -> np.ndarray:
    """The tool pose over xy, tilted towards `direction` (x, y), the fingers' lowest point at z_lowest.

    The fingers close across the line; the tool axis leans forward by the tilt, so the
    fingertips lead and the gripper body trails behind and above them.
    """
    t = math.radians(p.ee_tilt_deg)
    d = np.array([direction[0], direction[1], 0.0]) / max(float(np.hypot(*direction[:2])), 1e-12)
    z = math.sin(t) * d + np.array([0.0, 0.0, -math.cos(t)])
    y = np.array([-d[1], d[0], 0.0])
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2] = np.cross(y, z), y, z
    # The fingers' lowest point: the fingertip end's trailing edge.
    lowest = TIP * math.cos(t) + FINGER_HALF_X * math.sin(t)
    pose[:3, 3] = (xy[0], xy[1], z_lowest + lowest)
    return pose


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
    """One sweep line: the TCP goes from `start` to `end` (x, y) at sweep height."""

    start: tuple[float, float]
    end: tuple[float, float]

    @property
    def direction(self) -> np.ndarray:
        d = np.subtract(self.end, self.start)
        return d / max(float(np.linalg.norm(d)), 1e-12)


def plan_lines(workcell: Workcell, p: SweepParams, max_half_width: float = 0.06) -> list[Line]:
    """Lines across the region along y, alternating direction, spaced so nothing passes between.

    A line meets every object of the size class whose centre lies within the fingers' half
    extent plus the narrowest object's half-width of it. Each line starts where no object
    can stand (outside the region by the widest object and a margin) and ends when its
    leading edge has reached the far side of the region less the narrowest half-width.
    """
    reach = swath_half(p) + p.object_min_half_width - p.ee_overlap_m
    (x0, x1), (y0, y1) = workcell.region_x, workcell.region_y
    n = max(1, math.ceil((x1 - x0 - 2 * reach) / (2 * reach) - 1e-9) + 1)
    xs = np.linspace(x0 + reach, x1 - reach, n) if n > 1 else np.array([0.5 * (x0 + x1)])
    lead = front_lead(p)
    outside = max_half_width * math.sqrt(2) + 0.02 + lead
    lines = []
    for k, x in enumerate(xs):
        a, b = y0 - outside, y1 - p.object_min_half_width - lead
        if k % 2:
            a, b = y1 + outside, y0 + p.object_min_half_width + lead
        lines.append(Line((float(x), a), (float(x), b)))
    return lines


def push_guard(p: SweepParams, base: np.ndarray, start: Snapshot, direction: np.ndarray | None) -> Guard:
    """Stop on a push at the fingertips against `direction` (x, y), on any force, or on the taxels.

    direction None (lowering): any torque about a horizontal axis, as a push there would make.
    """
    history: deque[float] = deque(maxlen=3)
    rest_taxels = np.asarray(start.taxels, dtype=float)
    across = None
    if direction is not None:
        d = np.array([direction[0], direction[1], 0.0])
        across = np.cross((0.0, 0.0, 1.0), d / max(float(np.linalg.norm(d)), 1e-12))

    def guard(snap: Snapshot) -> str | None:
        rot = fk(snap.q, 0.0, base)[:3, :3]
        force = rot @ snap.wrench[:3]
        torque = rot @ snap.wrench[3:]
        push = float(torque @ across) if across is not None else float(np.hypot(*torque[:2]))
        push /= LEVER_M
        history.append(push)
        mean = float(np.mean(history))
        if mean > p.ee_push_n or push > 2 * p.ee_push_n:
            return f"wrist push {mean:.2f} N"
        f = float(np.linalg.norm(force))
        if f > p.ee_force_n:
            return f"wrist force {f:.1f} N"
        load = float(window_load(snap.taxels, rest_taxels).max())
        if load > TAXEL_N:
            return f"taxels {load:.2f} N"
        return None

    return guard


def tool_contact(
    q: np.ndarray, time: float, direction: np.ndarray, speed: float, p: SweepParams, base: np.ndarray
) -> Contact:
    """A touch the line felt: the fingers' leading edge at the stop, back by the stopping distance.

    The touch is anywhere across the fingers' width (the wrist cannot tell where), at the
    height of their lower ends; `sigma_across` is the stopping distance's spread.
    """
    tcp = fk(q, rm.TOOL_OFFSET, base)
    d = np.array([direction[0], direction[1], 0.0])
    d /= max(float(np.linalg.norm(d)), 1e-12)
    y = np.array([-d[1], d[0], 0.0])
    back = speed * (DELAY_S + 0.5 * 0.05) + PUSHED_M
    front = tcp[:3, 3] + (front_lead(p) - back) * d
    front[2] = base[2, 3] + p.ee_tip_height_m + 0.01
    half = swath_half(p)
    candidates = [front + s * y for s in np.linspace(-half, half, max(2, math.ceil(2 * half / 0.01) + 1))]
    return Contact(
        pad=TOOL_PAD,
        time=time,
        q=tuple(float(v) for v in q),
        point=tuple(float(v) for v in front),
        axis=tuple(float(v) for v in y),
        half_length=half,
        sigma_across=0.008,
        direction=tuple(float(v) for v in d),
        source="sweep",
        shape="tool",
        candidates=tuple(tuple(round(float(v), 5) for v in c) for c in candidates),
        normals=tuple(tuple(round(float(v), 4) for v in d) for _ in candidates),
    )


def landing_contact(q: np.ndarray, time: float, p: SweepParams, base: np.ndarray) -> Contact:
    """A top the lowering tool landed on: under its fingers' lower ends (pressed from above)."""
    tcp = fk(q, rm.TOOL_OFFSET, base)
    end = tcp[:3, 3] + TIP * tcp[:3, 2]
    half = swath_half(p)
    y = tcp[:3, 1]
    candidates = [end + s * y for s in np.linspace(-half, half, 5)]
    return Contact(
        pad=TOOL_PAD,
        time=time,
        q=tuple(float(v) for v in q),
        point=tuple(float(v) for v in end),
        axis=tuple(float(v) for v in y),
        half_length=half,
        sigma_across=0.008,
        direction=(0.0, 0.0, -1.0),
        source="lower",
        shape="tool",
        candidates=tuple(tuple(round(float(v), 5) for v in c) for c in candidates),
        normals=tuple((0.0, 0.0, -1.0) for _ in candidates),
    )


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
        self.bb = self.attach_blackboard_client(name)
        self.bb.register_key("contacts", Access.WRITE, remap_to=contacts_key)
        self._coverage_key = coverage_key
        if coverage_key is not None:
            self.bb.register_key("coverage", Access.WRITE, remap_to=coverage_key)
        self._robot: Robot | None = None
        self._world: CollisionModel | None = None
        self._steps: Iterator[_Move] | None = None
        self._step: _Move | None = None
        self._motion_id = -1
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
        if self.phase == "tips":
            return
        for k, line in enumerate(plan_lines(self.workcell, self.params)):
            yield from self._line(k, line)
        yield from self._rise()

    def _line(self, k: int, line: Line) -> Iterator[_Move]:
        """Sweep one line, hopping over every object met."""
        p = self.params
        d = line.direction
        end = np.array(line.end)
        pos = np.array(line.start)
        free = True  # the line starts outside the region: nothing stands there
        while float((end - pos) @ d) > 0.02:
            landed = yield from self._land(f"line {k}", pos, d, end, free)
            if landed is None:
                return
            stop = yield from self._sweep_to(f"line {k}", end, d)
            if stop is None:
                return
            pos, free = stop + p.ee_hop_m * d, False

    def _land(
        self, label: str, pos: np.ndarray, d: np.ndarray, end: np.ndarray, free: bool
    ) -> Iterator[_Move]:
        """Over pos, then down to sweep height, guarded; the position landed at, or None."""
        p = self.params
        while float((end - pos) @ d) > 0.02:
            if not (yield from self._over(label, pos, d)):
                return None
            low = tool_pose(pos, d, p, self._z_low)
            speed = p.ee_free_lower_speed_m_s if free else p.ee_lower_speed_m_s
            yield from self._line_to(f"{label}: lower", low, speed, None)
            touched, _, snap = self._last()
            self._low = True
            if not touched:
                return pos
            assert self._robot is not None
            self._record(landing_contact(snap.q, snap.motion.stop_time or snap.time, p, self._base()))
            yield from self._rise()
            pos = pos + 0.05 * d
        return None

    def _sweep_to(self, label: str, end: np.ndarray, d: np.ndarray) -> Iterator[_Move]:
        """Along the line to end; on a touch, record it, back off, rise; the TCP's stop (x, y), or None."""
        p = self.params
        assert self.coverage is not None
        start = self._tcp()[:2]
        yield from self._line_to(f"{label}: sweep", tool_pose(end, d, p, self._z_low), p.ee_speed_m_s, d)
        touched, _, snap = self._last()
        stop = fk(snap.q, rm.TOOL_OFFSET, self._base())[:2, 3]
        lead = front_lead(p)
        self.coverage.mark_band(start + lead * d, stop + lead * d, swath_half(p))
        if not touched:
            return None
        contact = tool_contact(snap.q, snap.motion.stop_time or snap.time, d, p.ee_speed_m_s, p, self._base())
        self._record(contact)
        self.coverage.explain([contact.point])
        back = tool_pose(stop - p.backoff_m * d, d, p, self._z_low)
        yield from self._line_to(f"{label}: back off", back, p.ee_speed_m_s, None, guarded=False)
        yield from self._rise()
        return stop

    def _over(self, label: str, pos: np.ndarray, d: np.ndarray) -> Iterator[_Move]:
        """Above everything expected, to the hover pose over pos; False if no motion gets there."""
        assert self._robot is not None and self._world is not None
        p = self.params
        yield from self._rise()
        target = tool_pose(pos, d, p, self._z_hover)
        here = self._tcp()
        if here[2] > self._z_hover - 0.02:  # a straight move above everything
            line = straight_line(
                self._world, self._q(), target, keep_orientation=False, gripper_width=p.ee_width_m
            )
            if line.ok:
                path = _decimate(line.path, self._base(), 0.01)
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
            trajectory = timed(path, _tool_speed_scale(path, step.speed_m_s, self._base()))
        guard = push_guard(self.params, self._base(), robot.sense(), step.direction) if step.guarded else None
        self._motion_id = robot.execute(trajectory, guard)
        self.feedback_message = step.what
        return True

    def update(self) -> Status:
        robot = self._robot
        assert robot is not None
        if self._step is None:
            return Status.SUCCESS
        snap = robot.sense()
        motion = snap.motion
        if motion.motion_id != self._motion_id or motion.state is MotionState.MOVING:
            return Status.RUNNING
        if motion.state is MotionState.PROTECTIVE_STOP:
            self.feedback_message = f"protective stop: {motion.reason}"
            return Status.FAILURE
        if motion.state is MotionState.GUARD_STOP and np.max(np.abs(snap.qd)) > REST_SPEED:
            return Status.RUNNING
        self._result = (motion.state is MotionState.GUARD_STOP, motion.reason, snap)
        return Status.RUNNING if self._advance() else Status.SUCCESS

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID and self._robot is not None:
            self._robot.stop(f"{self.name} cancelled")

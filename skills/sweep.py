"""The Sweep Table behaviour: cane-like arcs that stop on touch and pass over what they feel.

Each arc: lower the arm into the sweep shape at the arc's start, rotate the
base towards its end at a gentle speed, guarded by every pad. On a touch the
controller stops the arm within one control period; the behaviour records
where it was touched, backs off along the arc, lifts the arm, hops past the
object, lowers again (guarded: an object under the arm is felt from above) and
goes on. `update()` only polls; every motion is the robot controller's.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterator

import numpy as np
import py_trees
from py_trees.common import Access, Status

from robots import model as rm
from robots.robot import Robot
from robots.snapshot import MotionState
from skills.contact import Contact, estimate_contact, pad_motion
from skills.guards import GuardSpec, make_guard
from skills.motion.timing import time_path
from skills.move import REST_SPEED
from skills.sweep_plan import Arc, SweepParams, arm_pose, lifted_pose, outer_radius, plan_arcs
from skills.workcell import Workcell

PAD_GUARD = GuardSpec()


def _base(robot: Robot) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = robot.base_position
    return T


class SweepTable(py_trees.behaviour.Behaviour):
    """Sweep the region arc by arc and write every contact felt to `contacts_key`.

    Reads: the skin calibration at `calibration_key`.
    Writes: `contacts_key` (list[Contact], appended as they come).
    SUCCESS when every arc is done; FAILURE on a protective stop.
    """

    def __init__(
        self,
        name: str,
        workcell: Workcell,
        params: SweepParams | None = None,
        contacts_key: str = "/explore/contacts",
        calibration_key: str = "/skin/calibration",
        pads: tuple[int, ...] = tuple(range(11)),
    ) -> None:
        super().__init__(name)
        self.workcell = workcell
        self.params = params or SweepParams()
        self.guard_spec = GuardSpec(pads=pads)
        self.bb = self.attach_blackboard_client(name)
        self.bb.register_key("contacts", Access.WRITE, remap_to=contacts_key)
        self.bb.register_key("calibration", Access.READ, remap_to=calibration_key)
        self._robot: Robot | None = None
        self._steps: Iterator[tuple[str, np.ndarray, float, bool]] | None = None
        self._current: tuple[str, np.ndarray, float, bool] | None = None
        self._motion_id = -1
        self._touched: deque[Contact] = deque()
        self._arc: Arc | None = None
        self._label = ""

    def setup(self, **kwargs) -> None:
        self._robot = kwargs["robot"]

    def initialise(self) -> None:
        assert self._robot is not None, "setup(robot=...) first"
        self.bb.contacts = []
        self._steps = self._plan()
        self._start_next()

    # Each step: (what, joint target, speed scale, guarded). A generator, so that what happens
    # next depends on what was felt. One arc is swept from its start until a touch, then from
    # its end back until a touch; the stretch between the two touches may hide more objects
    # (a long arm is blocked by the first object it meets), so the arm lands in its middle and
    # sweeps both ways, recursively, until every unfelt stretch is too short to hide one.
    def _plan(self) -> Iterator[tuple[str, np.ndarray, float, bool]]:
        p = self.params
        for k, arc in enumerate(plan_arcs(self.workcell, p)):
            self._arc, self._label = arc, f"arc {k}"
            start, end = self._shape(arc.pan_from), self._shape(arc.pan_to)
            if k == 0:  # from wherever the arm is, through the arm straight up, never low over the table
                yield "up", np.array([arc.pan_from, -math.pi / 2, 0.0, *start[3:]]), p.move_speed_scale, False
            # The arc's ends lie outside the region for every pad, so landing there is safe.
            yield from self._land(arc.pan_from)
            first = yield from self._sweep_until_touch(arc.pan_to)
            if first is not None:
                yield from self._land(arc.pan_to)
                last = yield from self._sweep_until_touch(first)
                if last is not None:
                    yield from self._explore_gap(first, last)
            yield f"{self._label}: rise at the end", lifted_pose(end, p), p.move_speed_scale, False

    def _shape(self, pan: float) -> np.ndarray:
        return arm_pose(pan, self._arc.elbow_z, self._arc.wrist_z, self.workcell.table_height)

    def _land(self, pan: float):
        """Lift (if low), move over `pan` and lower onto it, guarded: a touch means something is under."""
        p = self.params
        low = self._shape(pan)
        here = self._robot_q()
        if here[1] > low[1] - p.lift_rad / 2:  # the arm is low: lift first
            yield (
                f"{self._label}: lift",
                lifted_pose(self._shape(float(here[0])), p),
                p.move_speed_scale,
                False,
            )
        yield f"{self._label}: over", lifted_pose(low, p), p.move_speed_scale, False
        yield f"{self._label}: lower", low, self._scale(low, p.lower_speed_m_s, joint=1), True

    def _sweep_until_touch(self, pan: float):
        """Sweep towards `pan`; returns the base angle of the first touch (backed off from it), or None."""
        p = self.params
        target = self._shape(pan)
        yield f"{self._label}: sweep", target, self._scale(target, p.speed_m_s, joint=0), True
        if not self._touched:
            return None
        self._touched.clear()
        touched_at = float(self._robot_q()[0])
        direction = math.copysign(1.0, pan - touched_at)
        back = self._shape(touched_at - direction * math.radians(p.backoff_deg))
        yield f"{self._label}: back off", back, 0.1, False
        return touched_at

    def _explore_gap(self, a: float, b: float):
        """Feel the stretch between two touches at base angles a and b."""
        p = self.params
        if abs(b - a) < math.radians(p.min_gap_deg):
            return
        middle = 0.5 * (a + b)
        yield from self._land(middle)
        if self._touched:  # landed on an object's top: split around it
            self._touched.clear()
            half = math.radians(p.min_gap_deg) / 2
            yield from self._explore_gap(a, middle - math.copysign(half, b - a))
            yield from self._explore_gap(middle + math.copysign(half, b - a), b)
            return
        towards_a = yield from self._sweep_until_touch(a)
        if towards_a is not None and abs(towards_a - a) >= math.radians(p.min_gap_deg):
            yield from self._explore_gap(a, towards_a)
            yield from self._land(middle)  # back to where the arm was low and free
        towards_b = yield from self._sweep_until_touch(b)
        if towards_b is not None:
            yield from self._explore_gap(towards_b, b)

    def _robot_q(self) -> np.ndarray:
        assert self._robot is not None
        return self._robot.commanded_q

    @staticmethod
    def _scale(q: np.ndarray, speed_m_s: float, joint: int) -> float:
        """The speed scale that moves the farthest pad at speed_m_s when `joint` turns."""
        omega = speed_m_s / outer_radius(q)
        return min(1.0, omega / rm.MAX_VELOCITY[joint])

    def _start_next(self) -> bool:
        assert self._robot is not None and self._steps is not None
        self._current = next(self._steps, None)
        if self._current is None:
            return False
        what, target, scale, guarded = self._current
        robot = self._robot
        path = np.vstack([robot.commanded_q, target])
        calibration = self.bb.calibration
        guard = make_guard(self.guard_spec, calibration, robot.sense()) if guarded else None
        self._motion_id = robot.execute(time_path(path, speed_scale=scale), guard)
        self.feedback_message = what
        return True

    def update(self) -> Status:
        robot = self._robot
        assert robot is not None
        snap = robot.sense()
        motion = snap.motion
        if motion.motion_id != self._motion_id or motion.state is MotionState.MOVING:
            return Status.RUNNING
        if motion.state is MotionState.PROTECTIVE_STOP:
            self.feedback_message = f"protective stop: {motion.reason}"
            return Status.FAILURE
        if motion.state is MotionState.GUARD_STOP:
            if np.max(np.abs(snap.qd)) > REST_SPEED:
                return Status.RUNNING
            self._record(snap)
        return Status.RUNNING if self._start_next() else Status.SUCCESS

    def _record(self, snap) -> None:
        """Every pad over threshold at the stop becomes a contact."""
        assert self._robot is not None and self._current is not None
        calibration = self.bb.calibration
        pads = calibration.touched(snap.pad_pressure)
        what = self._current[0].split(": ")[-1]
        q_stop = self._robot.commanded_q
        # The direction the pads were moving: towards the step's target from where it started.
        qd = np.asarray(self._current[1]) - q_stop
        if not np.any(qd):
            qd = np.zeros(6)
        base = _base(self._robot)
        contacts = list(self.bb.contacts)
        for pad in pads if len(pads) else self._pads_from_reason(snap.motion.reason):
            motion = pad_motion(int(pad), q_stop, qd, base)
            contact = estimate_contact(
                int(pad), snap.motion.stop_time or snap.time, q_stop, motion, base, what
            )
            contacts.append(contact)
            self._touched.append(contact)
        self.bb.contacts = contacts

    @staticmethod
    def _pads_from_reason(reason: str) -> list[int]:
        # The pad may have relaxed below threshold by the time the arm is at rest.
        if not reason.startswith("pad "):
            return []
        return [int(part.split(" ")[0]) for part in reason[4:].split(",")]

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID and self._robot is not None:
            self._robot.stop(f"{self.name} cancelled")

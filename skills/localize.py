"""The Localize Hypotheses behaviour: the robot pins each hypothesis down by touch.

For every hypothesis on the blackboard (a loop over them, each within its own
sim-time budget):

1. **Near side, soft**: the arm takes the cane-tip shape (wrist low, tool up) a
   little nearer the base than the object can be, and extends along the line
   through it until wrist pad 8 (a soft cylinder across the line, 22 cm long)
   meets the object's side nearest the base. A rigid part landing on an object
   stops against the motors' full force (a protective stop, and it would break a
   glass), so what the robot does not know yet it meets with its soft pads.
2. **Top, soft**: the gripper points down over the object with its fingers wide
   open around it (the near side and the size class guarantee it fits between
   them) and comes down, slowly only below the tallest top expected, until its
   soft bottom, pad 10, lands on the top between the fingers: the height, on the
   way to the straddles and without a second cane-tip landing. (`top_by_gripper`
   False: pad 8 is lowered onto the top from the cane tip instead, as before.)
3. **Outline, with the fingertips**: the fingertip pads a little below the top (the
   body clears it), the gripper slides along the closing axis one way and the
   other, guarded by the taxels: each finger's pad meets the near side, a point of
   the outline (where across the pad the taxels felt it). Then the closing axis
   turns (`directions` in all: along the line, across it, then between), re-centring
   after each; at the probing height where the outline felt so far lies well inside
   the circle the fingers sweep, else above the top.
4. **Fit** a circle or a rectangle to the outline points and the near side
   (`skills.probe`): centre, size, yaw; the height from step 2.

A hypothesis whose near side is not found is dropped. Motions are planned with
OMPL around everything known (table, bin, the other hypotheses grown by a
margin), or follow straight lines (`skills.motion.cartesian`), timed by Ruckig;
`update()` only polls the robot's controller.
"""

from __future__ import annotations

import itertools
import math
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
import py_trees
from py_trees.common import Access, Status
from pydantic import BaseModel, ConfigDict, Field

from robots import model as rm
from robots.frames import link_poses, pad_poses
from robots.kinematics import fk, wrist_turned
from robots.robot import Robot
from robots.snapshot import MotionState, Snapshot
from skills.grasp_plan import reference_q
from skills.guards import GuardSpec, make_guard
from skills.hypothesis import UNSURE_CONFIDENCE, Hypothesis
from skills.motion.cartesian import straight_line
from skills.motion.collision import CollisionModel
from skills.motion.obstacles import bin_obstacles, standing_room, table_obstacle
from skills.motion.planner import PlanResult, plan, plan_to_pose
from skills.motion.poses import down_pose
from skills.motion.timing import JointTrajectory
from skills.move import still_moving
from skills.probe import FootprintFit, Support, Touch, fit_footprint, taxel_offset
from skills.probe_guards import window_load, with_push, with_taxels
from skills.sweep import speed_scale, timed
from skills.sweep_plan import ArmShape, footprint, heading, hover_shape, pan_for
from skills.top_press import FINGER_END_BELOW_SENSOR, pressed_point
from skills.workcell import Workcell

FINGER_HANG = rm.FINGER_LENGTH - rm.FINGERTIP_PAD_SIZE[2] / 2  # TCP to the gripper body's bottom (m)
TIP_BELOW_TCP = rm.FINGERTIP_PAD_SIZE[2] / 2  # TCP to the fingertips' lower end (m)
BODY_ABOVE_TCP = FINGER_HANG - rm.GRIPPER_BOTTOM_PAD  # TCP up to pad 10's bottom (m)
TAXEL_DELAY_S = 0.013  # mean wait for the next taxel sample and control period after a touch
PAD_DELAY_S = 0.0  # a pad's 25 Hz sampling and lag, less the soft shell's give: about nothing (measured)
TOP_DELAY_S = 0.03  # a pad lowered onto a top: its delay less what the soft shell gives
PAD8 = 8
PAD8_LATERAL = rm.MODEL.pads[PAD8].shape.xyz[2]  # pad 8's centre along the wrist axis (m)
PAD8_RADIUS = rm.MODEL.pads[PAD8].shape.size[0]
PAD9_LATERAL = 0.174  # pad 9's axis beside the arm's line in the cane-tip shape (m)
PAD9_RADIUS = rm.MODEL.pads[9].shape.size[0]
PAD7_RIGHT = 0.045 - rm.MODEL.pads[7].shape.size[0]  # the forearm pad's right side beside the arm's line
ALL_PADS = tuple(range(11))
PRESS_M = 0.006  # pad 10 pressed at most this much further onto a top, for a firm wrench
PRESS_N = 3.0  # ... until the wrench grew by this much (a glass takes 15 N)
PRESS_SPEED_M_S = 0.01
HOLD_S = 0.15  # the wrench averaged this long, still (9 control periods)


class LocalizeParams(BaseModel):
    """Probing settings (scenario: `skills: {localize: {...}}`)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    open_width_m: float = Field(0.15, gt=0.0, le=0.16)
    directions: int = Field(3, ge=1, le=8)  # closing-axis directions: along, across, then diagonals
    max_half_width: float = Field(0.06, gt=0.0)  # the size class
    min_half_width: float = Field(0.02, gt=0.0)
    # Planned moves above everything expected, at the pads' fastest point (a path's slowest piece
    # sets it: cane tip to gripper down turns the wrist, once 8.5 s at 0.5 m/s).
    approach_speed_m_s: float = Field(1.0, gt=0.0)
    pad_speed_m_s: float = Field(0.07, gt=0.0)  # a soft pad towards an object (the sweep's speed)
    lower_speed_m_s: float = Field(0.15, gt=0.0)  # landing the cane tip beside an object
    free_lower_speed_m_s: float = Field(0.35, gt=0.0)  # ... where the sweeps found the ground free
    top_speed_m_s: float = Field(0.04, gt=0.0)  # a soft pad onto a top: gentle enough for a glass
    descend_speed_m_s: float = Field(0.12, gt=0.0)  # fingertips down beside a known object
    probe_speed_m_s: float = Field(0.04, gt=0.0)  # a finger pad towards a side (slower tips light ones)
    approach_probe_speed_m_s: float = Field(0.08, gt=0.0)  # up to 2 cm short of where a side may be
    return_speed_m_s: float = Field(0.2, gt=0.0)
    rise_speed_m_s: float = Field(0.3, gt=0.0)  # away from what was touched
    taxel_force_n: float = Field(0.22, gt=0.0)  # on the strongest 3 x 3 block of taxels
    wrench_force_n: float = Field(5.0, gt=0.0)
    probe_below_top_m: float = Field(0.045, gt=0.0)  # fingertip pads this far below the top
    table_clearance_m: float = Field(0.006, gt=0.0)  # lowest fingertip above the table
    tip_wrist_z: float = Field(0.085, gt=0.05)  # the cane tip's wrist height (m)
    hypothesis_margin_m: float = Field(0.02, ge=0.0)  # others are grown by this for planning
    budget_s: float = Field(80.0, gt=0.0)  # sim time per hypothesis
    crowding_tolerance_m: float = Field(0.005, ge=0.0)  # into the 1 cm margin kept around others
    max_crowding_m: float = Field(0.05, ge=0.0)  # into a hypothesis not localized yet (its extent is a guess)
    # The gripper's soft bottom onto a top: fragile seed 24's glass felt 6 N at 3 cm/s, broke (16 N) at 5.
    tip_top_speed_m_s: float = Field(0.03, gt=0.0)
    landing_step_m: float = Field(0.05, gt=0.0)  # apart along the doubtful line, looking for a top
    min_top_m: float = Field(0.1, gt=0.0)  # the shortest object expected (the size class)
    duplicate_m: float = Field(0.02, ge=0.0)  # a hypothesis centred this near a localized outline is it
    side_probe_doubt_m: float = Field(0.012, ge=0.0)  # pads feel the sides when the centre is less sure
    top_by_gripper: bool = True  # the gripper's bottom finds the top (else pad 8 from the cane tip)


@dataclass
class _Move:
    """A motion step: a joint path to follow at a speed of its fastest point, and its guard.

    `tool` True: the speed is the tool's (straight tool lines); False: the pads'.
    """

    what: str
    path: np.ndarray
    speed_m_s: float
    guard: GuardSpec | None
    tool: bool = True
    taxel_n: float | None = None  # also stop when a finger pad feels this much (debounced)
    against: np.ndarray | None = None  # world direction of travel: stop when held back along it


@dataclass
class _Grip:
    what: str
    width: float


@dataclass
class _Hold:
    """Keep still for a while, averaging the wrist's wrench (a firm press, read against noise)."""

    what: str
    seconds: float


_Step = _Move | _Grip | _Hold
_Stage = tuple[float, float, str, float | None]  # TCP z, speed, what, taxel limit (None: no taxels)


@dataclass
class _Result:
    """What the last step ended with."""

    touched: bool
    reason: str
    snap: Snapshot
    speed: float


def _tool_speed_scale(path: np.ndarray, speed_m_s: float, base: np.ndarray) -> float:
    """The `timed` scale at which the tool and the flange cruise at no more than speed_m_s.

    Geometric: at scale 1 the limiting joint of each piece runs at its top speed, and the
    tool moves in proportion; the fastest piece sets the scale.
    """
    vmax = np.array(rm.MAX_VELOCITY)
    fastest = 1e-9
    for a, b in itertools.pairwise(path):
        for s0, s1 in ((0.0, 0.5), (0.5, 1.0)):
            qa, qb = a + s0 * (b - a), a + s1 * (b - a)
            t = float(np.max(np.abs(qb - qa) / vmax))
            if t <= 0.0:
                continue
            for offset in (rm.TOOL_OFFSET, 0.0):
                d = np.linalg.norm(fk(qb, offset, base)[:3, 3] - fk(qa, offset, base)[:3, 3])
                fastest = max(fastest, float(d) / t)
    return float(min(1.0, max(1e-3, speed_m_s / fastest)))


def _decimate(path: np.ndarray, base: np.ndarray, tol_m: float = 0.002) -> np.ndarray:
    """Fewer waypoints for a straight tool line: the joint-space chord between kept waypoints
    keeps the tool within tol_m of the line (every waypoint would make the timing stop and go)."""
    if len(path) <= 2:
        return path
    tips = np.array([fk(q, rm.TOOL_OFFSET, base)[:3, 3] for q in path])
    kept = [0]
    for j in range(2, len(path)):
        a, b = tips[kept[-1]], tips[j]
        ab = b - a
        t = np.clip(((tips[kept[-1] + 1 : j] - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
        off = np.linalg.norm(tips[kept[-1] + 1 : j] - (a + t[:, None] * ab), axis=1)
        chord = np.array(
            [
                fk(path[kept[-1]] + s * (path[j] - path[kept[-1]]), rm.TOOL_OFFSET, base)[:3, 3]
                for s in (0.25, 0.5, 0.75)
            ]
        )
        tc = np.clip(((chord - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
        off_chord = np.linalg.norm(chord - (a + tc[:, None] * ab), axis=1)
        if max(off.max(initial=0.0), off_chord.max()) > tol_m:
            kept.append(j - 1)
    kept.append(len(path) - 1)
    return path[kept]


def _pad_speed_scale(path: np.ndarray, speed_m_s: float) -> float:
    """The time_path scale that keeps every pad below speed_m_s along a joint path."""
    scales = [speed_scale(a, b, speed_m_s) for a, b in itertools.pairwise(path)]
    return float(max(1e-3, min(scales))) if scales else 1.0


class LocalizeHypotheses(py_trees.behaviour.Behaviour):
    """Probe every hypothesis on the blackboard and replace it with what the probes found.

    Reads: `hypotheses_key` (list[Hypothesis]), the skin calibration.
    Writes: `hypotheses_key` (localized ones replaced, unfound ones dropped),
    `touches_key` (every probe touch, for the report and the plot), `rejected_key`
    (the names of hypotheses the robot could not find).
    SUCCESS when every hypothesis had its turn; FAILURE on a protective stop.
    """

    def __init__(
        self,
        name: str,
        workcell: Workcell,
        params: LocalizeParams | None = None,
        hypotheses_key: str = "/explore/hypotheses",
        touches_key: str = "/explore/probe_touches",
        rejected_key: str = "/explore/rejected",
        calibration_key: str = "/skin/calibration",
        coverage_key: str | None = None,
        hand_off: bool = False,
    ) -> None:
        super().__init__(name)
        self.workcell = workcell
        # True: what comes next takes the arm on from the last straddle (clear_table grasps that
        # object from there): no rise at the end.
        self.hand_off = hand_off
        self._last_one = False
        self.params = params or LocalizeParams()
        self.bb = self.attach_blackboard_client(name)
        self._coverage_key = coverage_key
        if coverage_key is not None:
            self.bb.register_key("coverage", Access.READ, remap_to=coverage_key)
        self.bb.register_key("hypotheses", Access.WRITE, remap_to=hypotheses_key)
        self.bb.register_key("touches", Access.WRITE, remap_to=touches_key)
        self.bb.register_key("rejected", Access.WRITE, remap_to=rejected_key)
        self.bb.register_key("calibration", Access.READ, remap_to=calibration_key)
        self._robot: Robot | None = None
        self._world: CollisionModel | None = None
        self._probe_world: CollisionModel | None = None
        self._steps: Iterator[_Step] | None = None
        self._step: _Step | None = None
        self._hold_until = 0.0
        self._held: list[np.ndarray] = []
        self._motion_id = -1
        self._result: _Result | None = None
        self._grip_since = 0.0
        self._hypothesis_start = 0.0
        self._taxel_history: deque[np.ndarray] = deque(maxlen=8)
        z0 = workcell.table_height
        self._z_clear = z0 + workcell.max_object_height + 0.03  # everything known stands below this

    def setup(self, **kwargs) -> None:
        self._robot = kwargs["robot"]
        self._world = kwargs.get("world_model")

    def initialise(self) -> None:
        assert self._robot is not None, "setup(robot=...) first"
        if self._world is None:
            self._world = _known_world(self.workcell, self._robot)
        for key in ("touches", "rejected"):
            if not self.bb.exists(key) or self.bb.get(key) is None:
                self.bb.set(key, [])
        wc = self.workcell
        self._probe_world = CollisionModel(
            [table_obstacle(wc.table_center, wc.table_size, wc.table_height)], base_pose=self._world.base_pose
        )
        self._steps = self._plan()
        self._step = None
        self._advance()

    # -- the plan --------------------------------------------------------------------------------
    def _hypotheses(self) -> list[Hypothesis]:
        return list(self.bb.get("hypotheses") or []) if self.bb.exists("hypotheses") else []

    def _plan(self) -> Iterator[_Step]:
        # Nearest the base first: each one probed clears the way to those behind it.
        todo = sorted(
            (h for h in self._hypotheses() if not h.localized), key=lambda h: math.hypot(*h.position)
        )
        names = [h.name for h in todo]
        deferred: set[str] = set()
        p = self.params
        while names:
            name = names.pop(0)
            current = next((h for h in self._hypotheses() if h.name == name), None)
            if current is None:
                continue
            if self._duplicate(current.position, p.duplicate_m):
                # what felt it was the object now localized around it: nothing more to probe
                self.bb.hypotheses = [h for h in self._hypotheses() if h.name != name]
                continue
            lines = self._lines(current)
            if names and name not in deferred and (not lines or lines[0][0] > p.crowding_tolerance_m):
                # others not localized yet crowd every approach: after them, they are known
                deferred.add(name)
                names.append(name)
                continue
            assert self._robot is not None
            self._hypothesis_start = self._robot.time
            self._sync_obstacles()
            self._last_one = not names
            found = yield from self._localize(current)
            hypotheses = [h for h in self._hypotheses() if h.name != name]
            if found is None:
                self.bb.rejected = [*self.bb.rejected, current.name]
            elif found.localized and self._duplicate(found.position, 0.0):
                pass  # the probes met an object localized already (in front of this one): not this one
            else:
                hypotheses.append(found)
            hypotheses.sort(key=lambda h: h.name)
            self.bb.hypotheses = hypotheses
            self._sync_obstacles()
        if not self.hand_off:
            yield from self._rise_clear()

    def _duplicate(self, position: tuple[float, float], margin: float) -> bool:
        """Whether a position lies within the outline of an object localized already."""
        return any(_inside(position, h, margin) for h in self._hypotheses() if h.explains)

    def _over_budget(self) -> bool:
        assert self._robot is not None
        return self._robot.time - self._hypothesis_start > self.params.budget_s

    def _localize(self, h: Hypothesis) -> Iterator[_Step]:
        """Probe one hypothesis; returns the refined hypothesis, or None if nothing was found."""
        p = self.params
        near = yield from self._near_side(h)
        if near == "blocked":  # the arm cannot come low along any line: the gripper, from above
            return (yield from self._from_above(h))
        if near is None:
            yield from self._rise_clear()
            return None
        u, s_in, pan = near
        supports = [Support((float(u[0]), float(u[1])), s_in)]
        v = np.array([-u[1], u[0]])
        guess = (s_in + self._mid_half()) * u + float(np.dot(h.position, v)) * v
        # Its two sides across the line, with wrist pads 9 and 7 turning the base gently: only
        # where the sweep left the centre in doubt across the line (the fingers' first straddle
        # must have the object between its pads); else the fingers find the sides themselves.
        turns = (1.0, -1.0) if _doubt_across(h, v) > p.side_probe_doubt_m else ()
        for turn in turns:
            side = yield from self._side(u, s_in, guess, turn)
            if side is not None:
                supports.append(side)
                guess = _centre_from(supports, guess, self._mid_half())
        across = float(guess @ v)
        centre = (s_in + p.max_half_width) * u + across * v
        yaw0 = math.atan2(u[1], u[0])
        if p.top_by_gripper:  # the gripper's soft bottom finds the top on its way down to the straddle
            found = yield from self._fingers(h, centre, supports, None, yaw0, find_top=True)
            if found is not None:
                return found
            # Nothing under its 10 cm: pad 8, 22 cm long across the line, looks wider.
        top = yield from self._top(h, u, s_in, pan)
        if top is None:  # nothing under the pad: too low to feel from above, or not there
            return h.with_(
                position=(float(centre[0]), float(centre[1])), localized=True, confidence=0.3, probes=1
            )
        return (yield from self._fingers(h, centre, supports, top, yaw0))

    def _fingers(
        self,
        h: Hypothesis,
        centre: np.ndarray,
        supports: list[Support],
        top: float | None,
        yaw0: float,
        find_top: bool = False,
    ) -> Iterator[_Step]:
        """Taxel straddles around centre in up to `directions` closing directions, then the fit.

        `top`: the top's z if something felt it; unknown, the fingers come down from above the
        tallest object expected and probe low. `find_top`: the first descent lands the gripper's
        soft bottom (pad 10) on the top between the open fingers (`_land_on_top`); None if it
        found none.
        """
        p = self.params
        z0 = self.workcell.table_height
        low = z0 + p.table_clearance_m + TIP_BELOW_TCP + 0.004
        z_probe = max(top - p.probe_below_top_m, low) if top is not None else low + 0.02
        height = top - z0 if top is not None else None
        if top is None:
            top = z0 + self.workcell.max_object_height
        yield _Grip("open", p.open_width_m)
        touches: list[Touch] = []
        # Along the line first: the near side and the size class put the object between the fingers.
        order = [0.0, math.pi / 2] + [
            math.pi / 2 + k * math.pi / p.directions for k in range(1, p.directions - 1)
        ]
        order = order[: p.directions]
        # The first straddle, along the line, is safe wherever the object is across it; slide
        # across until the taxels say the fingers' strip runs through the middle of the outline.
        if not (yield from self._move_above(centre, yaw0)):  # no path, or stopped on the way
            return self._refined(h, None, centre, height, len(supports))
        if find_top:
            felt = yield from self._land_on_top(centre, low + 0.02)
            if felt is None:  # nothing under the gripper's bottom: no straddles low down, they
                # would sweep the table blindly (what the near side met may be another's edge)
                yield from self._rise_clear()
                return None
            top, height = felt, felt - z0
            z_probe = max(top - p.probe_below_top_m, low)
            # Up off the top: pad 10 still presses on it, and its lagging reading rises on.
            off = GuardSpec(tuple(x for x in ALL_PADS if x != 10), wrench_force_n=15.0)
            yield from self._line_to(
                np.array([*centre, z_probe]), p.return_speed_m_s, "off the top", off, check=False
            )

        def turns() -> Iterator[float]:
            yield from order
            # A box near 45 deg to every closing direction so far offers the fingers its corners
            # only, as a circle would: one more direction, into the widest gap, meets a face.
            if p.directions >= 3 and _round_in_doubt(fit_footprint(touches, tuple(centre), supports)):
                yield _widest_gap(order)

        for k, turn in enumerate(turns()):
            if self._over_budget():
                break
            yaw = yaw0 + turn
            w = np.array([math.cos(yaw), math.sin(yaw)])
            x_dir = np.array([-w[1], w[0]])  # the tool's x axis: across the finger pads
            if k > 0:
                if not self._fingers_clear(touches, supports, centre, yaw):
                    continue  # the outline so far might reach under a finger: not this direction
                if self._turn_clear(touches, supports, centre):
                    # The outline felt so far lies well inside the fingers' circle: turn down there.
                    yield from self._turn_to(down_pose((*centre, z_probe), yaw), p.taxel_force_n)
                    if self._result is not None and self._result.touched:
                        yield from self._rise(top + 0.02 + TIP_BELOW_TCP)
                        continue
                else:
                    yield from self._rise(top + 0.02 + TIP_BELOW_TCP)
                    yield from self._turn_to(
                        down_pose((centre[0], centre[1], top + 0.02 + TIP_BELOW_TCP), yaw)
                    )
            shifts = [0.0, 0.02, -0.04] if k == 0 else [0.0]
            for n_try, shift in enumerate(shifts):
                if self._over_budget():
                    break
                if shift:
                    yield from self._rise(top + 0.02 + TIP_BELOW_TCP)
                    centre = centre + shift * x_dir
                    yield from self._line_to(
                        np.array([*centre, top + 0.02 + TIP_BELOW_TCP]), p.return_speed_m_s, "across"
                    )
                # Along the line the centre is a guess towards the far side: slide past it.
                found = yield from self._straddle(
                    centre,
                    yaw,
                    z_probe,
                    top,
                    touches,
                    0.02 if k == 0 else -0.005,
                    known_top=height is not None,
                )
                touches += found
                if len(found) == 2:  # re-centre along this direction
                    mid = 0.5 * (np.dot(found[0].point, w) + np.dot(found[1].point, w))
                    centre = centre + (mid - float(centre @ w)) * w
                offsets = [t.across for t in found if t.across is not None]
                if k == 0 and offsets:
                    across = float(np.mean(offsets))
                    if abs(across) < 0.009 or n_try >= 2:  # the strip runs through it: centred across
                        centre = centre + across * x_dir
                        break
                    centre = centre + math.copysign(0.012, across) * x_dir  # off to one side: go there
                    shifts[n_try + 1 : n_try + 2] = [math.copysign(0.01, across)]
                elif found:
                    break
        if not (self.hand_off and self._last_one):
            yield from self._rise_clear()  # in one go: whatever comes next starts from above it all
        fit = fit_footprint(touches, tuple(centre), supports)
        return self._refined(h, fit, centre, height, len(touches) + len(supports))

    def _straddle(
        self,
        centre: np.ndarray,
        yaw: float,
        z_probe: float,
        top: float,
        known: list[Touch],
        beyond: float = -0.005,
        known_top: bool = True,
    ) -> Iterator[_Step]:
        """Down to the probe height around centre, then a slide each way; the touches found.

        `known_top` False: the gripper's bottom may land on a top on the way down, as slowly as
        when it looks for one."""
        p = self.params
        guard = GuardSpec(ALL_PADS, wrench_force_n=p.wrench_force_n)
        assert self._robot is not None
        above = top + 0.02 + TIP_BELOW_TCP
        here = self._tcp(self._robot.sense())[:3, 3]
        if here[2] > above + 0.01:  # down to just above the top, quickly
            yield from self._line_to(np.array([*centre, above]), p.rise_speed_m_s, "down", guard)
        if np.linalg.norm(here - np.array([*centre, z_probe])) < 1e-3:  # there already (off a top)
            self._result = _Result(False, "", self._robot.sense(), 0.0)
        else:
            speed = p.descend_speed_m_s if known_top else p.tip_top_speed_m_s
            yield from self._line_to(
                np.array([*centre, z_probe]), speed, "descend", guard, taxel_n=p.taxel_force_n
            )
        if self._result is not None and self._result.touched:  # brushed something going down
            yield from self._rise(top + 0.02 + TIP_BELOW_TCP)
            return []
        found = []
        for sign in (1.0, -1.0):
            touch = yield from self._slide(centre, yaw, sign, z_probe, [*known, *found], beyond)
            if touch is not None:
                found.append(touch)
        return found

    def _land_on_top(self, centre: np.ndarray, z_lowest: float) -> Iterator[_Step]:
        """From above everything, the open gripper down around centre until its soft bottom
        (pad 10) meets the top between the fingers; the top's z, or None (nothing felt).

        Quickly while the fingertips are above the tallest object expected, at the fingers'
        descending speed while only they could meet something, slowly (`tip_top_speed_m_s`)
        once pad 10 is below the tallest top; the taxels guard the fingers all the way. A
        soft pad landing straight down on a top cannot tip, push or break anything. Where
        the gripper ends when nothing was felt: the TCP at z_lowest.
        """
        z_max = self.workcell.table_height + self.workcell.max_object_height + 0.01
        guard = GuardSpec(ALL_PADS, wrench_force_n=self.params.wrench_force_n)
        assert self._robot is not None
        for z, speed, what, taxels in self._top_stages(z_max, z_lowest):
            if self._tcp(self._robot.sense())[2, 3] <= z + 1e-3:
                continue
            yield from self._line_to(np.array([*centre, z]), speed, what, guard, taxel_n=taxels)
            result = self._result
            assert result is not None
            if result.reason.startswith("no line"):
                return None
            if not result.touched:
                continue
            felt = result.reason.startswith("wrench") or result.reason.startswith("pad 10")
            if what != "top" or not felt:  # a finger or the arm met something: no top here
                yield from self._rise(z_max + TIP_BELOW_TCP)
                return None
            return float(self._tcp(result.snap)[2, 3]) + BODY_ABOVE_TCP + result.speed * TOP_DELAY_S
        return None

    def _top_stages(self, highest: float, z_lowest: float) -> tuple[_Stage, ...]:
        """The open gripper's way down onto a top no higher than `highest`: (TCP z, speed, what,
        taxel limit) per stage, down to the TCP at z_lowest.

        Quickly while the fingertips are above the highest top, at the fingers' descending
        speed while only they could meet something, slowly once pad 10 is below it. Twice the
        probing threshold on the taxels: over seconds of descent the noise of 156 taxels now
        and then passes the probing one with nothing there (a finger meeting a top edge at
        these speeds still stops well before it presses hard).
        """
        p = self.params
        taxel_n = 2 * p.taxel_force_n
        return (
            (highest + TIP_BELOW_TCP, p.rise_speed_m_s, "down", None),
            (highest - BODY_ABOVE_TCP, p.descend_speed_m_s, "descend", taxel_n),
            (z_lowest, p.tip_top_speed_m_s, "top", taxel_n),
        )

    def _turn_clear(self, touches: list[Touch], supports: list[Support], centre: np.ndarray) -> bool:
        """Whether the open fingers can turn about the vertical through centre, and move there
        from where the tool is, at the probing height: the fitted outline, grown by its doubt and
        a margin, lies inside the circle the finger pads' faces sweep, from both."""
        assert self._robot is not None
        snap = self._robot.sense()
        fit = fit_footprint(touches, tuple(centre), supports)
        if fit is None:
            return False
        c = np.array(fit.center)
        if fit.shape == "cylinder":
            outline = c[None, :] + fit.size[0] / 2 * np.array(
                [[math.cos(a), math.sin(a)] for a in np.linspace(0.0, math.tau, 16, endpoint=False)]
            )
        else:
            cy, sy = math.cos(fit.yaw), math.sin(fit.yaw)
            corners = [(sa * fit.size[0] / 2, sb * fit.size[1] / 2) for sa in (-1, 1) for sb in (-1, 1)]
            outline = c + np.array([(a * cy - b * sy, a * sy + b * cy) for a, b in corners])
        margin = 2 * fit.rms + 0.012
        for axis in (centre, self._tcp(snap)[:2, 3]):
            if float(np.max(np.linalg.norm(outline - axis, axis=1))) + margin >= snap.gripper_width / 2:
                return False
        return True

    def _fingers_clear(
        self, touches: list[Touch], supports: list[Support], centre: np.ndarray, yaw: float
    ) -> bool:
        """Whether fingers opened around centre along yaw stay clear of the outline felt so far.

        The outline is what fits the touches so far, grown by the fit's doubt; with too few
        touches for a fit, the widest object of the size class around the centre.
        """
        p = self.params
        assert self._robot is not None
        w = np.array([math.cos(yaw), math.sin(yaw)])
        half = self._robot.sense().gripper_width / 2
        fit = fit_footprint(touches, tuple(centre), supports)
        if fit is None and len(supports) >= 3:  # a disc touching the sides felt with the pads
            normals = np.array([x.normal for x in supports])
            a = np.hstack([normals, -np.ones((len(supports), 1))])
            sol, *_ = np.linalg.lstsq(a, np.array([x.offset for x in supports]), rcond=None)
            reach = float(sol[2]) * math.sqrt(2) + 0.006  # a box as wide would reach this far
            offset = float((sol[:2] - centre) @ w)
        elif fit is None and (a := _one_axis(touches)) is not None:
            # Both sides along one closing axis a only (from above, no pads felt a side): the
            # object lies in that strip and, no wider than the size class, within max_half_width
            # across it (a box with sides at most 2 max_half_width, as narrow as felt along a).
            along = np.array([t.point for t in touches]) @ a
            c, s = abs(float(a @ w)), abs(float(a[0] * w[1] - a[1] * w[0]))
            reach = float(np.ptp(along)) / 2 * c + p.max_half_width * s + 0.004
            offset = (float(along.max() + along.min()) / 2 - float(centre @ a)) * float(a @ w)
        elif fit is None:
            reach = p.max_half_width * math.sqrt(2)
            offset = 0.0
        else:
            c = np.array(fit.center)
            if fit.shape == "cylinder":
                reach = fit.size[0] / 2
            else:
                a, b = fit.size[0] / 2, fit.size[1] / 2
                rel = yaw - fit.yaw
                reach = a * abs(math.cos(rel)) + b * abs(math.sin(rel))
            reach += 2 * fit.rms + 0.004
            offset = float((c - centre) @ w)
        return reach + abs(offset) + 0.008 < half

    def _refined(
        self, h: Hypothesis, fit: FootprintFit | None, centre: np.ndarray, height: float | None, n: int
    ) -> Hypothesis:
        height = float(height) if height is not None else h.height
        if fit is not None and max(fit.size) > 2 * self.params.max_half_width + 0.02:
            fit = None  # beyond the size class: touches no one outline explains (one a blip)
        if fit is None:
            # Too few touches for a shape. Two sides or more (the near side and the top, or the
            # pads' sides) pin the centre down; one at most (a top felt and no side, or only the
            # near one: pad 8 is 22 cm long across the line) leaves it a guess (seed 143: the
            # bottom's corner on a rim 10 cm off; 138: a top at the bottom's edge, 9 cm across
            # the line), so it explains no contact (`Hypothesis.explains`) and the next
            # clustering takes its contacts up again with whatever else was felt there.
            unsure = n <= 1
            return h.with_(
                position=(float(centre[0]), float(centre[1])),
                height=height,
                localized=True,
                probes=n,
                confidence=min(h.confidence, UNSURE_CONFIDENCE) if unsure else max(h.confidence, 0.6),
                uncertainty=(0.05, 0.05) if unsure else (0.02, 0.02),
            )
        spread = 2 * fit.rms + 0.002
        return h.with_(
            position=fit.center,
            size=fit.size,
            yaw=fit.yaw,
            height=height,
            shape=fit.shape,
            localized=True,
            probes=n,
            confidence=float(min(1.0, 0.7 + 0.03 * n)),
            uncertainty=(spread, spread),
        )

    # -- soft probes with the cane tip -----------------------------------------------------------
    def _near_side(self, h: Hypothesis) -> Iterator[_Step]:
        """Extend the cane tip along the line through h until pad 8 meets it.

        Returns (line direction u, the near side's offset along u, the pan), or None.
        """
        p = self.params
        lines = self._lines(h)
        if not lines:
            self.feedback_message = f"{h.name}: other hypotheses stand in the way of every approach"
            return "blocked"
        for _crowded, arm, u, start, end in lines[:3]:
            if self._over_budget():
                break
            pan = pan_for(arm)
            landed = yield from self._tip_land(ArmShape("tip", start, p.tip_wrist_z), pan)
            if not landed:
                continue
            reaches = np.arange(start, end, 0.01)
            path = np.array([ArmShape("tip", R, p.tip_wrist_z).pose(pan) for R in [*reaches, end]])
            yield _Move("extend", path, p.pad_speed_m_s, GuardSpec(ALL_PADS), tool=False)
            result = self._result
            assert result is not None
            self._mark_travelled(reaches, end, result, pan)
            if result.touched and result.reason.startswith(f"pad {PAD8} "):
                pad = pad_poses(result.snap.q, self._base())[PAD8]
                s_in = (
                    float(pad[:2, 3] @ u) + PAD8_RADIUS - result.speed * (PAD_DELAY_S + self._stop_time() / 2)
                )
                retreat = ArmShape("tip", max(0.3, s_in - PAD8_RADIUS - 0.03), p.tip_wrist_z).pose(pan)
                yield _Move(
                    "back off", np.array([self._robot_q(), retreat]), p.pad_speed_m_s * 2, None, tool=False
                )
                return u, s_in, pan
            yield from self._tip_rise(pan)
        return None

    def _lines(self, h: Hypothesis) -> list[tuple[float, float, np.ndarray, float, float]]:
        """The approach lines to try: (crowding, arm heading, direction, start and end reach).

        The arm must land and extend clear of the objects localized so far (they would be
        touched first); hypotheses not yet localized may be nearer or further than believed,
        so a line may reach into their believed extent, up to `max_crowding_m`. The clear
        lines first, in order of preference, then the least crowded.
        """
        p = self.params
        c = np.array(h.position, dtype=float)
        r = float(np.linalg.norm(c))
        unc = max(h.uncertainty) + 0.01
        lines = []
        for rank, lateral in enumerate((PAD8_LATERAL, 0.06, 0.16, 0.035, 0.185)):
            if r <= lateral:
                continue
            arm = math.atan2(c[1], c[0]) - math.asin(lateral / r)
            u = np.array([math.cos(arm), math.sin(arm)])
            along = float(c @ u)
            start = max(0.3, along - unc - p.max_half_width - PAD8_RADIUS - 0.02)
            end = min(1.15, along + unc + 0.02)
            poses = [
                ArmShape("tip", R, p.tip_wrist_z).pose(pan_for(arm)) for R in np.arange(start, along, 0.02)
            ]
            if self._crowding(poses, h.name, localized_only=True) > p.crowding_tolerance_m:
                continue
            crowded = self._crowding(poses, h.name)
            if crowded <= p.max_crowding_m:
                lines.append((rank, crowded, arm, u, start, end))
        clear = [line for line in lines if line[1] <= p.crowding_tolerance_m]
        rest = sorted((line for line in lines if line[1] > p.crowding_tolerance_m), key=lambda line: line[1])
        return [line[1:] for line in clear + rest]

    def _mark_travelled(self, reaches: np.ndarray, end: float, result: _Result, pan: float) -> None:
        """The stretch the cane tip extended over freely is ground the sweeps now know (negative
        evidence for the clustering: no object centre there)."""
        coverage = self.bb.get("coverage") if self._coverage_key and self.bb.exists("coverage") else None
        if coverage is None:
            return
        stop = end
        if result.touched:
            shape = self._tip_at(result.snap.q)
            if shape is None:
                return
            stop = shape.a
        travelled = [float(r) for r in reaches if r <= stop] + ([stop] if not result.touched else [])
        if travelled:
            coverage.mark_reaches([ArmShape("tip", R, self.params.tip_wrist_z) for R in travelled], pan)

    def _mid_half(self) -> float:
        return 0.5 * (self.params.min_half_width + self.params.max_half_width)

    def _side(self, u: np.ndarray, s_in: float, guess: np.ndarray, turn: float) -> Iterator[_Step]:
        """Feel one side of the object across the line u with a small base turn.

        turn +1 (counter-clockwise): wrist pad 9, which lies along the arm 0.17 m to its left,
        meets the object's right-hand side; -1 (clockwise): the forearm's pad 7 (or pad 8's
        end cap), at the arm's right, meets its left-hand side. Returns the side as a
        Support, or None.
        """
        p = self.params
        reach = s_in + (0.09 if turn > 0 else 0.05)
        shape = ArmShape("tip", reach, p.tip_wrist_z)
        r = float(np.linalg.norm(guess))
        phi = math.atan2(guess[1], guess[0])
        clear = p.max_half_width + 0.03
        # Where the object's middle sits across the arm: left of pad 9, or right of pad 7.
        if turn > 0:
            lateral_start, lateral_end = PAD9_LATERAL + PAD9_RADIUS + clear, PAD9_LATERAL
        else:
            lateral_start, lateral_end = PAD7_RIGHT - clear, PAD7_RIGHT + PAD9_RADIUS
        if abs(lateral_start) >= r or abs(lateral_end) >= r:
            return None
        start = phi - math.asin(lateral_start / r)
        end = phi - math.asin(lateral_end / r)
        if not (yield from self._tip_land(shape, pan_for(start))):
            return None
        steps = np.linspace(start, end, max(2, int(abs(end - start) / 0.02) + 2))
        path = np.array([shape.pose(pan_for(a)) for a in steps])
        yield _Move("side", path, p.pad_speed_m_s, GuardSpec(ALL_PADS), tool=False)
        result = self._result
        assert result is not None
        support = None
        pads = (9,) if turn > 0 else (7, PAD8)
        felt = _pads_in(result.reason)
        if result.touched and felt and felt[0] in pads:
            arm = float(result.snap.q[0]) - math.pi
            left = np.array([-math.sin(arm), math.cos(arm)])  # the arm's left, in the table plane
            poses = pad_poses(result.snap.q, self._base())
            if turn > 0:  # pad 9's left surface line
                offset, normal = float(poses[9][:2, 3] @ left) + PAD9_RADIUS, left
            elif felt[0] == 7:  # the forearm pad's right surface line
                offset, normal = float(poses[7][:2, 3] @ -left) + rm.MODEL.pads[7].shape.size[0], -left
            else:  # pad 8's right end cap, a flat disc facing right
                cap = poses[PAD8][:2, 3] - poses[PAD8][:2, 2] * rm.MODEL.pads[PAD8].shape.size[1] / 2
                offset, normal = float(cap @ -left), -left
            offset -= result.speed * (PAD_DELAY_S + self._stop_time() / 2)
            support = Support((float(normal[0]), float(normal[1])), offset)
            back = shape.pose(float(result.snap.q[0]) - turn * 0.02 / max(r, 0.3))
            yield _Move("back off", np.array([self._robot_q(), back]), p.pad_speed_m_s * 2, None, tool=False)
        yield from self._tip_rise(float(self._robot_q()[0]))
        return support

    def _crowding(self, poses: list[np.ndarray], exclude: str, localized_only: bool = False) -> float:
        """How far the low pads of these poses would reach into the other hypotheses (m; 0: clear)."""
        others = [x for x in self._hypotheses() if x.name != exclude and (x.localized or not localized_only)]
        if not others or not poses:
            return 0.0
        centres = np.array([x.position for x in others])
        radii = np.array([0.5 * math.hypot(*x.size) + 0.25 * max(x.uncertainty) + 0.01 for x in others])
        tops = np.array(
            [x.height if x.height is not None else self.workcell.max_object_height for x in others]
        )
        worst = 0.0
        for q in poses:
            for pad, T in zip(rm.MODEL.pads, pad_poses(q, self._base()), strict=True):
                bottom = T[2, 3] - self.workcell.table_height - pad.shape.size[0]
                if pad.shape.kind != "cylinder" or bottom > min(tops.max(), self._z_clear):
                    continue
                half = pad.shape.size[1] / 2
                points = T[:2, 3] + np.array([[-half], [0.0], [half]]) * T[:2, 2]  # its ends and middle
                gap = np.linalg.norm(centres - points[:, None, :], axis=2) - radii - pad.shape.size[0]
                gap[:, tops < bottom - 0.01] = np.inf  # this pad passes over that one
                worst = max(worst, float(-gap.min()))
        return worst

    def _top(self, h: Hypothesis, u: np.ndarray, s_in: float, pan: float) -> Iterator[_Step]:
        """Lower pad 8 onto the top just beyond the near side; the top's z, or None."""
        p = self.params
        shape = ArmShape("tip", s_in + p.min_half_width, p.tip_wrist_z)
        yield from self._tip_rise(pan)
        hover = self._tip_hover(shape).pose(pan)
        if not (yield from self._joints_to(hover, "over")):
            return None
        low = shape.pose(pan)
        yield _Move(
            "lower", np.array([self._robot_q(), low]), p.top_speed_m_s, GuardSpec(ALL_PADS), tool=False
        )
        result = self._result
        assert result is not None
        top = None
        if result.touched and result.reason.startswith(f"pad {PAD8} "):
            pad = pad_poses(result.snap.q, self._base())[PAD8]
            top = float(pad[2, 3]) - PAD8_RADIUS + result.speed * TOP_DELAY_S
        yield from self._tip_rise(pan)
        return top

    def _tip_land(self, shape: ArmShape, pan: float) -> Iterator[_Step]:
        """Over the tip shape's hover twin at pan, then lower into it; False if it landed on something."""
        hover = self._tip_hover(shape).pose(pan)
        if not (yield from self._joints_to(hover, "over")):
            return False
        low = shape.pose(pan)
        guard = GuardSpec(ALL_PADS)
        # Onto ground the sweeps passed over freely, and clear of every hypothesis: briskly.
        speed = self.params.lower_speed_m_s
        if self._free_under(shape, pan) and self._crowding([low], exclude="") <= 0.0:
            speed = self.params.free_lower_speed_m_s
        yield _Move("lower", np.array([self._robot_q(), low]), speed, guard, tool=False)
        assert self._result is not None
        if self._result.touched:
            yield from self._tip_rise(pan)
            return False
        return True

    def _free_under(self, shape: ArmShape, pan: float) -> bool:
        """Whether every low pad of the shape at pan lands where the sweeps found no object."""
        if self._coverage_key is None or not self.bb.exists("coverage"):
            return False
        coverage = self.bb.get("coverage")
        if coverage is None:
            return False
        fp = footprint(shape, self.workcell.max_object_height, 0.0, tuple(range(11)), inset=False)
        # Covered: an object standing there would have been felt (the hypotheses are checked apart).
        # Only a cell neither covered nor explained can spoil it.
        unknown = np.flatnonzero(~(coverage.covered | coverage.explained))
        return not coverage.near_discs(unknown, fp, heading(pan)).any()

    def _tip_rise(self, pan: float) -> Iterator[_Step]:
        """Straight up from a cane-tip pose into its hover twin (the reach kept)."""
        q = self._robot_q()
        shape = self._tip_at(q)
        if shape is None:
            return
        up = self._tip_hover(shape).pose(pan)
        yield _Move("rise", np.array([q, up]), self.params.rise_speed_m_s, None, tool=False)

    def _tip_at(self, q: np.ndarray) -> ArmShape | None:
        """The cane-tip shape the arm is in (its wrist's reach), or None if it is not in one."""
        if abs(q[4] + math.pi / 2) > 1e-3 or link_poses(q)["flange"][2, 2] < 0.9:
            return None
        wrist = link_poses(q)["wrist_1_link"][:3, 3]
        return ArmShape("tip", float(math.hypot(wrist[0], wrist[1])), self.params.tip_wrist_z)

    def _tip_hover(self, shape: ArmShape) -> ArmShape:
        return hover_shape(shape, self._z_clear - self.workcell.table_height, 0.3)

    # -- from above: the fingertips --------------------------------------------------------------
    def _from_above(self, h: Hypothesis) -> Iterator[_Step]:
        """Localize h with the gripper alone, for an object the low arm cannot reach along any line.

        The gripper comes down slowly with its fingers wide open and closing across the line
        the centre is least sure of, at points along that line (the middle first, then out
        to the doubt), until pad 10 on the body's bottom lands on the top between the
        fingers: a soft landing straight down, felt at once by the wrist, that cannot tip,
        push or break anything (closed fingertips are rigid: they broke a glass at 290 N).
        The body's bottom is 10 cm long along the line, so landings 5 cm apart leave no gap;
        then the taxel straddles as for any other. Returns the refined hypothesis, None if
        no landing met a top, h if no point could be tried.
        """
        p = self.params
        self._sync_obstacles(exclude=h.name)  # the moves come down onto it
        axis = np.array(h.axis, dtype=float)
        axis /= max(float(np.linalg.norm(axis)), 1e-9)
        line_yaw = float(math.atan2(axis[1], axis[0]))
        yaw = line_yaw + math.pi / 2  # the fingers close across the doubtful line
        guess = np.array(h.position, dtype=float)
        reach = max(h.uncertainty[0], p.landing_step_m)
        offsets = [0.0]
        for k in range(1, int(reach / p.landing_step_m + 0.5) + 1):
            offsets += [k * p.landing_step_m, -k * p.landing_step_m]
        hit, top, tried = None, None, 0
        for along in offsets:
            if self._over_budget():
                break
            point = guess + along * axis
            if any(_inside(tuple(point), x, 0.03) for x in self._hypotheses() if x.name != h.name):
                continue  # that is another object's top
            tried += 1
            landed = yield from self._body_top(point, yaw, h)
            # Pressed near the bottom's edge: the top reaches out beyond it; land again over
            # where it pressed, until the top presses near the middle (its centre). A finger
            # stopped on something: a top stands under that finger; the bottom lands there
            # (unless the bottom has felt a top already: a finger then met its rim).
            for _ in range(2):
                if landed is None or np.linalg.norm(landed[1] - point) < 0.02 or self._over_budget():
                    break
                point = landed[1]
                again = yield from self._body_top(point, yaw, h)
                if again is not None and (again[0] is not None or landed[0] is None):
                    landed = again
                elif landed[0] is None:
                    landed = None
            if landed is not None and landed[0] is not None:
                top, hit = landed
                break
        if hit is None:
            yield from self._rise_clear()
            return None if tried else h
        return (yield from self._fingers(h, hit, [], top, line_yaw))

    def _body_top(self, point: np.ndarray, yaw: float, h: Hypothesis) -> Iterator[_Step]:
        """The open gripper lowered at point until pad 10's bottom meets a top: (top z, its centre).

        Quickly until the fingertips are at the highest top there can be, at the fingers'
        descending speed until pad 10 is, then slowly to the lowest; the wrist's wrench (pad 10
        hangs on the gripper, beyond the sensor) stops it at the first touch, and the taxels at
        a finger's (a finger on a top is no top under the bottom: the top's height would be a
        finger too high, and the fingers would come down onto it again). Pressed a little
        firmer and held still, the wrench says where under the flat bottom the top pressed
        (`skills.top_press`): its centre, to a few mm, so the fingers then come down clear of
        its rim. None: no top there; (None, the finger's xy): a finger's end stopped on
        something below the tallest top, where the bottom may land instead. No guard stops a
        rigid finger end gently (the arm's stiffness: 365, 118 and 65 N on a can's top at 3, 1
        and 0.5 cm/s, in the first physics step), so the next landing puts the soft bottom there.
        """
        p = self.params
        z0 = self.workcell.table_height
        yield _Grip("open", p.open_width_m)
        if not (yield from self._move_above(point, yaw)):
            return None
        highest = z0 + self.workcell.max_object_height + 0.01
        least = h.min_height if h.min_height is not None else 0.0
        lowest = z0 + max(least, p.min_top_m) - 0.01
        guard = GuardSpec(ALL_PADS, wrench_force_n=p.wrench_force_n)
        assert self._robot is not None
        result = None
        for z, speed, what, taxels in self._top_stages(highest, lowest - BODY_ABOVE_TCP):
            if self._tcp(self._robot.sense())[2, 3] <= z + 1e-3:
                continue
            yield from self._line_to(np.array([*point, z]), speed, what, guard, taxel_n=taxels)
            result = self._result
            assert result is not None
            if result.touched:
                break
        if result is None:
            return None
        # Above the tallest object expected (a blip, or a start), or a finger: no top here.
        high = what != "top"
        landed = None
        felt = result.reason.startswith("wrench") or result.reason.startswith("pad 10")
        if result.touched and result.reason.startswith("taxels") and what in ("descend", "top"):
            tcp = self._tcp(result.snap)
            side = -1.0 if result.reason.startswith("taxels right") else 1.0  # the left finger is +y
            finger = tcp[:2, 3] + side * tcp[:2, 1] * result.snap.gripper_width / 2
            landed = (None, finger)
        if result.touched and felt and not high:
            z_tcp = float(self._tcp(result.snap)[2, 3])
            wrench, bottom = yield from self._firm_wrench()
            tcp = self._tcp(self._robot.sense())
            if bottom:
                top, at = z_tcp + BODY_ABOVE_TCP, pressed_point(wrench, tcp)
            else:  # a finger's rigid end met a top (the wrench, with pad 10 untouched): under it
                top = z_tcp - TIP_BELOW_TCP
                at = pressed_point(wrench, tcp, FINGER_END_BELOW_SENSOR)
            landed = (top, point if at is None else at)
            # Off the top first: a guard started while pressing lets the rise go.
            up = tcp[:3, 3] + np.array([0.0, 0.0, 0.02 + PRESS_M])
            yield from self._line_to(up, p.return_speed_m_s, "off the top", GuardSpec(ALL_PADS), check=False)
        self.feedback_message = f"top: {result.reason or 'nothing'}"
        return landed

    def _firm_wrench(self) -> Iterator[_Step]:
        """Pad 10 pressed a few mm further onto the top it met, then the wrench held still.

        Returns (the mean wrench, whether pad 10 is pressed: else a finger met the top, and a
        rigid finger is pressed no further)."""
        assert self._robot is not None
        snap = self._robot.sense()
        if -float(snap.wrench[2]) < PRESS_N:
            # Pad 10 already touches: only the other pads, the wrench and the fingers guard it.
            press = GuardSpec(tuple(x for x in ALL_PADS if x != 10), wrench_force_n=PRESS_N)
            down = self._tcp(snap)[:3, 3] - np.array([0.0, 0.0, PRESS_M])
            yield from self._line_to(
                down, PRESS_SPEED_M_S, "press", press, check=False, taxel_n=2 * self.params.taxel_force_n
            )
        yield _Hold("hold", HOLD_S)
        snap = self._robot.sense()
        calibration = self.bb.get("calibration") if self.bb.exists("calibration") else None
        bottom = calibration is None or 10 in set(int(x) for x in calibration.touched(snap.pad_pressure))
        return (np.mean(self._held, axis=0) if self._held else snap.wrench), bottom

    # -- gripper probes --------------------------------------------------------------------------
    def _slide(
        self,
        centre: np.ndarray,
        yaw: float,
        sign: float,
        z: float,
        known: list[Touch],
        beyond: float = -0.005,
    ) -> Iterator[_Step]:
        """Slide along sign * (closing axis) until a finger pad meets the object; the touch, or None.

        Quickly up to where the object could start (the widest of the size class, or a little
        short of the outline felt so far), then at the probing speed.
        """
        p = self.params
        assert self._robot is not None
        u = sign * np.array([math.cos(yaw), math.sin(yaw)])
        width = self._robot.sense().gripper_width
        guard = GuardSpec(ALL_PADS, wrench_force_n=p.wrench_force_n)
        taxel_n = p.taxel_force_n
        # The trailing finger's face starts width/2 behind the TCP; the object's side along -u:
        reach_side = p.max_half_width
        if len(known) >= 2:
            pts = np.array([t.point for t in known])
            reach_side = float(np.max((centre - pts) @ u)) + 0.01
        free = max(0.0, width / 2 - reach_side - 0.02)
        if free > 0.005:
            quick = np.array([*(centre + free * u), z])
            yield from self._line_to(
                quick, p.approach_probe_speed_m_s, "probe", guard, check=False, taxel_n=taxel_n, against=True
            )
            if self._result is not None and self._result.touched:
                pass  # touched early: handled below as the touch
        end = np.array([*(centre + (width / 2 + beyond) * u), z])
        if self._result is None or not self._result.touched or free <= 0.005:
            yield from self._line_to(
                end, p.probe_speed_m_s, "probe", guard, check=False, taxel_n=taxel_n, against=True
            )
        # Only the finger ahead felt something, barely: most often its rest reading had drifted
        # over a long slow slide (nothing stands beyond it where it came from). Once, from a
        # fresh rest: a real touch there presses harder at once and stops it again.
        ahead = "left" if sign > 0 else "right"
        result = self._result
        if (
            result is not None
            and result.touched
            and result.reason.startswith(f"taxels {ahead} ")
            and float(window_load(result.snap.taxels, self._rest_taxels()).max()) < 2 * taxel_n
        ):
            self._taxel_history.clear()
            yield from self._line_to(
                end, p.probe_speed_m_s, "probe", guard, check=False, taxel_n=taxel_n, against=True
            )
        result = self._result
        assert result is not None
        touch = None
        if result.touched and result.reason.startswith("taxels"):
            snap = result.snap
            tcp = self._tcp(snap)
            correction = result.speed * (TAXEL_DELAY_S + self._stop_time() / 2)
            y_tool = tcp[:3, 1]
            # The finger behind the motion meets the object: the left one (+y) when sliding along -y.
            # The one ahead pressed from outside is no side of this object (something else).
            finger = 0 if sign < 0 else 1
        if (
            result.touched
            and result.reason.startswith("taxels")
            and ("left", "right")[finger] in result.reason
        ):
            face = tcp[:3, 3] + (1 if finger == 0 else -1) * y_tool * snap.gripper_width / 2
            face[:2] -= correction * u
            across = taxel_offset(snap.taxels[finger])
            if across is not None:
                face += across * tcp[:3, 0]
            touch = Touch(
                (float(face[0]), float(face[1])), (float(u[0]), float(u[1])), float(face[2]), across
            )
            self.bb.touches = [*self.bb.touches, touch]
        yield from self._line_to(np.array([*centre, z]), p.return_speed_m_s, "back", None, check=False)
        return touch

    def _move_above(self, xy: np.ndarray, yaw: float) -> Iterator[_Step]:
        """A planned move to point down above xy (fingers above everything known); False if no path."""
        assert self._robot is not None and self._world is not None
        yield from self._rise_clear()
        pose = down_pose((xy[0], xy[1], self._z_clear + FINGER_HANG + 0.02), yaw)
        snap = self._robot.sense()

        def to_pose() -> PlanResult:
            return plan_to_pose(
                self._world,
                self._robot_q(),
                pose,
                # The grasp's posture (elbow up): lifting from the last straddle must not meet
                # the elbow's stretch (seed 11: 28 cm up) when the grasp goes on from there.
                reference=reference_q((float(xy[0]), float(xy[1]))),
                time_budget_s=1.0,
                seed=0,
                gripper_width=snap.gripper_width,
            )

        result = self._transit(to_pose)
        if not result.ok and (yield from self._escape(result.reason)):
            result = self._transit(to_pose)
        if not result.ok or result.path is None:
            self.feedback_message = f"cannot reach above the hypothesis: {result.reason}"
            return False
        guard = GuardSpec(ALL_PADS, wrench_force_n=3 * self.params.wrench_force_n)
        yield _Move("over", result.path, self.params.approach_speed_m_s, guard, tool=False)
        if not self._arrived():
            return False
        yield from self._line_to(pose[:3, 3], self.params.return_speed_m_s, "settle")
        return True

    def _joints_to(self, q: np.ndarray, what: str) -> Iterator[_Step]:
        """A planned joint move around everything known, from above it all; False if there is no path."""
        assert self._robot is not None and self._world is not None
        start = self._robot_q()
        if np.max(np.abs(start - q)) < 1e-3:
            return True
        yield from self._rise_clear()
        snap = self._robot.sense()

        def to_q() -> PlanResult:
            return plan(
                self._world, self._robot_q(), q, time_budget_s=1.0, seed=0, gripper_width=snap.gripper_width
            )

        result = self._transit(to_q)
        if not result.ok and (yield from self._escape(result.reason)):
            result = self._transit(to_q)
        if not result.ok or result.path is None:
            self.feedback_message = f"no path: {result.reason}"
            return False
        guard = GuardSpec(ALL_PADS, wrench_force_n=3 * self.params.wrench_force_n)
        yield _Move(what, result.path, self.params.approach_speed_m_s, guard, tool=False)
        return self._arrived()

    def _arrived(self) -> bool:
        """Whether the planned move just made got where it was going. A touch on the way (a
        pad's blip, or something not known) stops it short, and what was to follow would start
        from there: seed 53's cane tip, stopped by a blip of pad 10 70 cm short, was lowered
        from there across the table onto a box and rose off it unguarded, tipping it."""
        result = self._result
        if result is not None and result.touched:
            self.feedback_message = f"stopped on the way: {result.reason}"
            return False
        return True

    def _transit(self, planned: Callable[[], PlanResult]) -> PlanResult:
        """A planned move between poses above everything, kept above the table's standing room
        where it can be: an object not found yet may stand anywhere there, and a link moving
        at the planned speed meets it before a pad's touch can stop the arm (seed 15: the
        wrist hit an unfound box at 605 N). Else as the known world allows."""
        assert self._world is not None
        w = self.workcell
        room = standing_room(w.region_x, w.region_y, w.max_object_height + 0.01, w.table_height)
        self._world.add_obstacle(room)
        try:
            result = planned()
        finally:
            self._world.remove_obstacle(room.name)
        return result if result.ok else planned()

    def _escape(self, reason: str | None) -> Iterator[_Step]:
        """Where the planner finds the arm's start inside a hypothesis' margin (a probe left it
        close by): straight up out of it, the tool kept as it is; whether it moved."""
        if not reason or "start in collision" not in reason:
            return False
        assert self._robot is not None
        tcp = self._tcp(self._robot.sense())
        up = tcp[:3, 3] + np.array([0.0, 0.0, 0.15])
        yield from self._line_to(up, self.params.rise_speed_m_s, "escape", GuardSpec(ALL_PADS), check=False)
        return bool(self._result is not None and not self._result.reason.startswith("no line"))

    def _rise(self, z_tcp: float) -> Iterator[_Step]:
        assert self._robot is not None
        tcp = self._tcp(self._robot.sense())
        if tcp[2, 2] > -0.9:  # not pointing down: a cane-tip pose rises into its hover twin
            yield from self._tip_rise(float(self._robot_q()[0]))
            return
        if z_tcp > tcp[2, 3] + 1e-3:
            yield from self._line_to(
                np.array([tcp[0, 3], tcp[1, 3], z_tcp]), self.params.return_speed_m_s, "rise"
            )

    def _rise_clear(self) -> Iterator[_Step]:
        yield from self._rise(self._z_clear + FINGER_HANG)

    def _turn_to(self, pose: np.ndarray, taxel_n: float | None = None) -> Iterator[_Step]:
        """Move the tool to a pose: pointing down over the same spot, a wrist-3 turn; else a line.

        `taxel_n`: the finger pads guard it too (turning around an object)."""
        assert self._robot is not None and self._probe_world is not None
        snap = self._robot.sense()
        here = self._tcp(snap)
        q = self._robot_q()
        if here[2, 2] < -0.99 and np.linalg.norm(here[:3, 3] - pose[:3, 3]) < 0.03:
            if np.linalg.norm(here[:3, 3] - pose[:3, 3]) > 1e-3:
                yield from self._line_to(pose[:3, 3], self.params.rise_speed_m_s, "across", taxel_n=taxel_n)
                if taxel_n is not None and self._result is not None and self._result.touched:
                    return
                q = self._robot_q()
            yaw = math.atan2(pose[1, 1], pose[0, 1])
            goal = wrist_turned(q, yaw, self._base(), from_yaw=math.atan2(here[1, 1], here[0, 1]))
            if goal is not None:
                guard = GuardSpec(ALL_PADS, wrench_force_n=15.0)
                path = np.array([q, goal])
                yield _Move("turn", path, self.params.rise_speed_m_s, guard, tool=False, taxel_n=taxel_n)
                return
        line = straight_line(
            self._probe_world, self._robot_q(), pose, keep_orientation=False, gripper_width=snap.gripper_width
        )
        if len(line.path) >= 2:
            # Few waypoints, as for any tool line: through every IK step the timing stopped and
            # went (seed 10: a quarter turn of the wrist in 6.1 s instead of about 1).
            path = _decimate(line.path, self._base())
            yield _Move("turn", path, self.params.return_speed_m_s, GuardSpec(ALL_PADS, wrench_force_n=15.0))

    def _line_to(
        self,
        xyz: np.ndarray,
        speed: float,
        what: str,
        guard: GuardSpec | None = None,
        check: bool = True,
        taxel_n: float | None = None,
        against: bool = False,
    ) -> Iterator[_Step]:
        """A straight tool line to xyz, orientation kept; `against`: stopped when the wrist feels
        the tool held back along the line (`skills.probe_guards.with_push`)."""
        assert self._robot is not None and self._probe_world is not None and self._world is not None
        snap = self._robot.sense()
        target = self._tcp(snap)
        target[:3, 3] = xyz
        world = self._world if check else self._probe_world
        line = straight_line(world, self._robot_q(), target, gripper_width=snap.gripper_width)
        if not line.ok and check:
            line = straight_line(self._probe_world, self._robot_q(), target, gripper_width=snap.gripper_width)
        if len(line.path) < 2:
            self._result = _Result(False, f"no line: {line.reason}", snap, speed)
            return
        guard = guard if guard is not None else GuardSpec(ALL_PADS, wrench_force_n=15.0)
        way = None
        if against:
            way = np.asarray(xyz, dtype=float) - self._tcp(snap)[:3, 3]
            way = way / max(float(np.linalg.norm(way)), 1e-9)
        yield _Move(what, _decimate(line.path, self._base()), speed, guard, taxel_n=taxel_n, against=way)

    def _sync_obstacles(self, exclude: str | None = None) -> None:
        """Every hypothesis (but `exclude`, being touched) as a box the planner keeps clear of."""
        assert self._world is not None
        for o in self._world.obstacles:
            if o.name.startswith("hypothesis "):
                self._world.remove_obstacle(o.name)
        z0 = self.workcell.table_height
        for h in self._hypotheses():
            if h.name == exclude:
                continue
            box = h.obstacle(self.params.hypothesis_margin_m, self.workcell.max_object_height, z0)
            self._world.add_obstacle(box.__class__(f"hypothesis {h.name}", box.center, box.size, box.yaw))

    def _base(self) -> np.ndarray:
        assert self._world is not None
        return self._world.base_pose

    def _tcp(self, snap: Snapshot) -> np.ndarray:
        return fk(snap.q, rm.TOOL_OFFSET, self._base())

    def _robot_q(self) -> np.ndarray:
        assert self._robot is not None
        return self._robot.commanded_q

    def _stop_time(self) -> float:
        assert self._robot is not None
        return self._robot.config.stop_time_s

    # -- the tick --------------------------------------------------------------------------------
    def _advance(self) -> bool:
        """Start the next step; False when the plan is done."""
        assert self._robot is not None and self._steps is not None
        self._step = next(self._steps, None)
        if self._step is None:
            return False
        robot = self._robot
        if isinstance(self._step, _Hold):
            self._hold_until = robot.time + self._step.seconds
            self._held = []
            self.feedback_message = self._step.what
            return True
        if isinstance(self._step, _Grip):
            robot.set_gripper(self._step.width)
            self._grip_since = robot.time
            self.feedback_message = self._step.what
            return True
        step = self._step
        path = np.vstack([robot.commanded_q, step.path[1:]]) if len(step.path) > 1 else step.path
        if step.tool:
            scale = _tool_speed_scale(path, step.speed_m_s, self._base())
        else:
            scale = _pad_speed_scale(path, step.speed_m_s)
        trajectory: JointTrajectory = timed(path, scale)
        calibration = self.bb.get("calibration") if self.bb.exists("calibration") else None
        start = robot.sense()
        guard = make_guard(step.guard, calibration, start) if step.guard else None
        if step.taxel_n is not None:
            guard = with_taxels(guard, self._rest_taxels(start), step.taxel_n)
        if step.against is not None:
            tcp = self._tcp(start)
            guard = with_push(guard, tcp[:3, :3].T @ step.against)
        self._motion_id = robot.execute(trajectory, guard)
        self.feedback_message = step.what
        return True

    def _rest_taxels(self, snap: Snapshot | None = None) -> np.ndarray:
        """The finger pads' untouched reading a probe compares with: the mean of the last few
        readings while not probing, else the current one."""
        if len(self._taxel_history) >= 4:
            return np.mean(self._taxel_history, axis=0)
        assert self._robot is not None
        return (snap or self._robot.sense()).taxels

    def update(self) -> Status:
        robot = self._robot
        assert robot is not None
        snap = robot.sense()
        probing = isinstance(self._step, _Move) and self._step.taxel_n is not None
        if not probing and (
            not self._taxel_history
            or (  # each taxel frame is a new read-only array: the same one is the same reading
                snap.taxels is not self._taxel_history[-1]
                and not np.array_equal(snap.taxels, self._taxel_history[-1])
            )
        ):
            self._taxel_history.append(
                snap.taxels
            )  # untouched readings: the rest the next probe compares with
        if self._step is None:
            return Status.SUCCESS
        if isinstance(self._step, _Hold):
            self._held.append(snap.wrench)
            if robot.time < self._hold_until - 1e-9:
                return Status.RUNNING
            self._result = _Result(False, "", snap, 0.0)
        elif isinstance(self._step, _Grip):
            settled = (
                abs(snap.gripper_width - self._step.width) < 0.003 or robot.time - self._grip_since > 2.0
            )
            if not settled:
                return Status.RUNNING
            self._result = _Result(False, "", snap, 0.0)
        else:
            waiting = still_moving(snap, self._motion_id)
            if waiting is Status.FAILURE:
                self.feedback_message = f"protective stop: {snap.motion.reason}"
            if waiting is not None:
                return waiting
            motion = snap.motion
            touched = motion.state is MotionState.GUARD_STOP
            self._result = _Result(touched, motion.reason, snap, self._step.speed_m_s)
        return Status.RUNNING if self._advance() else Status.SUCCESS

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID and self._robot is not None:
            self._robot.stop(f"{self.name} cancelled")


def _pads_in(reason: str) -> list[int]:
    """The pads a guard stop names ("pad 7 (+2.7 Pa),9 (...)" -> [7, 9])."""
    if not reason.startswith("pad "):
        return []
    return [int(part.strip().split(" ")[0]) for part in reason[4:].split(",") if part.strip()]


def _centre_from(supports: list[Support], guess: np.ndarray, half: float) -> np.ndarray:
    """The centre of a disc touching every support line (its radius too, given three or more)."""
    normals = np.array([s.normal for s in supports], dtype=float)
    offsets = np.array([s.offset for s in supports], dtype=float)
    if len(supports) >= 3:
        a = np.hstack([normals, -np.ones((len(supports), 1))])
        sol, *_ = np.linalg.lstsq(a, offsets, rcond=None)
        if half * 0.5 < sol[2] < half * 2.5:
            return sol[:2]
    sol, *_ = np.linalg.lstsq(normals, offsets + half, rcond=None)
    if len(supports) < 2:  # one line: keep the guess along it
        n = normals[0]
        return guess + (offsets[0] + half - float(guess @ n)) * n
    return sol


ROUND_DOUBT_RMS_M = 0.0008  # a circle fitting worse than this (cylinders: 0.3-1.0 mm) ...
ROUND_DOUBT_RATIO = 1.25  # ... and a rectangle fitting about as well may be a box


def _one_axis(touches: list[Touch]) -> np.ndarray | None:
    """The closing axis when there are touches from both sides along it and along no other."""
    if len(touches) < 2:
        return None
    a = np.array(touches[0].direction, dtype=float)
    dots = [float(np.dot(t.direction, a)) for t in touches]
    if any(abs(d) < 0.99 for d in dots) or min(dots) > 0:
        return None
    return a


def _round_in_doubt(fit: FootprintFit | None) -> bool:
    """Whether a circle was chosen that fits the touches about as well as a rectangle does.

    Boxes at 41-44 deg to the closing directions (seeds 12, 31) fitted 1.3-3.3 mm as circles
    and within 0.8 times that as rectangles, cylinders 0.3-1.0 mm and at least 1.6 times
    worse as rectangles; the boxes were taken for 8.5 cm cylinders, the grasp closed on
    two corners and the box slipped out on the carry.
    """
    return (
        fit is not None
        and fit.shape == "cylinder"
        and fit.rms > ROUND_DOUBT_RMS_M
        and fit.rms_other < ROUND_DOUBT_RATIO * fit.rms
    )


def _widest_gap(turns: list[float]) -> float:
    """The closing direction halfway across the widest gap between those tried (mod 180 deg)."""
    angles = sorted(t % math.pi for t in turns)
    gaps = [(b - a, a) for a, b in itertools.pairwise([*angles, angles[0] + math.pi])]
    width, start = max(gaps)
    return start + width / 2


def _doubt_across(h: Hypothesis, v: np.ndarray) -> float:
    """How far (two sigma) the hypothesis' centre may be off along the direction v."""
    axis = np.array(h.axis, dtype=float)
    axis /= max(float(np.linalg.norm(axis)), 1e-9)
    major, minor = float(abs(axis @ v)), float(abs(axis[0] * v[1] - axis[1] * v[0]))
    return math.hypot(major * h.uncertainty[0], minor * h.uncertainty[1])


def _inside(point: tuple[float, float], h: Hypothesis, margin: float) -> bool:
    """Whether a point lies within h's footprint grown by margin."""
    c, s = math.cos(h.yaw), math.sin(h.yaw)
    dx, dy = point[0] - h.position[0], point[1] - h.position[1]
    along, across = abs(dx * c + dy * s), abs(-dx * s + dy * c)
    return along <= h.size[0] / 2 + margin and across <= h.size[1] / 2 + margin


def _known_world(workcell: Workcell, robot: Robot) -> CollisionModel:
    z0 = workcell.table_height
    base = np.eye(4)
    base[:3, 3] = robot.base_position
    return CollisionModel(
        [
            table_obstacle(workcell.table_center, workcell.table_size, z0),
            *bin_obstacles(workcell.bin_position, workcell.bin_size, workcell.bin_wall, z0),
        ],
        clearance=0.01,
        base_pose=base,
    )

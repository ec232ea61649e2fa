"""Place in bin: carry the held object above the known bin, lower it, open, confirm the release by touch.

The bin's place is known (the workcell), so the carry is planned, not felt: up to a
height where the hanging object clears the bin's walls and every other hypothesis,
across to a slot above the bin (a grid of slots over the bin's floor, taken in turn,
so objects do not land on each other), straight down to just above the floor, open. The release is
confirmed by touch, not assumed: the finger pads back at their rest reading and
the weight gone from the wrist. Then the tool retreats straight up. Whether the
object is in the bin is the judge's to say.
"""

from __future__ import annotations

import itertools

import numpy as np
from py_trees.common import Access
from pydantic import BaseModel, ConfigDict, Field

from robots import model as rm
from robots.kinematics import ik, tool_pose, tool_y_yaw
from skills.grasp import GRIP_FORCE_FLOOR, WRIST_TOUCH_N, Grip, _GraspBehaviour, vertical_load
from skills.grasp_motion import StepFailedError, Steps
from skills.grasp_plan import (
    BODY_ABOVE_TCP,
    GraspParams,
    GraspPlan,
    collision_model,
    down_pose,
    reference_q,
)
from skills.grasp_state import finger_forces
from skills.guards import GuardSpec
from skills.motion.planner import plan as plan_joints
from skills.workcell import Workcell

# The gripper's own pad (10) may brush the object it carries; the arm's pads guard the carry.
CARRY_GUARD = GuardSpec(pads=tuple(range(10)))
CARRY_RESUMES = 2  # a carry a pad blip stopped goes on from where it stands, this many times
BLIP_WAIT_S = 0.2  # standing still this long, a touch that is not there any more was a blip
RELEASE_RISE_M = 0.02  # up off a touch the lowering stopped on, before the release is checked
WALL_GAP_M = 0.005  # open fingers keep this far inside the bin's walls, where a slot had to move


class PlaceParams(BaseModel):
    """The place skill's parameters (a scenario's ``skills: place:`` overrides them)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    carry_clearance_m: float = Field(0.06, gt=0.0)
    """The hanging object's bottom stays this far above the bin walls and other hypotheses."""
    slip_allowance_m: float = Field(0.015, ge=0.0)
    """Extra hang assumed below the grasp, for an object that slid in the fingers."""
    release_gap_m: float = Field(0.02, ge=0.0)
    """The object's bottom this far above the bin floor when the fingers open."""
    slots: int = Field(3, ge=1)
    """Places along the bin's longer side, in each row."""
    rows: int = Field(2, ge=1)
    """Rows of them across its shorter side: with the defaults, six objects stand apart."""
    slot_margin_m: float = Field(0.075, ge=0.0)
    """Slot centres this far inside the bin's inner walls."""
    carry_speed: float = Field(0.8, gt=0.0, le=1.0)
    carry_smoothness: float = Field(0.7, gt=0.0, le=1.0)
    """Acceleration (and, squared, jerk) limits of the carry as a fraction of the arm's."""
    lower_speed_m_s: float = Field(0.5, gt=0.0)
    """Into the bin: a wrist touch (the object meeting something) stops it within a period."""
    lift_speed_m_s: float = Field(0.5, gt=0.0)
    """Up to the carry height with the object in the fingers (at 0.5 m/s as at 0.35, none
    dropped on three_objects seeds 7-26)."""
    retreat_speed_m_s: float = Field(1.0, gt=0.0)
    """Empty fingers up out of the bin: nothing to lose."""
    open_extra_m: float = Field(0.03, ge=0.0)
    """Open this much wider than the object to let go (the walls are near)."""
    release_timeout_s: float = Field(1.5, gt=0.0)
    planning_time_s: float = Field(1.0, gt=0.0)


def bin_slot(workcell: Workcell, index: int, params: PlaceParams) -> tuple[float, float]:
    """The xy of slot ``index``: a grid of `slots` along the bin's longer inner side by `rows`
    across it, cycled once every slot is taken.

    The row furthest from the robot fills first: an object for a nearer row is then never
    reached past the ones standing in the bin. Within a row the middle first, then the sides:
    the first object lands where there is most room.
    """
    (bx, by), (sx, sy, _) = workcell.bin_position, workcell.bin_size
    long_x = sx >= sy
    along = _spread(sx if long_x else sy, workcell.bin_wall, params.slot_margin_m, params.slots)
    across = _spread(sy if long_x else sx, workcell.bin_wall, params.slot_margin_m, params.rows)
    columns = sorted(range(params.slots), key=lambda i: abs(i - (params.slots - 1) / 2))
    axis = np.array([0.0, 1.0] if long_x else [1.0, 0.0])  # across the bin
    # Furthest from the robot's base first (the base stands at the origin).
    rows = sorted(range(params.rows), key=lambda j: -abs(float(np.array([bx, by]) @ axis + across[j])))
    row, column = divmod(index % (params.slots * params.rows), params.slots)
    a, c = along[columns[column]], across[rows[row]]
    return (bx + a, by + c) if long_x else (bx + c, by + a)


def _spread(size: float, wall: float, margin: float, n: int) -> list[float]:
    """n offsets from the bin's middle, evenly from `margin` inside one inner wall to the other."""
    half = max(0.0, (size - 2 * wall) / 2 - margin)
    return [0.0] if n == 1 else [-half + 2 * half * k / (n - 1) for k in range(n)]


def clear_of_walls(
    workcell: Workcell, slot: tuple[float, float], closing_yaw: float, opening: float, body: bool = False
) -> tuple[float, float]:
    """The slot, moved towards the bin's middle only as far as fingers open to `opening` (closing
    along `closing_yaw`) need to stay inside its inner walls, with WALL_GAP_M to spare; `body`:
    the gripper's body, with pad 10 round it, comes down below the rim too (a short object).

    A wide object held wide (four_objects' blind seed 306: a can gripped at 11.9 cm) would
    otherwise bring a finger down onto the wall of a slot by it, and a short one (seed 318's
    10 cm carton) the body, 15 cm long along the closing axis, onto the far wall.
    """
    u = np.array([np.cos(closing_yaw), np.sin(closing_yaw)])
    v = np.array([-u[1], u[0]])
    out, side = opening / 2 + rm.FINGER_THICKNESS, rm.FINGER_SIZE[0] / 2
    halves = [(out, side)]  # the fingers' outer faces
    if body:
        bx, by, _ = rm.GRIPPER_BODY_SIZE
        halves.append((by / 2 + rm.PAD_THICKNESS, bx / 2 + rm.PAD_THICKNESS))
    corners = [a * h_u * u + b * h_v * v for h_u, h_v in halves for a in (1, -1) for b in (1, -1)]
    reach = np.abs(corners).max(axis=0)  # per world axis, from the tool's centre
    centre = np.array(workcell.bin_position)
    inner = np.array(workcell.bin_size[:2]) / 2 - workcell.bin_wall
    offset = np.array(slot) - centre
    room = inner - reach  # how far off the middle the tool's centre may stand, per axis
    if np.all(np.abs(offset) <= room - 1e-3):  # a millimetre to spare: no contact at all
        return slot
    limit = np.maximum(room - WALL_GAP_M, 0.0)
    moved = centre + np.clip(offset, -limit, limit)
    return float(moved[0]), float(moved[1])


def carry_height(workcell: Workcell, plan: GraspPlan, others_tops: list[float], params: PlaceParams) -> float:
    """TCP height for the carry: the hanging object clears the bin and every other hypothesis."""
    z0 = workcell.table_height
    # Objects the robot has not found may stand anywhere, as tall as the size class.
    tops = [z0 + workcell.bin_size[2], z0 + workcell.max_object_height, *others_tops]
    return max(tops) + params.carry_clearance_m + plan.hang_below_tcp + params.slip_allowance_m


class _PlaceBehaviour(_GraspBehaviour):
    def __init__(
        self,
        name: str,
        workcell: Workcell,
        grasp_params: GraspParams,
        params: PlaceParams,
        placed_key: str = "/grasp/placed",
        **keys: str,
    ) -> None:
        super().__init__(name, workcell, grasp_params, **keys)
        self.place = params
        self.bb.register_key("placed", Access.WRITE, remap_to=placed_key)

    def carry_z(self) -> float:
        grasp: GraspPlan = self.bb.plan
        z0 = self.workcell.table_height
        tops = [z0 + h.height for h in self.others() if h.name != grasp.target.name]
        return carry_height(self.workcell, grasp, tops, self.place)

    def release_z(self, grasp: GraspPlan) -> float:
        """The TCP's height where the fingers open: the object's bottom just above the bin floor."""
        z0 = self.workcell.table_height
        return z0 + self.workcell.bin_wall + grasp.hang_below_tcp + self.place.release_gap_m

    def release_opening(self, grasp: GraspPlan, width: float) -> float:
        """How wide fingers holding at `width` open to let go: a little wider, within the plan's."""
        return min(width + self.place.open_extra_m, grasp.opening)

    def carry_model(self):
        grasp: GraspPlan = self.bb.plan
        return collision_model(
            self.workcell, self.others(), self.params.hypothesis_margin_m, exclude=grasp.target.name
        )


class CarryToBin(_PlaceBehaviour):
    """Lift to the carry height and move above the next free slot of the bin."""

    def steps(self) -> Steps:
        assert self.robot is not None
        model = self.carry_model()
        z_carry = self.carry_z()
        here = tool_pose(self.robot.commanded_q, model.base_pose)
        width = self.snap.gripper_width + 0.01
        if here[2, 3] < z_carry:
            up = np.array([0.0, 0.0, z_carry - here[2, 3]])
            yield from self.move_line(
                model, up, self.place.lift_speed_m_s, None, width, "lift to carry height"
            )
        index = int(self.bb.get("placed") or 0) if self.bb.exists("placed") else 0
        # The tool keeps its yaw in the world all the way: a held object that turned with the base
        # would spin between the pads, and a spinning contact is one the simulation squeezes hard.
        closing = tool_y_yaw(self.robot.commanded_q)
        grasp: GraspPlan = self.bb.plan
        slot = bin_slot(self.workcell, index, self.place)
        opening = self.release_opening(grasp, self.snap.gripper_width)
        rim = self.workcell.table_height + self.workcell.bin_size[2]
        body_low = self.release_z(grasp) + BODY_ABOVE_TCP - rm.GRIPPER_BOTTOM_PAD < rim + WALL_GAP_M
        placed_at = clear_of_walls(self.workcell, slot, closing, opening, body=body_low)
        if placed_at != slot:
            self.log.note(self.snap.time, "slot moved in from the bin's walls", slot=index)
        slot = placed_at
        above = down_pose((slot[0], slot[1], z_carry), closing)
        q_ref = reference_q(slot)
        q_ref[5] = self.robot.commanded_q[5] + (q_ref[0] - self.robot.commanded_q[0])
        branches = [q for q in ik(above, q_ref, base=model.base_pose) if model.is_valid(q, width)]
        if not branches:
            raise StepFailedError("no free arm pose above the bin")
        for attempt in range(CARRY_RESUMES + 1):
            result = plan_joints(
                model,
                self.robot.commanded_q,
                branches[0],
                time_budget_s=self.place.planning_time_s,
                seed=0,
                gripper_width=width,
            )
            if not result.ok:
                raise StepFailedError(f"no path to the bin: {result.reason}")
            path = _raise_dips(result.path, z_carry - 0.02, model.base_pose)
            guard = self.guard(CARRY_GUARD)
            motion = yield from self.move_joints(
                path[1:], self.place.carry_speed, guard, self.place.carry_smoothness
            )
            if not motion.reason:
                break
            # Stopped on a pad: a touch that is gone once the arm stands still was a blip of
            # the pad's reading (nothing pressed it); with the object still held, carry on.
            yield from self.wait(BLIP_WAIT_S)
            assert guard is not None
            if attempt == CARRY_RESUMES or guard(self.snap) is not None or not self._still_held():
                raise StepFailedError(f"touched on the way: {motion.reason}")
            self.log.note(self.snap.time, "carry resumed after a blip", reason=motion.reason)
        grip: Grip = self.bb.grip
        if not self._still_held():
            # Where it fell is not known (into the slot below, or back onto the table): the slot
            # stays free. Taken, with 3 slots, fragile seed 23's retried can went round to slot 0,
            # onto the glass.
            raise StepFailedError(
                "dropped on the way: " + ("the pads feel nothing" if grip.haptic else "the fingers closed")
            )
        self.feedback_message = f"above bin slot {index}"

    def _still_held(self) -> bool:
        """Whether the carried object is still between the fingers (`Grip.still_held`)."""
        grip: Grip = self.bb.grip
        return grip.still_held(self.snap, self.params.touch_n)


def _raise_dips(path: np.ndarray, min_tcp_z: float, base: np.ndarray) -> np.ndarray:
    """The path, checked so the tool (and what hangs from it) never dips below min_tcp_z.

    Joint moves between two poses at one height sag or bulge a little; a sag below the
    limit is answered by raising the arm (shoulder and elbow) at the worst point.
    """
    dense = [path[0]]
    for a, b in itertools.pairwise(path):
        n = max(2, int(np.max(np.abs(b - a)) / 0.05))
        dense.extend(a + (b - a) * t for t in np.linspace(0, 1, n)[1:])
    zs = np.array([tool_pose(q, base)[2, 3] for q in dense])
    if zs.min() >= min_tcp_z:
        return path
    worst = dense[int(np.argmin(zs))].copy()
    worst[1] -= 0.15  # shoulder up
    return np.vstack([path[0], worst, path[-1]])


class LowerIntoBin(_PlaceBehaviour):
    """Lower straight down to just above the bin floor (a wrist touch stops it), then open."""

    def steps(self) -> Steps:
        assert self.robot is not None
        grasp: GraspPlan = self.bb.plan
        grip: Grip = self.bb.grip
        model = self.carry_model()
        z_release = self.release_z(grasp)
        here = tool_pose(self.robot.commanded_q, model.base_pose)
        width = self.snap.gripper_width
        # The hanging object is not in the collision model: it is lowered only as far as its
        # bottom may go, the release gap above the floor.
        wrist_rest = self.snap.wrench[:3].copy()

        def guard(snap):
            push = float(np.linalg.norm(snap.wrench[:3] - wrist_rest))
            return f"wrist touch ({push:.1f} N)" if push > WRIST_TOUCH_N else None

        down = np.array([0.0, 0.0, z_release - here[2, 3]])
        motion = yield from self.move_line(
            model, down, self.place.lower_speed_m_s, guard, width + 0.01, "lower into bin"
        )
        grip.holding = False
        open_to = self.release_opening(grasp, width)
        yield from self.gripper(open_to, GRIP_FORCE_FLOOR, 0.16)
        # The slot is taken from here on, whatever the release check says: a next object
        # lowered onto this one would fall off it and out of the bin.
        placed = int(self.bb.get("placed") or 0) if self.bb.exists("placed") else 0
        self.bb.placed = placed + 1
        if motion.reason:
            # Stopped on a touch (the object met the floor or another, and may have slid up
            # against the gripper's bottom): off it, so no press on the wrist reads as weight.
            yield from self.move_line(
                model, np.array([0.0, 0.0, RELEASE_RISE_M]), 0.05, None, open_to + 0.005, "off the touch"
            )
        self.feedback_message = f"opened to {open_to * 100:.1f} cm in slot {placed}"


class ConfirmRelease(_PlaceBehaviour):
    """Released? The finger pads back at their rest reading and the weight gone from the wrist."""

    def steps(self) -> Steps:
        assert self.robot is not None
        grip: Grip = self.bb.grip
        start = self.robot.time
        window: list[np.ndarray] = []
        while True:
            yield
            snap = self.snap
            window = [*window[-9:], snap.wrench[:3].copy()]
            forces = finger_forces(snap.taxels, grip.rest)
            free = float(np.max(forces)) < self.params.touch_n
            weight = vertical_load(window)
            if free and len(window) >= 10 and weight < self.params.min_weight_n:
                break
            if self.robot.time - start > self.place.release_timeout_s:
                raise StepFailedError(f"still holding: pads {np.round(forces, 1)} N, wrist {weight:.2f} N")
        placed = int(self.bb.get("placed") or 0) if self.bb.exists("placed") else 0
        self.log.note(snap.time, "released", slot=placed - 1)
        self.log.binned.add((self.hypotheses_key, self.bb.plan.target.name))
        self.feedback_message = "pads at rest, no weight"


class Retreat(_PlaceBehaviour):
    """Straight up out of the bin to the carry height."""

    def steps(self) -> Steps:
        assert self.robot is not None
        # Straight up: nothing stands above the bin, and fingers resting on a wall (the object
        # pushed them there) must not make the way out "in collision".
        sky = self.sky_model()
        here = tool_pose(self.robot.commanded_q, sky.base_pose)
        up = np.array([0.0, 0.0, max(0.0, self.carry_z() - here[2, 3])])
        yield from self.move_line(
            sky, up, self.place.retreat_speed_m_s, None, self.snap.gripper_width + 0.005, "retreat"
        )
        self.feedback_message = "out of the bin"


def place_sequence(
    workcell: Workcell, grasp_params: GraspParams, params: PlaceParams, keys: dict[str, str] | None = None
):
    """Carry To Bin -> Lower Into Bin -> Released? -> Retreat."""
    import py_trees

    kw = keys or {}
    return py_trees.composites.Sequence(
        "Place In Bin",
        memory=True,
        children=[
            CarryToBin("Carry To Bin", workcell, grasp_params, params, **kw),
            LowerIntoBin("Lower Into Bin", workcell, grasp_params, params, **kw),
            ConfirmRelease("Released?", workcell, grasp_params, params, **kw),
            Retreat("Retreat", workcell, grasp_params, params, **kw),
        ],
    )

"""The simulated UR10e + RG6 with its skin: `sense()` and commands, nothing else.

Skills talk to the robot through four calls: `sense()` (an immutable
`Snapshot`), `execute(trajectory, guard)`, `stop()` and `set_gripper()`.
The methods under "simulation hooks" are called by the simulation loop only.
Everything PyBullet stays inside this module.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import pybullet as pb
from pybullet_utils.bullet_client import BulletClient

from robots import model as rm
from robots.skin import SkinModel, SkinParams
from robots.snapshot import MotionState, MotionStatus, Snapshot
from robots.taxels import TaxelGrid, TaxelParams
from robots.urdf import URDF_PATH

_ARM_FORCES = list(rm.MAX_TORQUE)
_ARM_KP = [0.6] * 6
_ARM_KD = [1.0] * 6
PROTECTIVE_RELEASE_N = 20.0  # a motion started while pressing is stopped if the force grows this much
GRIP_LINKS = ("left_finger", "right_finger", "left_fingertip", "right_fingertip")
_NO_POINTS = np.empty(0)  # a finger pad with no contact points


class Trajectory(Protocol):
    """What the arm follows: anything with a duration and a sampler."""

    @property
    def duration(self) -> float: ...

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]: ...


Guard = Callable[[Snapshot], str | None]
"""Checked every control period during a motion; a non-empty string stops the arm and says why."""


class PhysicsError(RuntimeError):
    """The simulation blew up (NaN or absurd state); ends the episode, not the trial set."""


@dataclass(frozen=True)
class RobotConfig:
    skin: SkinParams = field(default_factory=SkinParams)
    taxels: TaxelParams = field(default_factory=TaxelParams)
    ft_force_noise_n: float = 1.0
    ft_torque_noise_nm: float = 0.05
    ft_update_hz: float = 500.0  # above the physics rate: one sample per physics step
    gripper_speed_m_s: float = 0.1
    gripper_force_n: float = 40.0
    pad_stiffness: float = 1000.0  # N/m per contact point; 0 keeps the pads rigid
    stop_time_s: float = 0.05  # guard stop: a linear velocity ramp to rest
    protective_force_n: float = 150.0  # an unrequested contact force above this stops the arm


class _StopRamp:
    """Decelerate linearly from the commanded state to rest."""

    def __init__(self, q0: np.ndarray, v0: np.ndarray, stop_time: float) -> None:
        self.q0, self.v0, self.duration = q0.copy(), v0.copy(), stop_time

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        t = min(max(t, 0.0), self.duration)
        T = self.duration
        return self.q0 + self.v0 * (t - t * t / (2 * T)), self.v0 * (1 - t / T)


class _Hold:
    def __init__(self, q: np.ndarray) -> None:
        self.q, self.duration = q.copy(), 0.0

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        return self.q, np.zeros(6)


class Robot:
    """The robot in one PyBullet client."""

    def __init__(
        self,
        client: BulletClient,
        config: RobotConfig,
        rng: np.random.Generator,
        base_position: tuple[float, float, float] = (0.0, 0.0, 0.0),
        q0: tuple[float, ...] = rm.HOME,
        physics_dt: float = 1.0 / 240.0,
        control_dt: float = 1.0 / 60.0,
    ) -> None:
        self.config = config
        self._c = client
        self._snapshot: Snapshot | None = None  # what sense() returns until the state changes
        self._rng = rng
        self.dt = physics_dt
        self.control_dt = control_dt
        self.base_position = tuple(base_position)
        self.id = client.loadURDF(str(URDF_PATH), base_position, useFixedBase=True)
        self._joint = {}
        self._link = {}
        for i in range(client.getNumJoints(self.id)):
            info = client.getJointInfo(self.id, i)
            self._joint[info[1].decode()] = i
            self._link[info[12].decode()] = i
        self._link_name = {i: n for n, i in self._link.items()}
        self._arm = [self.joint_index(n) for n in rm.ARM_JOINTS]
        self._fingers = [self.joint_index("left_finger_joint"), self.joint_index("right_finger_joint")]
        self._pad_links = {self.link_index(p.link): p.index for p in rm.MODEL.pads}
        self._tip_links = [self.link_index("left_fingertip"), self.link_index("right_fingertip")]
        self._tool_links = {self.link_index(n) for n in rm.TOOL_LINKS}
        self._grip_links = {self.link_index(n) for n in GRIP_LINKS}
        self._ft_link = self.link_index("ft_sensor")
        self._tip_set = set(self._tip_links)
        self._sensed_joints = self._arm + self._fingers
        # Bound once: BulletClient builds a new partial on every attribute access.
        self._contacts = client.getContactPoints
        self._joint_states = client.getJointStates
        self._set_arm = client.setJointMotorControlArray
        self._set_finger = client.setJointMotorControl2
        self._link_state = client.getLinkState
        self._matrix = client.getMatrixFromQuaternion
        self._ft_noise = np.repeat([config.ft_force_noise_n, config.ft_torque_noise_nm], 3)
        self._arm_sent = False
        self._gripper_sent = False
        self._configure_dynamics()

        self.time = 0.0
        self.skin = SkinModel(config.skin, rng)
        self._grid = TaxelGrid(config.taxels)
        p = config.taxels
        self._taxels = np.zeros((2, p.rows, p.cols))
        self._next_taxel = 0.0
        self._taxel_period = 1.0 / p.update_hz
        # The F/T driver reports the mean of the raw samples of the last control period.
        self._wrench_samples = np.zeros((max(1, round(control_dt / physics_dt)), 6))
        self._wrench_slot = 0
        self._ft_raw = np.zeros(6)
        self._next_ft = 0.0
        self._ft_period = 1.0 / config.ft_update_hz
        self._tip_contacts: list[list[tuple[tuple[float, float, float], float]]] = [[], []]
        self._max_unrequested_force = 0.0

        q = np.array(q0, dtype=float)
        for j, v in zip(self._arm, q, strict=True):
            client.resetJointState(self.id, j, v)
        self._trajectory: Trajectory = _Hold(q)
        self._traj_start = 0.0
        self._guard: Guard | None = None
        self._motion = MotionStatus()
        self._worst_force = 0.0  # the largest unrequested contact force of the last step (N)
        self._protect_above = config.protective_force_n
        self._q_cmd, self._qd_cmd = q.copy(), np.zeros(6)
        self._q_cmd_list = self._q_cmd.tolist()  # the same, as floats for the per-step checks

        self._width_cmd = 2 * rm.MAX_HALF_STROKE
        self._grip_force = config.gripper_force_n
        self._grip_speed = config.gripper_speed_m_s
        for j in self._fingers:
            client.resetJointState(self.id, j, rm.MAX_HALF_STROKE)
        self._width_history: list[float] = []
        self._read_joints()

    # -- lookups ---------------------------------------------------------------------------------
    def joint_index(self, name: str) -> int:
        try:
            return self._joint[name]
        except KeyError:
            raise KeyError(f"robot has no joint {name!r}; joints: {sorted(self._joint)}") from None

    def link_index(self, name: str) -> int:
        try:
            return self._link[name]
        except KeyError:
            raise KeyError(f"robot has no link {name!r}; links: {sorted(self._link)}") from None

    def link_name(self, index: int) -> str:
        """The link's name for a PyBullet link index (contacts name links by index)."""
        return self._link_name[index]

    def _configure_dynamics(self) -> None:
        c, cfg = self._c, self.config
        for link in self._tip_links + [self.link_index(n) for n in ("left_finger", "right_finger")]:
            c.changeDynamics(self.id, link, lateralFriction=1.0, spinningFriction=0.005, frictionAnchor=1)
        if cfg.pad_stiffness > 0:
            damping = 2.0 * np.sqrt(cfg.pad_stiffness * 0.3)
            for link in self._pad_links:
                c.changeDynamics(self.id, link, contactStiffness=cfg.pad_stiffness, contactDamping=damping)
        # The two fingers are one mechanism: a gear constraint keeps them symmetric.
        left, right = self._fingers
        gear = c.createConstraint(
            self.id, left, self.id, right, pb.JOINT_GEAR, [0, 1, 0], [0, 0, 0], [0, 0, 0]
        )
        c.changeConstraint(gear, gearRatio=-1, maxForce=500, erp=0.8)
        for j in self._arm:
            c.changeDynamics(self.id, j, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0)

    # -- sensing -----------------------------------------------------------------------------------
    def sense(self) -> Snapshot:
        """Every sensor at the current instant, each at its own sampling rate.

        Several skills and the guard read the same instant: the snapshot is built once and
        kept until a physics step or a command changes something it holds.
        """
        if self._snapshot is None:
            self._snapshot = self._take_snapshot()
        return self._snapshot

    def _take_snapshot(self) -> Snapshot:
        # The mean as ndarray.mean computes it (the sum, then one division), minus its dispatch;
        # read-only, so that the snapshot holds it without a copy.
        wrench = np.add.reduce(self._wrench_samples, axis=0) / len(self._wrench_samples)
        wrench.setflags(write=False)
        return Snapshot(
            time=self.time,
            q=_frozen_array(self._q_list),
            qd=_frozen_array(self._qd_list),
            pad_pressure=self.skin.pressure,
            taxels=self._taxels,
            wrench=wrench,
            gripper_width=self._width,
            gripper_force=self._force_now,
            grip_detected=self._grip_detected(),
            motion=self._motion,
        )

    # -- commands ----------------------------------------------------------------------------------
    def execute(self, trajectory: Trajectory, guard: Guard | None = None) -> int:
        """Start following a joint trajectory from now; returns the motion id to poll for."""
        q0, _ = trajectory.sample(0.0)
        if np.max(np.abs(np.asarray(q0) - self._q_cmd)) > 0.02:
            raise ValueError("trajectory does not start where the arm is commanded to be")
        self._trajectory, self._traj_start, self._guard = trajectory, self.time, guard
        self._arm_sent = False
        self._protect_above = max(self.config.protective_force_n, self._worst_force + PROTECTIVE_RELEASE_N)
        self._motion = MotionStatus(MotionState.MOVING, motion_id=self._motion.motion_id + 1)
        self._snapshot = None
        return self._motion.motion_id

    def stop(self, reason: str = "stopped") -> None:
        """Bring the arm to rest now (a cancelled behaviour calls this)."""
        if self._motion.state is MotionState.MOVING:
            self._begin_stop(MotionState.GUARD_STOP, reason)

    def set_gripper(self, width: float, force: float | None = None, speed: float | None = None) -> None:
        """Command the finger opening (m); closing stops on an object at the force limit (N)."""
        self._width_cmd = float(np.clip(width, 0.0, 2 * rm.MAX_HALF_STROKE))
        if force is not None:
            lo, hi = rm.GRIP_FORCE_RANGE
            self._grip_force = float(np.clip(force, lo, hi))
        if speed is not None:
            self._grip_speed = float(np.clip(speed, 0.01, 0.16))
        self._width_history.clear()
        self._gripper_sent = False
        self._snapshot = None

    @property
    def commanded_q(self) -> np.ndarray:
        """Where the controller holds the arm (start any new trajectory from here)."""
        return self._q_cmd.copy()

    # -- simulation hooks (the loop calls these; skills do not) ------------------------------------
    def control_update(self) -> None:
        """Once per control period: check the active guard on a fresh reading."""
        self._width_history.append(self._width)
        del self._width_history[:-4]
        self._snapshot = None
        if self._motion.state is MotionState.MOVING and self._guard is not None:
            reason = self._guard(self.sense())
            if reason:
                self._begin_stop(MotionState.GUARD_STOP, reason)

    def pre_step(self) -> None:
        """Apply the motor commands for the coming physics step (only what changed is sent)."""
        t = self.time - self._traj_start
        holding = isinstance(self._trajectory, _Hold)
        if not (holding and self._arm_sent):
            q, qd = self._trajectory.sample(t)
            self._q_cmd, self._qd_cmd = np.asarray(q, float), np.asarray(qd, float)
            self._q_cmd_list = self._q_cmd.tolist()
            self._set_arm(
                self.id,
                self._arm,
                pb.POSITION_CONTROL,
                targetPositions=self._q_cmd_list,
                targetVelocities=self._qd_cmd.tolist(),
                forces=_ARM_FORCES,
                positionGains=_ARM_KP,
                velocityGains=_ARM_KD,
            )
            self._arm_sent = holding
        if self._motion.state is MotionState.MOVING and t >= self._trajectory.duration:
            self._finish(MotionState.DONE)
        elif isinstance(self._trajectory, _StopRamp) and t >= self._trajectory.duration:
            self._trajectory = _Hold(self._q_cmd)
            self._arm_sent = False
        if not self._gripper_sent:
            half = self._width_cmd / 2
            for j in self._fingers:
                # maxVelocity here, never changeDynamics(maxJointVelocity): that one caps the whole arm.
                self._set_finger(
                    self.id,
                    j,
                    pb.POSITION_CONTROL,
                    targetPosition=half,
                    force=self._grip_force,
                    positionGain=0.05,
                    maxVelocity=self._grip_speed / 2,
                )
            self._gripper_sent = True

    def post_step(self) -> None:
        """Read the physics after a step: joints, contact forces, and every sensor's model."""
        self.time += self.dt
        self._read_joints()
        worst, worst_link, tool_contacts = self._read_contacts()
        self._sample_ft(tool_contacts)
        if self.time + 1e-9 >= self._next_taxel:
            self._sample_taxels()
            self._next_taxel += self._taxel_period
        self._worst_force = worst
        if self._motion.state is MotionState.MOVING:
            self._watch_motion(worst, worst_link)
        self._snapshot = None

    def _read_contacts(self) -> tuple[float, int, list]:
        """One pass over the robot's contact points: the pads' forces go to the skin model and the
        fingertips' points are kept for the taxels; returns the largest unrequested normal force,
        its link, and the contacts distal to the F/T sensor."""
        points = self._contacts(bodyA=self.id)
        if not points:  # the usual step: the arm touches nothing
            self.skin.step(self.dt, None)
            self._tip_contacts = [[], []]
            return 0.0, -1, []
        pad_force: list[float] | None = None  # summed in contact order, as an array would
        tips: list[list[tuple[tuple[float, float, float], float]]] = [[], []]
        tool_contacts = []
        worst, worst_link = 0.0, -1
        for cp in points:
            link, fn = cp[3], cp[9]
            pad = self._pad_links.get(link)
            if pad is not None:
                if pad_force is None:
                    pad_force = [0.0] * self.config.skin.n_pads
                pad_force[pad] += fn
            if link in self._tool_links:
                tool_contacts.append(cp)
            if link in self._tip_set:
                tips[self._tip_links.index(link)].append((cp[5], fn))
            if fn > worst and link not in self._grip_links:
                worst, worst_link = fn, link
        self.skin.step(self.dt, None if pad_force is None else np.array(pad_force))
        self._tip_contacts = tips
        return worst, worst_link, tool_contacts

    def _sample_ft(self, tool_contacts: list) -> None:
        """The F/T sensor's raw sample at its rate, into the driver's window of the control period."""
        if self.time + 1e-9 >= self._next_ft:
            raw = self._ft_noise * self._rng.normal(0.0, 1.0, 6)
            if tool_contacts:
                raw += self._contact_wrench(tool_contacts)
            self._ft_raw = raw
            self._next_ft += self._ft_period
        self._wrench_samples[self._wrench_slot] = self._ft_raw
        self._wrench_slot = (self._wrench_slot + 1) % len(self._wrench_samples)

    def _sample_taxels(self) -> None:
        """Both fingertip grids, as one new read-only array (a snapshot holds it without a copy)."""
        if self._tip_contacts[0] or self._tip_contacts[1]:
            taxels = np.empty_like(self._taxels)
            for k in range(2):
                self._read_tip(k, out=taxels[k])
        else:
            taxels = self._grid.read_untouched(self._rng, count=2)
        taxels.setflags(write=False)
        self._taxels = taxels

    def _watch_motion(self, worst: float, worst_link: int) -> None:
        """During a motion: the largest tracking error, and the protective stop."""
        error = self._tracking_error()
        m = self._motion
        if error > m.tracking_error:
            self._motion = MotionStatus(m.state, m.reason, m.motion_id, error, m.stop_time)
        # A motion that leaves a contact is let go: it is stopped only if the force grows
        # again; the limit ratchets down to the protective force as the contact eases.
        self._protect_above = max(
            self.config.protective_force_n, min(self._protect_above, worst + PROTECTIVE_RELEASE_N)
        )
        if worst > self._protect_above:
            self._begin_stop(
                MotionState.PROTECTIVE_STOP,
                f"unrequested contact force {worst:.0f} N on {self._link_name[worst_link]}",
            )

    # -- internals ---------------------------------------------------------------------------------
    def _contact_wrench(self, contacts: list) -> np.ndarray:
        """External contact wrench on everything distal to the F/T sensor, in the sensor frame.

        This is what the sensor reads after the usual tool-weight compensation (the gripper's own
        weight and, at these speeds, its inertia are what compensation removes).
        """
        state = self._link_state(self.id, self._ft_link)
        origin = np.asarray(state[4])
        rot = np.asarray(self._matrix(state[5])).reshape(3, 3)
        rows = np.array([(cp[9], *cp[7], cp[10], *cp[11], cp[12], *cp[13], *cp[5]) for cp in contacts])
        # Force on the robot: the normal on B points towards A (the robot); plus both frictions.
        # Rows (magnitude, direction) three times over: one product for the three terms.
        terms = rows[:, :12].reshape(-1, 3, 4)
        terms = terms[:, :, :1] * terms[:, :, 1:]
        f = terms[:, 0] + terms[:, 1] + terms[:, 2]
        force = f.sum(axis=0)
        torque = _cross(rows[:, 12:15] - origin, f).sum(axis=0)
        return np.concatenate([rot.T @ force, rot.T @ torque])

    def _read_joints(self) -> None:
        """Joint encoders and the gripper's width and force, as plain floats.

        Numpy reductions on six values cost more than reading them: the checks run on floats,
        and arrays are built only when a snapshot is taken.
        """
        states = self._joint_states(self.id, self._sensed_joints)
        positions, velocities, _, torques = zip(*states, strict=True)
        q, qd = positions[:6], velocities[:6]
        if not all(map(math.isfinite, q)) or _max_abs(qd) > 50:
            raise PhysicsError(f"arm state is not finite or absurd at t={self.time:.3f} s")
        self._q_list, self._qd_list = q, qd
        self._width = float(positions[6] + positions[7])
        self._force_now = float(abs(torques[6]))

    def _read_tip(self, k: int, out: np.ndarray | None = None) -> np.ndarray:
        contacts = self._tip_contacts[k]
        if not contacts:
            return self._grid.read(_NO_POINTS, _NO_POINTS, _NO_POINTS, self._rng, out)
        state = self._link_state(self.id, self._tip_links[k])
        rot = np.array(self._matrix(state[5])).reshape(3, 3)
        local = (np.array([c[0] for c in contacts]) - np.array(state[4])) @ rot
        fn = np.array([c[1] for c in contacts])
        # Pad frame: z runs along the finger towards its tip, x across; row 0 nearest the body.
        return self._grid.read(local[:, 2], local[:, 0], fn, self._rng, out)

    def _grip_detected(self) -> bool:
        h = self._width_history
        if len(h) < 4:
            return False
        still = max(h) - min(h) < 0.0005
        closing_short = self._width > self._width_cmd + 0.003
        return still and closing_short and self._width_cmd < 2 * rm.MAX_HALF_STROKE - 0.001

    def _begin_stop(self, state: MotionState, reason: str) -> None:
        self._trajectory = _StopRamp(self._q_cmd, self._qd_cmd, self.config.stop_time_s)
        self._traj_start = self.time
        self._arm_sent = False
        self._guard = None
        self._motion = MotionStatus(
            state, reason, self._motion.motion_id, self._motion.tracking_error, stop_time=self.time
        )
        self._snapshot = None

    def _finish(self, state: MotionState) -> None:
        self._trajectory = _Hold(self._q_cmd)
        self._arm_sent = False
        self._guard = None
        self._motion = MotionStatus(state, "", self._motion.motion_id, self._motion.tracking_error, self.time)
        self._snapshot = None

    def tracking_error(self) -> float:
        return self._tracking_error()

    def _tracking_error(self) -> float:
        """The largest joint tracking error now (rad); `np.max(np.abs(q - q_cmd))` on plain floats."""
        return _max_abs(tuple(map(operator.sub, self._q_list, self._q_cmd_list)))


def _max_abs(values: Sequence[float]) -> float:
    """`float(np.max(np.abs(values)))` for a few floats, without numpy's per-call cost.

    A NaN anywhere makes the result NaN, as numpy's maximum does: Python's `max` skips a NaN
    that is not first. The sum is NaN whenever a value is (and for inf - inf, which the exact
    test then clears), so the exact test runs only then.
    """
    largest = max(map(abs, values))
    if math.isnan(sum(values)) and any(map(math.isnan, values)):
        return math.nan
    return largest


_NEXT, _AFTER = np.array([1, 2, 0]), np.array([2, 0, 1])  # (y, z, x) and (z, x, y) columns


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """`np.cross` of two (n, 3) arrays: the same products and differences, without its axis
    handling (which cost more than the products for a handful of contacts), all three
    components at once: (a_y b_z - a_z b_y, a_z b_x - a_x b_z, a_x b_y - a_y b_x)."""
    return a.take(_NEXT, axis=1) * b.take(_AFTER, axis=1) - a.take(_AFTER, axis=1) * b.take(_NEXT, axis=1)


def _frozen_array(values: Sequence[float]) -> np.ndarray:
    """A new read-only array: a snapshot can hold it without copying."""
    a = np.array(values)
    a.setflags(write=False)
    return a

"""UR10e kinematics in closed form: forward, inverse (all eight branches) and Jacobian.

Everything is computed from the DH data in `robots.model`, so the kinematics and the
generated URDF cannot disagree. Frame convention (standard DH, as in the model):
DH frame ``i`` is the product of the first ``i`` DH transforms; URDF link
``ARM_LINKS[i]`` is DH frame ``i`` rotated by ``q[i]`` about its z axis, the link
``flange`` is DH frame 6 and the link ``tcp`` is DH frame 6 moved by ``TOOL_OFFSET``
along its z axis.

The inverse kinematics is the analytic solution of the UR family (Hawkins, "Analytic
inverse kinematics for the Universal Robots UR-5/UR-10 arms", 2013), written with
scalar `math` calls: planners and straight-line Cartesian moves call it thousands of
times, and numpy's per-call overhead on 4x4 matrices would dominate.

Every function takes an optional ``base``: the world pose of the robot's base (4x4),
for episodes where the arm stands on a table; ``None`` means the world origin.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from robots.model import DH_A, DH_ALPHA, DH_D, LOWER_LIMIT, MAX_VELOCITY, TOOL_OFFSET, UPPER_LIMIT

# The closed form below relies on the UR structure: three parallel joints (2, 3, 4)
# and a wrist whose consecutive axes are perpendicular. Fail at import, not silently
# with wrong answers, if someone edits the model into another arm.
_UR_ALPHA = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)
if not (
    DH_A[0] == DH_A[3] == DH_A[4] == DH_A[5] == 0.0 and DH_D[1] == DH_D[2] == 0.0 and _UR_ALPHA == DH_ALPHA
):
    raise ImportError("robots.kinematics: the closed-form IK needs a UR-type DH table")

_D1, _D4, _D5, _D6 = DH_D[0], DH_D[3], DH_D[4], DH_D[5]
_A2, _A3 = DH_A[1], DH_A[2]
_A_SQ_SUM = _A2 * _A2 + _A3 * _A3
_TWO_A2_A3 = 2.0 * _A2 * _A3
_TWO_PI = 2.0 * math.pi
_HALF_PI = 0.5 * math.pi
_LOWER = LOWER_LIMIT
_UPPER = UPPER_LIMIT
# Squared inverse speeds: the branch distance is a squared joint time (see ik()).
_INV_V2 = tuple(1.0 / (v * v) for v in MAX_VELOCITY)

# A DH transform Rz(q) Tz(d) Tx(a) Rx(alpha) has constant rows 2 and 3; rows 0 and 1
# are cos(q) * _COS_ROWS + sin(q) * _SIN_ROWS.
_CONSTANT_ROWS = np.zeros((6, 4, 4))
_COS_ROWS = np.zeros((6, 2, 4))
_SIN_ROWS = np.zeros((6, 2, 4))
for _i, (_d, _a, _alpha) in enumerate(zip(DH_D, DH_A, DH_ALPHA, strict=True)):
    _ca, _sa = math.cos(_alpha), math.sin(_alpha)
    _CONSTANT_ROWS[_i, 2:] = ((0.0, _sa, _ca, _d), (0.0, 0.0, 0.0, 1.0))
    _COS_ROWS[_i] = ((1.0, 0.0, 0.0, _a), (0.0, _ca, -_sa, 0.0))
    _SIN_ROWS[_i] = ((0.0, -_ca, _sa, 0.0), (1.0, 0.0, 0.0, _a))

# A cosine this far beyond +-1 is rounding of a pose on the workspace boundary
# (stretched arm, wrist centre on the shoulder cylinder), not an unreachable pose.
# It has to cover the rounding amplified near the wrist singularity (q6 from two tiny
# numbers, and the elbow point hangs on q6); clamping it moves the tool < 5e-8 m.
_ACOS_SLACK = 1e-7
# Below this |sin(q5)| the wrist is singular: joint 6 turns about the same axis as
# joints 2-4, so q6 is fixed (to q_ref's) and the planar chain 2-4 absorbs it; q5 = 0
# then turns the flange by at most this (rad).
_WRIST_SINGULAR = 1e-7
# Above it, q6 is read from two numbers of the size of sin(q5), so the rounding of q1
# (up to this, rad, beside the shoulder cylinder) reaches q6 divided by sin(q5) and
# moves the point the elbow must reach by d5 times that. The pose stays exact (joint 6
# barely moves the flange there), but a stretched elbow's cosine lands that much past 1:
# q = (0, 4.609, 0, 0, 6e-8, 0) put it 1.3e-7 past, and its branch was lost (with the
# threshold at 1e-9). Clamping it moves the tool < 2e-7 m.
_Q1_ROUNDING = 1e-13
_STRETCHED_GAIN = (abs(_A2) + abs(_A3)) / abs(_A2 * _A3)  # d cos(q3) / d reach, stretched (1/m)
_ELBOW_SLACK_SIN5 = _Q1_ROUNDING * _D5 * _STRETCHED_GAIN  # the elbow's extra slack, times |sin(q5)|
# A joint angle this far (rad) past its limit is rounding, and is put on the limit.
_LIMIT_SLACK = 1e-9


def _joint_transforms(q: ArrayLike) -> np.ndarray:
    """The six DH transforms at ``q``, stacked (6, 4, 4), built without a Python loop."""
    angles = np.asarray(q, dtype=float).reshape(6, 1, 1)
    transforms = _CONSTANT_ROWS.copy()
    transforms[:, :2] = np.cos(angles) * _COS_ROWS + np.sin(angles) * _SIN_ROWS
    return transforms


def dh_frames(q: ArrayLike, base: np.ndarray | None = None) -> np.ndarray:
    """All DH frames of the arm, for anything that hangs geometry on the links.

    Args:
        q: The six joint angles (rad).
        base: World pose of the robot base (4x4); ``None`` is the world origin.

    Returns:
        Array (7, 4, 4): DH frames 0 (the base) to 6 (the flange) in the world.
    """
    transforms = _joint_transforms(q)
    frames = np.empty((7, 4, 4))
    frames[0] = np.eye(4) if base is None else base
    for i in range(6):
        np.matmul(frames[i], transforms[i], out=frames[i + 1])
    return frames


def fk(q: ArrayLike, tool_offset: float = 0.0, base: np.ndarray | None = None) -> np.ndarray:
    """Pose of the flange, or of a tool point on the flange's z axis.

    Args:
        q: The six joint angles (rad).
        tool_offset: Distance (m) from the flange along its z axis; 0 is the flange.
        base: World pose of the robot base (4x4); ``None`` is the world origin.

    Returns:
        The 4x4 world pose of the flange moved by ``tool_offset`` along its z.
    """
    transforms = _joint_transforms(q)
    pose = transforms[0] if base is None else np.asarray(base, dtype=float) @ transforms[0]
    for i in range(1, 6):
        pose = pose @ transforms[i]
    if tool_offset:
        pose[:3, 3] += tool_offset * pose[:3, 2]
    return pose


def tool_pose(q: ArrayLike, base: np.ndarray | None = None) -> np.ndarray:
    """Pose of the TCP (between the fingertip pads): what grasps are planned in."""
    return fk(q, TOOL_OFFSET, base)


def wrist_turn(q5: float, turn: float) -> float:
    """Wrist 3's goal for a turn of the tool about its axis, within the joint's stops.

    Wrist 3 turns 360 deg each way: where the short way passes a stop, the turn goes round
    the other way (seed 19 left it past -2 pi, and every straight line from there was a
    branch jump).
    """
    goal = q5 + turn
    if not LOWER_LIMIT[5] <= goal <= UPPER_LIMIT[5]:
        goal -= math.copysign(2 * math.pi, goal)
    return goal


def tool_y_yaw(q: ArrayLike, base: np.ndarray | None = None) -> float:
    """The heading of the tool's y axis (the fingers' closing direction) at q (rad)."""
    y = tool_pose(q, base)[:3, 1]
    return math.atan2(y[1], y[0])


def wrist_turned(
    q: ArrayLike, yaw: float, from_yaw: float, base: np.ndarray | None = None
) -> np.ndarray | None:
    """The joints with only wrist 3 turned so that a tool pointing down closes along `yaw`
    instead of `from_yaw` (where it closes now, as sensed).

    Pointing down, wrist 3 turns the tool about the vertical through the TCP; the sign of
    that turn against the world's depends on the IK branch: the one that lands is taken.
    None if neither sign lands (the tool does not point down).
    """
    q = np.asarray(q, dtype=float)
    turn = math.remainder(yaw - from_yaw, 2 * math.pi)
    for sign in (1.0, -1.0):
        goal = q.copy()
        goal[5] = wrist_turn(q[5], sign * turn)
        if abs(math.remainder(tool_y_yaw(goal, base) - yaw, 2 * math.pi)) < 1e-3:
            return goal
    return None


def _wrap(theta: float, ref: float, joint: int) -> float | None:
    """The 2*pi-equivalent of ``theta`` nearest ``ref`` inside the joint's limits.

    A value past a limit by rounding only (a pose reached at q = +-2*pi) is put on the
    limit rather than a whole turn away from ``ref``.
    """
    lower, upper = _LOWER[joint], _UPPER[joint]
    theta += _TWO_PI * round((ref - theta) / _TWO_PI)
    if theta > upper:
        theta = upper if theta < upper + _LIMIT_SLACK else theta - _TWO_PI
    elif theta < lower:
        theta = lower if theta > lower - _LIMIT_SLACK else theta + _TWO_PI
    if theta < lower or theta > upper:
        return None
    return theta


def _branches(angle: float) -> tuple[float, ...]:
    """``(+angle, -angle)`` of an acos, or one value where the two coincide at 0.

    Near 0 both signs are kept: they are distinct solutions, and q_ref's sort picks
    the right one. At pi they coincide only modulo 2*pi: the elbow's limits are +-pi,
    so +pi and -pi are configurations a whole turn apart and both are kept too.
    """
    return (angle,) if angle == 0.0 else (angle, -angle)


def _clamped_acos(c: float, slack: float = _ACOS_SLACK) -> float | None:
    """acos of a cosine that rounding may push just past +-1; None when truly beyond."""
    if c > 1.0:
        return 0.0 if c < 1.0 + slack else None
    if c < -1.0:
        return math.pi if c > -1.0 - slack else None
    return math.acos(c)


def ik(
    pose: np.ndarray,
    q_ref: ArrayLike | None = None,
    tool_offset: float = TOOL_OFFSET,
    base: np.ndarray | None = None,
) -> np.ndarray:
    """Every joint configuration that puts the tool at ``pose``, nearest ``q_ref`` first.

    The UR10e has up to eight branches (shoulder left/right, wrist up/down, elbow
    up/down); all are returned so a planner can choose, e.g. to avoid the table.
    Each joint is moved by multiples of 2*pi to the value nearest ``q_ref`` within
    its limits, so a small Cartesian step gives a small joint step.

    Branches are sorted by the weighted squared distance
    ``sum(((q - q_ref) / MAX_VELOCITY) ** 2)``: a squared joint-time, which prefers
    moving the fast wrists over the slow shoulder.

    At the wrist singularity (q5 = 0 or pi, the flange axis parallel to joints 2-4)
    q6 is set to ``q_ref[5]`` (0 without ``q_ref``) and joints 2-4 take up the rest.

    Args:
        pose: World 4x4 pose of the tool frame.
        q_ref: Configuration to stay near (rad); ``None`` picks angles in [-pi, pi].
        tool_offset: The tool frame's distance (m) from the flange along its z axis;
            the default is the TCP, 0 solves for the flange.
        base: World pose of the robot base (4x4); ``None`` is the world origin.

    Returns:
        Array (k, 6), k in 0..8; empty (0, 6) when the pose is out of reach.
    """
    m = np.asarray(pose, dtype=float)
    if base is not None:
        b = np.asarray(base, dtype=float)
        rot_t = b[:3, :3].T
        m = np.vstack((np.hstack((rot_t @ m[:3, :3], rot_t @ (m[:3, 3:] - b[:3, 3:]))), m[3:]))
    (r11, r12, r13, px), (r21, r22, r23, py), (r31, r32, r33, pz) = m[:3].tolist()
    ref = (0.0,) * 6 if q_ref is None else [float(v) for v in np.asarray(q_ref, dtype=float).reshape(6)]
    if tool_offset:
        px -= tool_offset * r13
        py -= tool_offset * r23
        pz -= tool_offset * r33
    # Wrist centre (origin of DH frame 5): the flange point pulled back along z6.
    wx, wy, wz = px - _D6 * r13, py - _D6 * r23, pz - _D6 * r33
    radius = math.hypot(wx, wy)
    if radius == 0.0:
        return np.empty((0, 6))
    # q1: the wrist centre lies d4 off the plane of the arm (z1 . p05 = d4).
    shoulder = _clamped_acos(_D4 / radius)
    if shoulder is None:
        return np.empty((0, 6))
    phi = math.atan2(wy, wx) + _HALF_PI
    solutions: list[tuple[float, list[float]]] = []
    for s_branch in _branches(shoulder):
        t1 = phi + s_branch
        s1, c1 = math.sin(t1), math.cos(t1)
        # q5 and q6 from the flange axes seen along the joint-2 axis z1:
        # z6.z1 = c5, x6.z1 = c6 s5, y6.z1 = -s6 s5. atan2 keeps q5 exact near the
        # wrist singularity, where acos(c5) would turn rounding into 1e-8 rad.
        x6_z1 = r11 * s1 - r21 * c1
        y6_z1 = r12 * s1 - r22 * c1
        z6_z1 = r13 * s1 - r23 * c1
        sin5 = math.hypot(x6_z1, y6_z1)
        singular = sin5 < _WRIST_SINGULAR
        wrist = math.atan2(0.0 if singular else sin5, z6_z1)
        for t5 in (wrist,) if singular else (wrist, -wrist):
            s5, c5 = math.sin(t5), math.cos(t5)
            if singular:
                s5, t6 = 0.0, ref[5]
            else:
                t6 = math.atan2(-y6_z1, x6_z1) if t5 > 0.0 else math.atan2(y6_z1, -x6_z1)
            s6, c6 = math.sin(t6), math.cos(t6)
            # x4 = c5 c6 x6 - c5 s6 y6 - s5 z6 and z4 = -s6 x6 - c6 y6, in the base frame.
            e, f = c5 * c6, c5 * s6
            x4x = e * r11 - f * r12 - s5 * r13
            x4y = e * r21 - f * r22 - s5 * r23
            x4z = e * r31 - f * r32 - s5 * r33
            ox = wx + _D5 * (s6 * r11 + c6 * r12)
            oy = wy + _D5 * (s6 * r21 + c6 * r22)
            oz = wz + _D5 * (s6 * r31 + c6 * r32)
            # Joints 2, 3, 4 form a planar 3R arm in frame 1: (u, v) is frame 4's origin there.
            t234 = math.atan2(x4z, x4x * c1 + x4y * s1)
            u = ox * c1 + oy * s1
            v = oz - _D1
            slack = _ACOS_SLACK if singular else _ACOS_SLACK + _ELBOW_SLACK_SIN5 / abs(s5)
            elbow = _clamped_acos((u * u + v * v - _A_SQ_SUM) / _TWO_A2_A3, slack)
            if elbow is None:
                continue
            reach = math.atan2(v, u)
            for t3 in _branches(elbow):
                s3, c3 = math.sin(t3), math.cos(t3)
                t2 = reach - math.atan2(_A3 * s3, _A2 + _A3 * c3)
                q = [
                    _wrap(t1, ref[0], 0),
                    _wrap(t2, ref[1], 1),
                    _wrap(t3, ref[2], 2),
                    _wrap(t234 - t2 - t3, ref[3], 3),
                    _wrap(t5, ref[4], 4),
                    _wrap(t6, ref[5], 5),
                ]
                if None in q:
                    continue
                cost = 0.0
                for j in range(6):
                    d = q[j] - ref[j]
                    cost += d * d * _INV_V2[j]
                solutions.append((cost, q))
    if not solutions:
        return np.empty((0, 6))
    solutions.sort(key=lambda s: s[0])
    return np.array([q for _, q in solutions])


def ik_closest(
    pose: np.ndarray,
    q_ref: ArrayLike,
    tool_offset: float = TOOL_OFFSET,
    max_jump: float | None = None,
    base: np.ndarray | None = None,
) -> np.ndarray | None:
    """The IK branch nearest ``q_ref``, or None; what a Cartesian step follows.

    Args:
        pose: World 4x4 pose of the tool frame.
        q_ref: The current configuration (rad).
        tool_offset: The tool frame's distance (m) from the flange along its z axis.
        max_jump: Largest change (rad) any joint may make; a bigger one means the
            nearest solution lies on another branch (or across a singularity), and a
            straight-line move must stop rather than swing the arm. ``None``: no limit.
        base: World pose of the robot base (4x4); ``None`` is the world origin.

    Returns:
        The six joint angles, or None if the pose is out of reach or too far a jump.
    """
    solutions = ik(pose, q_ref, tool_offset, base)
    if len(solutions) == 0:
        return None
    best = solutions[0]
    if max_jump is not None and float(np.max(np.abs(best - np.asarray(q_ref, dtype=float)))) > max_jump:
        return None
    return best


def jacobian(q: ArrayLike, tool_offset: float = 0.0, base: np.ndarray | None = None) -> np.ndarray:
    """Geometric Jacobian of a tool point, for velocity control and force mapping.

    Args:
        q: The six joint angles (rad).
        tool_offset: Distance (m) of the tool point from the flange along its z axis.
        base: World pose of the robot base (4x4); ``None`` is the world origin.

    Returns:
        Array (6, 6): rows 0-2 map joint rates to the tool point's linear velocity,
        rows 3-5 to the angular velocity, both in the world frame.
    """
    frames = dh_frames(q, base)
    tip = frames[6, :3, 3] + tool_offset * frames[6, :3, 2]
    z = frames[:6, :3, 2].T  # joint axes, one column per joint
    r = tip[:, None] - frames[:6, :3, 3].T  # from each joint to the tool point
    jac = np.empty((6, 6))
    # z x r written out: np.cross costs more than the rest of the function.
    jac[0] = z[1] * r[2] - z[2] * r[1]
    jac[1] = z[2] * r[0] - z[0] * r[2]
    jac[2] = z[0] * r[1] - z[1] * r[0]
    jac[3:] = z
    return jac

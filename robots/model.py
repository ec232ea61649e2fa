"""The UR10e + HEX F/T + RG6 model as data: one source of truth.

Everything that needs the robot's shape reads it from here: the URDF generator
(`robots.urdf`), the planner's python-fcl collision model and the kinematics.
Frames follow the standard Denavit-Hartenberg convention of the UR datasheet:
link ``i`` moves with joint ``i`` and its frame is DH frame ``i-1`` rotated by
``theta_i``; the next joint sits at ``(a_i, 0, d_i)`` rotated by ``alpha_i``
about x.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

# UR10e datasheet, standard DH (m, rad).
DH_D = (0.1807, 0.0, 0.0, 0.17415, 0.11985, 0.11655)
DH_A = (0.0, -0.6127, -0.57155, 0.0, 0.0, 0.0)
DH_ALPHA = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)

ARM_JOINTS = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
ARM_LINKS = (
    "shoulder_link",
    "upper_arm_link",
    "forearm_link",
    "wrist_1_link",
    "wrist_2_link",
    "wrist_3_link",
)
# Datasheet speeds: base and shoulder 120 deg/s, elbow and wrists 180 deg/s.
MAX_VELOCITY = tuple(math.radians(v) for v in (120, 120, 180, 180, 180, 180))
# Joint sizes 4, 4, 3, 2, 2, 2 (UR10e rated torques, N m).
MAX_TORQUE = (330.0, 330.0, 150.0, 56.0, 56.0, 56.0)
# +-360 deg everywhere except the elbow, which the arm's own shell limits to +-180.
LOWER_LIMIT = (-2 * math.pi, -2 * math.pi, -math.pi, -2 * math.pi, -2 * math.pi, -2 * math.pi)
UPPER_LIMIT = (2 * math.pi, 2 * math.pi, math.pi, 2 * math.pi, 2 * math.pi, 2 * math.pi)
# Chosen limits for smooth motion (not on the datasheet).
MAX_ACCELERATION = (3.0, 3.0, 4.0, 6.0, 6.0, 6.0)
MAX_JERK = (30.0, 30.0, 40.0, 60.0, 60.0, 60.0)
# Link masses of the UR10e (kg), as in Universal Robots' published description.
LINK_MASS = (7.369, 13.051, 3.989, 2.1, 1.98, 0.615)
BASE_MASS = 4.0

# Tool stack on the flange (along the flange's z axis), metres.
FT_THICKNESS = 0.04  # OnRobot HEX-style F/T sensor
FT_MASS = 0.35
GRIPPER_BODY_LENGTH = 0.14
GRIPPER_BODY_SIZE = (0.075, 0.12, GRIPPER_BODY_LENGTH)  # x, y (closing axis), z
GRIPPER_MASS = 1.0
FINGER_LENGTH = 0.09
FINGER_SIZE = (0.03, 0.012, FINGER_LENGTH)
FINGER_MASS = 0.08
FINGERTIP_PAD_SIZE = (0.024, 0.004, 0.052)  # across (6 cols), thickness, along (13 rows)
FINGER_THICKNESS = FINGER_SIZE[1] + FINGERTIP_PAD_SIZE[1]  # a pad's face to its finger's outer face
MAX_HALF_STROKE = 0.08  # RG6 stroke 0-160 mm
GRIP_FORCE_RANGE = (25.0, 120.0)
TOOL_OFFSET = FT_THICKNESS + GRIPPER_BODY_LENGTH + FINGER_LENGTH - FINGERTIP_PAD_SIZE[2] / 2
"""Flange to TCP (between the fingertip pad centres), along the flange z axis."""

TOOL_LINKS = ("gripper_body", "left_finger", "right_finger", "left_fingertip", "right_fingertip", "pad_10")
"""Everything beyond the wrist F/T sensor: what it weighs and feels."""

HOME = (math.pi, -1.9, 1.9, -1.571, -1.571, 0.0)
"""Tool pointing down above the near table edge, elbow up."""


@dataclass(frozen=True)
class Shape:
    """A collision primitive placed in its link's frame.

    kind: "cylinder" or "box"; size: (radius, length) or (x, y, z) full sides.
    """

    kind: str
    size: tuple[float, ...]
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


def segment(p0: tuple[float, float, float], p1: tuple[float, float, float], radius: float) -> Shape:
    """A cylinder from p0 to p1 (its axis is the z axis of the shape frame)."""
    a, b = np.asarray(p0, float), np.asarray(p1, float)
    d = b - a
    length = float(np.linalg.norm(d))
    u = d / length
    pitch = math.atan2(math.hypot(u[0], u[1]), u[2])
    yaw = math.atan2(u[1], u[0])
    mid = tuple(float(v) for v in (a + b) / 2)
    return Shape("cylinder", (radius, length), mid, (0.0, pitch, yaw))


@dataclass(frozen=True)
class Link:
    """A rigid link: its shapes, mass and how it hangs on its parent."""

    name: str
    parent: str | None
    joint: str | None
    joint_type: str = "fixed"  # revolute, prismatic or fixed
    origin_xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    origin_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    limits: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)  # lower, upper, effort, velocity
    mass: float = 0.0
    shapes: tuple[Shape, ...] = ()


@dataclass(frozen=True)
class Pad:
    """An AIRSKIN pad: a soft shell on a link, one taxel."""

    index: int
    parent: str
    shape: Shape

    @property
    def link(self) -> str:
        return f"pad_{self.index}"


UPPER_ARM_Z = 0.176  # the upper arm tube's offset along the shoulder axis
FOREARM_Z = 0.045
UPPER_ARM_R, FOREARM_R, WRIST_R = 0.06, 0.045, 0.045
PAD_THICKNESS = 0.015
GRIPPER_BOTTOM_PAD = 0.0075  # pad 10's layer below the gripper body (m)


def _tube_pads(first: int, parent: str, x0: float, x1: float, z: float, radius: float) -> list[Pad]:
    """Four pads in a row wrapping a link from x0 to x1 (along the link's x axis) at offset z."""
    step = (x1 - x0) / 4
    gap = 0.004 * math.copysign(1, step)
    return [
        Pad(first + k, parent, segment((x0 + k * step, 0, z), (x0 + (k + 1) * step - gap, 0, z), radius))
        for k in range(4)
    ]


def _arm_links() -> list[Link]:
    a2, a3 = DH_A[1], DH_A[2]
    d1, d4, d5, d6 = DH_D[0], DH_D[3], DH_D[4], DH_D[5]
    # Housings at the joints sit inside the pad shells, so whatever the arm meets, a pad meets first.
    hu, hf = 0.055, 0.044  # half-heights of the housings inside the upper-arm and forearm pads
    geometry = (
        # shoulder: the column over the base and the shoulder housing (axis -y here)
        (segment((0, 0, 0.03), (0, 0, d1), 0.075), segment((0, 0.06, d1), (0, -0.235, d1), 0.075)),
        # upper arm: housings at both joints and the tube between them
        (
            segment((0, 0, UPPER_ARM_Z - hu), (0, 0, UPPER_ARM_Z + hu), 0.05),
            segment((-0.05, 0, UPPER_ARM_Z), (a2 + 0.05, 0, UPPER_ARM_Z), UPPER_ARM_R),
            segment((a2, 0, UPPER_ARM_Z - hu), (a2, 0, UPPER_ARM_Z + hu), 0.05),
        ),
        # forearm: the elbow housing and the tube to the wrist
        (
            segment((0, 0, FOREARM_Z - hf), (0, 0, FOREARM_Z + hf), 0.04),
            segment((-0.04, 0, FOREARM_Z), (a3 + 0.04, 0, FOREARM_Z), FOREARM_R),
        ),
        # wrist 1: housing around joint 4 up to joint 5's axis, and joint 5's housing (along -y)
        (segment((0, 0, 0.0), (0, 0, d4), WRIST_R), segment((0, 0.04, d4), (0, -0.04, d4), 0.04)),
        # wrist 2: housing along joint 5 up to joint 6's axis, and joint 6's housing (along +y)
        (segment((0, 0, 0.0), (0, 0, d5), WRIST_R), segment((0, -0.04, d5), (0, 0.04, d5), 0.04)),
        # wrist 3: the flange body
        (segment((0, 0, 0.05), (0, 0, d6), WRIST_R),),
    )
    links = [Link("base_link", None, None, mass=BASE_MASS, shapes=(segment((0, 0, 0), (0, 0, 0.03), 0.095),))]
    parent = "base_link"
    origin: tuple[tuple[float, float, float], tuple[float, float, float]] = ((0, 0, 0), (0, 0, 0))
    for i, (joint, name) in enumerate(zip(ARM_JOINTS, ARM_LINKS, strict=True)):
        links.append(
            Link(
                name,
                parent,
                joint,
                "revolute",
                origin[0],
                origin[1],
                limits=(LOWER_LIMIT[i], UPPER_LIMIT[i], MAX_TORQUE[i], MAX_VELOCITY[i]),
                mass=LINK_MASS[i],
                shapes=geometry[i],
            )
        )
        parent = name
        origin = ((DH_A[i], 0.0, DH_D[i]), (DH_ALPHA[i], 0.0, 0.0))
    links.append(Link("flange", parent, "flange_joint", origin_xyz=origin[0], origin_rpy=origin[1]))
    return links


def _tool_links() -> list[Link]:
    bx, by, bz = GRIPPER_BODY_SIZE
    fx, fy, fz = FINGER_SIZE
    px, py, pz = FINGERTIP_PAD_SIZE
    links = [
        Link(
            "ft_sensor",
            "flange",
            "ft_joint",
            mass=FT_MASS,
            shapes=(Shape("cylinder", (0.045, FT_THICKNESS), (0, 0, FT_THICKNESS / 2)),),
        ),
        Link(
            "gripper_body",
            "ft_sensor",
            "gripper_mount_joint",
            origin_xyz=(0, 0, FT_THICKNESS),
            mass=GRIPPER_MASS,
            shapes=(Shape("box", (bx, by, bz), (0, 0, bz / 2)),),
        ),
    ]
    for side, sign in (("left", 1.0), ("right", -1.0)):
        # A finger's q is the half-opening: its inner face (the taxel pad) sits at y = sign * q.
        links.append(
            Link(
                f"{side}_finger",
                "gripper_body",
                f"{side}_finger_joint",
                "prismatic",
                origin_xyz=(0, 0, bz),
                axis=(0, sign, 0),
                limits=(0.0, MAX_HALF_STROKE, GRIP_FORCE_RANGE[1], 0.2),
                mass=FINGER_MASS,
                shapes=(Shape("box", (fx, fy, fz), (0, sign * (py + fy / 2), fz / 2)),),
            )
        )
        links.append(
            Link(
                f"{side}_fingertip",
                f"{side}_finger",
                f"{side}_fingertip_joint",
                origin_xyz=(0, sign * py / 2, fz - pz / 2),
                mass=0.01,
                shapes=(Shape("box", (px, py, pz)),),
            )
        )
    links.append(Link("tcp", "gripper_body", "tcp_joint", origin_xyz=(0, 0, TOOL_OFFSET - FT_THICKNESS)))
    return links


def _pads() -> list[Pad]:
    a2, a3, d4, d5 = DH_A[1], DH_A[2], DH_D[3], DH_D[4]
    t = PAD_THICKNESS
    pads = _tube_pads(0, "upper_arm_link", 0.05, a2 - 0.05, UPPER_ARM_Z, UPPER_ARM_R + t)
    pads += _tube_pads(4, "forearm_link", 0.045, a3 + 0.02, FOREARM_Z, FOREARM_R + t)
    pads.append(Pad(8, "wrist_1_link", segment((0, 0, -0.005), (0, 0, d4 + 0.045), WRIST_R + t)))
    pads.append(Pad(9, "wrist_2_link", segment((0, 0, -0.005), (0, 0, d5 + 0.045), WRIST_R + t)))
    # Pad 10 wraps the gripper body's sides and its bottom, between the fingers: a top met
    # from above is felt softly there instead of by a rigid body against the motors.
    bx, by, bz = GRIPPER_BODY_SIZE
    top, bottom = 0.05 * bz, bz + GRIPPER_BOTTOM_PAD
    shell = Shape("box", (bx + 2 * t, by + 2 * t, bottom - top), (0, 0, (top + bottom) / 2))
    pads.append(Pad(10, "gripper_body", shell))
    return pads


@dataclass(frozen=True)
class RobotModel:
    """The whole robot as data."""

    links: tuple[Link, ...] = field(default_factory=lambda: tuple(_arm_links() + _tool_links()))
    pads: tuple[Pad, ...] = field(default_factory=lambda: tuple(_pads()))

    def link(self, name: str) -> Link:
        for link in self.links:
            if link.name == name:
                return link
        raise KeyError(f"no link named {name!r}; links: {[k.name for k in self.links]}")


MODEL = RobotModel()

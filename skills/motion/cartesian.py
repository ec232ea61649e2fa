"""Straight-line tool moves: approach, lift, retreat and probing.

The tool pose is interpolated along the line (position linearly, orientation by slerp,
or held), each step is solved by the closed-form IK nearest the previous step with a
bound on the joint jump (so the arm never swaps branches or swings through a
singularity mid-line), and the joint path is collision-checked densely. A failure
says what and where: ``"IK branch jump at 43 % of the line"``, ``"unreachable at
80 % of the line"``, ``"collision at 55 % of the line: left_fingertip - cup"``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from robots.kinematics import fk, ik, ik_closest
from robots.model import TOOL_OFFSET
from skills.motion.collision import MAX_GRIPPER_WIDTH, CollisionModel
from skills.motion.planner import DENSE_STEP_M, densify

STEP_RAD = 0.05  # orientation step when the line turns the tool


@dataclass(frozen=True)
class CartesianResult:
    """The outcome of a straight-line request.

    Attributes:
        ok: the whole line is reachable without branch jumps and collision-free.
        path: (n, 6) joint waypoints, one per step, starting at q_start; when not ok,
            the valid part of the line before the failure (at least q_start).
        reason: why not, when not ok.
        fraction: how much of the line the path covers (1.0 when ok).
    """

    ok: bool
    path: np.ndarray
    reason: str | None
    fraction: float = 1.0


def _percent(fraction: float) -> str:
    return f"{100 * fraction:.0f} %"


def straight_line(
    model: CollisionModel,
    q_start: Sequence[float],
    target: np.ndarray | Sequence[float],
    step_m: float = 0.005,
    keep_orientation: bool = True,
    tool_offset: float = TOOL_OFFSET,
    max_joint_step: float = 0.2,
    gripper_width: float = MAX_GRIPPER_WIDTH,
) -> CartesianResult:
    """Move the tool along a straight line from where it is at q_start.

    Args:
        model: collision model (obstacles, clearance and base pose apply).
        q_start: current joints (rad).
        target: a world 4x4 tool pose, or a world-frame displacement (3,) in metres.
        step_m: tool travel per IK step.
        keep_orientation: hold the start orientation (a pose target's rotation is
            then ignored); False slerps to the target pose's orientation.
        tool_offset: the tool point's distance from the flange along its z axis.
        max_joint_step: largest change of any joint between steps (rad); more is a
            branch jump and stops the line.
        gripper_width: finger opening during the move (m).

    Returns:
        The result, with the joint path (first row q_start).
    """
    q0 = np.asarray(q_start, dtype=float)
    base = model.base_pose
    start = fk(q0, tool_offset, base)
    target = np.asarray(target, dtype=float)
    if target.shape == (3,):
        goal = start.copy()
        goal[:3, 3] += target
    elif target.shape == (4, 4):
        goal = target.copy()
        if keep_orientation:
            goal[:3, :3] = start[:3, :3]
    else:
        raise ValueError(f"target must be a 4x4 pose or a (3,) displacement, got shape {target.shape}")
    if step_m <= 0:
        raise ValueError(f"step_m must be positive, got {step_m}")

    rotations = Rotation.from_matrix(np.stack([start[:3, :3], goal[:3, :3]]))
    turn = float(np.linalg.norm((rotations[0].inv() * rotations[1]).as_rotvec()))
    distance = float(np.linalg.norm(goal[:3, 3] - start[:3, 3]))
    steps = max(1, math.ceil(distance / step_m), math.ceil(turn / STEP_RAD))
    fractions = np.arange(1, steps + 1) / steps
    slerp = Slerp([0.0, 1.0], rotations)
    orientations = slerp(fractions).as_matrix()

    path = [q0]
    for k, s in enumerate(fractions):
        pose = np.eye(4)
        pose[:3, :3] = start[:3, :3] if keep_orientation else orientations[k]
        pose[:3, 3] = start[:3, 3] + s * (goal[:3, 3] - start[:3, 3])
        done = (k) / steps
        q = ik_closest(pose, path[-1], tool_offset, max_joint_step, base)
        if q is None:
            if len(ik(pose, path[-1], tool_offset, base)) == 0:
                return CartesianResult(
                    False, np.array(path), f"unreachable at {_percent(s)} of the line", done
                )
            return CartesianResult(
                False, np.array(path), f"IK branch jump at {_percent(s)} of the line", done
            )
        if (pair := model.first_collision(q, gripper_width)) is not None:
            return CartesianResult(
                False, np.array(path), f"collision at {_percent(s)} of the line: {pair}", done
            )
        path.append(q)

    # between the steps: the joint path, densely (each step was checked at its end)
    joints = np.array(path)
    dense = densify(model, joints, DENSE_STEP_M)
    hit = model.first_invalid(dense, gripper_width)
    if hit is not None:
        # which step's segment: the dense rows grow monotonically with the steps
        per_step = [0]
        for a, b in itertools.pairwise(joints):
            per_step.append(per_step[-1] + len(densify(model, np.array([a, b]), DENSE_STEP_M)) - 1)
        step = int(np.searchsorted(per_step, hit[0], side="left")) - 1
        step = max(step, 0)
        return CartesianResult(
            False,
            joints[: step + 1],
            f"collision at {_percent(fractions[step])} of the line: {hit[1]}",
            step / steps,
        )
    return CartesianResult(True, joints, None, 1.0)


def linear_offset(
    model: CollisionModel,
    q: Sequence[float],
    dxyz: Sequence[float],
    **kwargs: object,
) -> CartesianResult:
    """Move the tool by dxyz (m, world/base frame), keeping its orientation."""
    return straight_line(model, q, np.asarray(dxyz, dtype=float), keep_orientation=True, **kwargs)  # type: ignore[arg-type]

"""Named tool poses: a straddle or grasp along a line never turns the wrist more than it must."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from robots.kinematics import ik, tool_pose
from skills.grasp_plan import reference_q
from skills.motion.poses import down_pose, least_turn_yaw
from skills.sweep_plan import ArmShape

BASE = np.eye(4)


@given(
    x=st.floats(0.45, 0.95),
    y=st.floats(-0.4, 0.4),
    yaw=st.floats(-math.pi, math.pi),
    wrist=st.floats(-5.0, 5.0),
)
def test_the_half_turn_chosen_turns_joint_6_a_quarter_turn_at_most(x, y, yaw, wrist):
    near = np.array([math.pi + math.atan2(y, x), -1.9, 1.9, -1.571, -1.571, wrist])
    xyz = (x, y, 0.4)
    chosen = least_turn_yaw(xyz, yaw, near, BASE)
    # the same closing line, either finger ahead
    assert abs(math.sin(chosen - yaw)) == pytest.approx(0.0, abs=1e-9)
    q = ik(down_pose(xyz, chosen), near, base=BASE)[0]
    assert abs(q[5] - wrist) <= math.pi / 2 + 1e-6
    assert tool_pose(q, BASE)[:3, 3] == pytest.approx(xyz, abs=1e-6)


def test_from_the_cane_tip_the_fingers_come_down_with_the_wrist_hardly_turned():
    """Seed 7's three hand-offs from the cane tip to the fingers turned joint 6 by 3.1 rad."""
    tip = ArmShape("tip", 0.74, 0.085).pose(math.pi + 0.3)
    xy = (0.74 * math.cos(0.3), 0.74 * math.sin(0.3))
    along = math.atan2(xy[1], xy[0])  # closing along the arm's line, as the first straddle does
    xyz = (*xy, 0.4)
    near = reference_q(xy)  # handing off to a grasp: the grasp planner's posture, the wrist as it is
    near[5] = tip[5]
    q_plain = ik(down_pose(xyz, along), near, base=BASE)[0]
    q_chosen = ik(down_pose(xyz, least_turn_yaw(xyz, along, near, BASE)), near, base=BASE)[0]
    assert abs(q_plain[5] - tip[5]) > math.pi / 2  # the plain yaw needs the long way round
    assert abs(q_chosen[5] - tip[5]) <= math.pi / 2
    assert np.all(np.abs(q_chosen[:5] - q_plain[:5]) < 1e-9)  # only the wrist differs

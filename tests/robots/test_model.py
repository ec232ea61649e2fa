"""The robot model: one source of truth, datasheet figures, names that resolve."""

import math

import pytest

from robots import model as rm
from robots.urdf import URDF_PATH, generate
from tests.sim import Bench


def test_committed_urdf_is_the_generated_one():
    assert URDF_PATH.read_text() == generate(), "run `python -m robots.urdf` after editing robots/model.py"


def test_datasheet_joint_speeds_and_ranges():
    assert [round(math.degrees(v)) for v in rm.MAX_VELOCITY] == [120, 120, 180, 180, 180, 180]
    assert rm.UPPER_LIMIT[0] == pytest.approx(2 * math.pi) and rm.UPPER_LIMIT[2] == pytest.approx(math.pi)
    assert pytest.approx(0.160) == 2 * rm.MAX_HALF_STROKE
    assert sum(rm.LINK_MASS) + rm.BASE_MASS == pytest.approx(33.1, abs=0.5)  # UR10e: 33.5 kg with its cables


def test_eleven_pads_numbered_from_the_shoulder():
    parents = [p.parent for p in rm.MODEL.pads]
    assert [p.index for p in rm.MODEL.pads] == list(range(11))
    assert parents == ["upper_arm_link"] * 4 + ["forearm_link"] * 4 + [
        "wrist_1_link",
        "wrist_2_link",
        "gripper_body",
    ]


def test_simulated_joint_limits_and_names():
    bench = Bench()
    try:
        c, robot = bench.client, bench.robot
        for i, name in enumerate(rm.ARM_JOINTS):
            info = c.getJointInfo(robot.id, robot.joint_index(name))
            assert info[8] == pytest.approx(rm.LOWER_LIMIT[i]) and info[9] == pytest.approx(rm.UPPER_LIMIT[i])
            assert info[10] == pytest.approx(rm.MAX_TORQUE[i]) and info[11] == pytest.approx(
                rm.MAX_VELOCITY[i]
            )
        with pytest.raises(KeyError, match="has no link"):
            robot.link_index("elbow_pad")
    finally:
        bench.close()

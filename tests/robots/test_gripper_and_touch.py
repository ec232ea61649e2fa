"""The RG6, its fingertip taxels and the wrist F/T, in simulation."""

import numpy as np
import pytest

from tests.sim import Bench


def _between_fingers(bench: Bench, half, along: float = 0.0, mass: float = 0.3):
    """A box held up between the open fingers by a post, `along` metres down the fingers from the TCP.

    half: (across the fingers, along the closing axis, vertical) half extents.
    """
    closing = bench.link_position("left_fingertip") - bench.link_position("right_fingertip")
    if abs(closing[0]) > abs(closing[1]):  # the closing axis is world x at this pose
        half = (half[1], half[0], half[2])
    tcp = bench.link_position("tcp")
    centre = tcp - np.array([0, 0, along])  # the tool points down at HOME
    post_top = centre[2] - half[2]
    bench.box((0.01, 0.01, post_top / 2), (centre[0], centre[1], post_top / 2))
    return bench.box(half, tuple(centre), mass=mass)


def test_gripper_closes_on_a_60_mm_box_and_detects_the_grip():
    bench = Bench()
    try:
        _between_fingers(bench, (0.02, 0.03, 0.02))
        bench.step(0.2)
        bench.robot.set_gripper(0.0, force=40.0)
        bench.step(2.0)
        snap = bench.robot.sense()
        assert snap.gripper_width == pytest.approx(0.060, abs=0.002)
        assert snap.grip_detected
        assert snap.gripper_force == pytest.approx(40.0, rel=0.1)
        assert snap.taxels.sum(axis=(1, 2)) == pytest.approx([40.0, 40.0], rel=0.15)
    finally:
        bench.close()


def test_empty_gripper_closes_fully_without_detecting_a_grip():
    bench = Bench()
    try:
        bench.robot.set_gripper(0.0)
        bench.step(2.0)
        snap = bench.robot.sense()
        assert snap.gripper_width < 0.002 and not snap.grip_detected
    finally:
        bench.close()


@pytest.mark.parametrize(("along", "lit_rows"), [(0.02, slice(9, 13)), (-0.02, slice(0, 4))])
def test_a_small_box_near_one_end_of_the_finger_lights_that_end(along, lit_rows):
    bench = Bench()
    try:
        _between_fingers(bench, (0.006, 0.02, 0.004), along=along, mass=0.05)
        bench.step(0.2)
        bench.robot.set_gripper(0.0, force=30.0)
        bench.step(1.5)
        grid = bench.robot.sense().taxels
        rows = grid.sum(axis=(0, 2))
        assert rows[lit_rows].sum() > 0.9 * rows.sum()  # distal rows are the last ones
    finally:
        bench.close()


def test_wrist_ft_reads_the_weight_of_a_held_box():
    bench = Bench()
    try:
        mass = 0.8
        box = _between_fingers(bench, (0.02, 0.03, 0.02), mass=mass)
        bench.step(0.2)
        bench.robot.set_gripper(0.0, force=60.0)
        bench.step(1.5)
        bench.client.resetBasePositionAndOrientation(bench.table, (9, 9, -5), (0, 0, 0, 1))  # out of reach
        for body in range(bench.client.getNumBodies()):
            if body not in (bench.robot.id, box, bench.table):
                bench.client.removeBody(body)  # the post goes: the gripper now carries the box
        bench.step(0.5)
        forces = []
        bench.step(1.0, on_control=lambda s: forces.append(s.wrench[:3].copy()))
        mean = np.mean(forces, axis=0)
        assert mean[2] == pytest.approx(mass * 9.81, abs=0.5)  # tool z points down: the weight pulls along +z
        assert np.hypot(mean[0], mean[1]) < 0.5
    finally:
        bench.close()

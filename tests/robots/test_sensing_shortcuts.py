"""The robot's faster sensing paths give what the plain numpy forms give, bit for bit."""

from __future__ import annotations

import math

import numpy as np

from robots.robot import _cross, _max_abs
from robots.taxels import TaxelGrid, TaxelParams
from tests.sim import Bench


def test_untouched_grids_in_one_draw_are_the_grids_read_one_by_one() -> None:
    grid = TaxelGrid(TaxelParams())
    for seed in range(20):
        one_by_one = np.random.default_rng(seed)
        together = np.random.default_rng(seed)
        empty = np.empty(0)
        expected = np.stack([grid.read(empty, empty, empty, one_by_one) for _ in range(2)])
        assert grid.read_untouched(together, count=2).tobytes() == expected.tobytes()
        assert one_by_one.normal() == together.normal()  # and the generators stay in step


def test_cross_is_numpys() -> None:
    rng = np.random.default_rng(0)
    for n in (1, 2, 5):
        a, b = rng.normal(size=(n, 3)) * 1e3, rng.normal(size=(n, 3)) * 1e-3
        assert _cross(a, b).tobytes() == np.cross(a, b).tobytes()


def test_max_abs_is_numpys_with_nan_and_infinities() -> None:
    cases = [
        (0.1, -0.3, 0.2, 0.0, -0.0, 0.05),
        (0.1, math.nan, 0.2, 80.0, 0.0, 0.0),  # numpy: NaN, although 80 is larger
        (math.inf, -math.inf, 0.0, 1.0, 2.0, 3.0),  # the sum is NaN, the answer is not
        (-math.inf, 1.0, 2.0, 3.0, 4.0, 5.0),
    ]
    for values in cases:
        expected = float(np.max(np.abs(values)))
        got = _max_abs(values)
        assert (math.isnan(expected) and math.isnan(got)) or got == expected


def test_sense_keeps_its_snapshot_until_a_step_or_a_command() -> None:
    bench = Bench()
    try:
        robot = bench.robot
        bench.step(0.1)
        first = robot.sense()
        assert robot.sense() is first
        assert not first.q.flags.writeable and not first.taxels.flags.writeable
        robot.set_gripper(0.02)
        after_command = robot.sense()
        assert after_command is not first
        robot.pre_step()
        bench.client.stepSimulation()
        robot.post_step()
        stepped = robot.sense()
        assert stepped is not after_command and stepped.time > after_command.time
        robot.control_update()
        assert robot.sense() is not stepped
    finally:
        bench.close()

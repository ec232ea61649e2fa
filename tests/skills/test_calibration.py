"""Skin calibration: thresholds from a window at rest, and tracking of drift while untouched."""

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from robots.skin import SkinModel, SkinParams
from skills.calibrate import CalibrateSkin
from skills.skin_calibration import CalibrationParams, SkinCalibration
from tests.sim import Bench


def test_thresholds_are_baseline_plus_margin():
    samples = np.array([[200.0, 100.0], [202.0, 100.0], [198.0, 100.0]])
    cal = SkinCalibration.from_samples(samples, CalibrationParams(margin_pa=2.5, noise_factor=4.0))
    assert cal.baseline == pytest.approx([200.0, 100.0])
    assert cal.threshold == pytest.approx([200.0 + 8.0, 102.5])  # pad 0 is noisy: 4 std = 8 Pa
    assert list(cal.touched([209.0, 101.0])) == [0]


def test_threshold_follows_drift_but_not_a_contact():
    params = SkinParams(drift_per_min=30.0, noise_std=0.5)  # a fast warm-up makes the point quickly
    skin = SkinModel(params, np.random.default_rng(1))
    samples = []
    t = 0.0
    for _ in range(24):
        skin.step(1 / 240, np.zeros(11))
        t += 1 / 240
    for _ in range(10):
        for _ in range(10):
            skin.step(1 / 240, np.zeros(11))
            t += 1 / 240
        samples.append(skin.pressure)
    cal = SkinCalibration.from_samples(np.array(samples))
    fixed = cal.threshold.copy()
    for k in range(240 * 60):  # a minute: 30 Pa of drift, a press on pad 3 for the last 10 s
        force = np.zeros(11)
        if k > 240 * 50:
            force[3] = 2.0
        skin.step(1 / 240, force)
        t += 1 / 240
        cal.update(t, skin.pressure)
    rest = skin.true_baseline()
    untouched = np.delete(np.arange(11), 3)
    assert np.all(np.abs(cal.baseline[untouched] - rest[untouched]) < 1.5)  # tracked the warm-up
    assert np.all(rest[untouched] > fixed[untouched])  # a fixed threshold would have fired by now
    assert list(cal.touched(skin.pressure)) == [3]  # the press still reads as a touch


def test_calibrate_skin_behaviour_writes_a_calibration_at_rest():
    py_trees.blackboard.Blackboard.clear()
    bench = Bench()
    try:
        node = CalibrateSkin()
        node.setup(robot=bench.robot)
        statuses = []
        for _ in range(60):
            node.tick_once()
            statuses.append(node.status)
            if node.status != Status.RUNNING:
                break
            bench.step(1 / 60)
        assert statuses[-1] == Status.SUCCESS and Status.RUNNING in statuses
        cal = py_trees.blackboard.Blackboard.get("/skin/calibration")
        truth = bench.robot.skin.true_baseline()
        assert np.all(np.abs(cal.baseline - truth) < 1.0)
        assert np.all(cal.threshold > truth + 2.0)
    finally:
        bench.close()
        py_trees.blackboard.Blackboard.clear()

"""AIRSKIN pads: pressure from contact force, lag, drift, noise and the 25 Hz sampling."""

import numpy as np
import pytest

from robots.frames import pad_poses
from robots.skin import RESTING_N, SkinModel, SkinParams
from tests.sim import Bench, sweep_pose


def _weigh(pad: int, mass: float) -> np.ndarray:
    """Rest a box of `mass` on top of a forearm pad; the pads' pressure above their rest value."""
    q = sweep_pose(0.0)
    bench = Bench(q0=q)
    try:
        top = pad_poses(q)[pad][:3, 3] + [0, 0, 0.06 + 0.011]
        bench.box((0.04, 0.04, 0.01), tuple(top), mass=mass)
        bench.step(0.6)
        return bench.robot.sense().pad_pressure - bench.robot.skin.true_baseline()
    finally:
        bench.close()


@pytest.mark.parametrize("pad", [5, 6])
def test_a_weight_on_one_pad_raises_that_pad_in_proportion(pad):
    one, two = _weigh(pad, 1.0), _weigh(pad, 2.0)
    gain = SkinParams().gain
    assert one[pad] == pytest.approx(gain * 9.81, rel=0.05)
    assert two[pad] == pytest.approx(2 * gain * 9.81, rel=0.05)
    others = np.delete(two, pad)
    assert np.all(np.abs(others) < 5 * SkinParams().noise_std)  # no other pad feels it


def test_untouched_pad_reads_baseline_within_noise_and_follows_its_drift():
    params = SkinParams(drift_per_min=6.0)
    skin = SkinModel(params, np.random.default_rng(3))
    readings, truth = [], []
    for _ in range(240 * 60):  # one simulated minute at 240 Hz, nothing touching
        skin.step(1 / 240, np.zeros(11))
        readings.append(skin.pressure)
        truth.append(skin.true_baseline())
    readings, truth = np.array(readings), np.array(truth)
    residual = readings - truth
    assert np.abs(residual.mean()) < 0.1 and residual.std() == pytest.approx(params.noise_std, rel=0.1)
    drift = truth[-1] - truth[0]
    assert np.all(drift > 0.29 * params.drift_per_min) and np.all(drift <= params.drift_per_min + 1e-9)


def test_pads_are_sampled_at_25_hz_with_a_lag():
    skin = SkinModel(SkinParams(noise_std=0.0), np.random.default_rng(0))
    values = []
    for k in range(240):
        skin.step(1 / 240, np.full(11, 1.0) if k >= 24 else np.zeros(11))
        values.append(skin.pressure[0])
    changes = np.flatnonzero(np.diff(values)) + 1
    assert len(changes) == pytest.approx(25, abs=1)
    assert np.allclose(np.diff(changes), 240 / 25, atol=1)
    # first-order lag: one sample after the step the pad has not reached the full gain yet
    base = values[0]
    first = values[changes[changes > 24][0]] - base
    assert 0 < first < 10.0 and values[-1] - base == pytest.approx(10.0, rel=1e-3)


def test_a_released_pad_decays_as_if_fed_zeros_then_rests_at_zero():
    """Nothing pressing (None) is the same lag as zeros, until the force left is negligible."""
    fed, idle = (SkinModel(SkinParams(noise_std=0.0), np.random.default_rng(0)) for _ in range(2))
    press = np.full(11, 10.0)
    for k in range(480):
        force = press if k < 24 else None
        fed.step(1 / 240, press if k < 24 else np.zeros(11))
        idle.step(1 / 240, force)
        if k < 100:  # still decaying: the very same numbers
            assert np.array_equal(fed._force, idle._force)
    assert np.all(idle._force == 0.0) and np.all(fed._force < RESTING_N)
    assert np.allclose(idle.pressure, fed.pressure, atol=1e-4)  # both back at the baseline


def test_a_top_met_by_the_gripper_body_from_above_is_felt_by_pad_10_softly():
    """Pad 10 wraps the gripper body's bottom: a post between the open fingers presses it, not the body."""
    from robots import model as rm
    from robots.kinematics import ik_closest
    from robots.snapshot import MotionState
    from skills.grasp_plan import down_pose, reference_q
    from skills.motion.timing import time_path

    pad_bottom = rm.FINGER_LENGTH - rm.FINGERTIP_PAD_SIZE[2] / 2 - rm.GRIPPER_BOTTOM_PAD  # above the TCP
    top, xy = 0.15, (0.7, 0.0)
    above = ik_closest(down_pose((*xy, top - pad_bottom + 0.01), 0.0), reference_q(xy))
    pressed = ik_closest(down_pose((*xy, top - pad_bottom - 0.004), 0.0), above)
    bench = Bench(q0=above)
    try:
        bench.robot.set_gripper(0.15)
        bench.step(1.0)
        post = bench.box((0.01, 0.01, top / 2), (*xy, top / 2))
        rest = bench.robot.sense().pad_pressure.copy()
        bench.robot.execute(time_path([above, pressed], speed_scale=0.05))
        bench.step(3.0)
        rise = bench.robot.sense().pad_pressure - rest
        motion = bench.robot.sense().motion
        touched = {bench.robot.link_name(cp[4]) for cp in bench.client.getContactPoints(bodyA=post)}
        force = sum(cp[9] for cp in bench.client.getContactPoints(bodyA=post))
    finally:
        bench.close()
    assert touched == {"pad_10"}
    assert rise[10] > 10 * SkinParams().noise_std and np.all(np.abs(np.delete(rise, 10)) < 5)
    # 4 mm into the soft layer: tens of newtons; the rigid body there would press to a protective stop
    assert 3.0 < force < 80.0 and motion.state is MotionState.DONE
    assert rise[10] == pytest.approx(SkinParams().gain * force, rel=0.2)

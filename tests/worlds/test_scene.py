"""The world's physics: objects behave as real ones do where pybullet's defaults would not."""

import math

import numpy as np
import pybullet as pb
import pytest
from pybullet_utils.bullet_client import BulletClient

from robots.quiet import quiet_stdout
from worlds.scenario import load_scenario, shipped_scenario_paths
from worlds.scene import build_world


@pytest.mark.parametrize("spin_rad_s", [0.7, 1.0, 1.3])
def test_a_tall_light_can_left_rocking_on_its_rim_settles_upright(spin_rad_s: float) -> None:
    """Tilted 3 deg and rocking (less than the 2 mJ it takes to tip it), the 0.1 kg, 25 cm can
    comes back upright. Without rolling resistance pybullet rolls it round on its rim, gaining
    energy, until it falls (at 1.0 and 1.3 rad/s)."""
    path = next(p for p in shipped_scenario_paths() if p.stem == "three_objects")
    with quiet_stdout():
        client = BulletClient(pb.DIRECT)
    try:
        world = build_world(client, load_scenario(path), np.random.default_rng(0))
        can = next(o for o in world.objects if o.height > 0.24 and o.mass < 0.15)
        x, y, _ = can.initial_position
        tilted = client.getQuaternionFromEuler((math.radians(3.0), 0.0, 0.0))
        client.resetBasePositionAndOrientation(can.body, (x, y, can.height / 2 + 0.0015), tilted)
        client.resetBaseVelocity(can.body, (0.0, 0.0, 0.0), (0.0, spin_rad_s, 0.0))
        for _ in range(10 * 240):
            client.stepSimulation()
        _, orn = client.getBasePositionAndOrientation(can.body)
        up = np.array(client.getMatrixFromQuaternion(orn)).reshape(3, 3)[:, 2]
        assert math.degrees(math.acos(min(1.0, up[2]))) < 1.0
    finally:
        client.disconnect()

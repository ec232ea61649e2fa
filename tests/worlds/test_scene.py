"""The world's physics: objects behave as real ones do where pybullet's defaults would not."""

import math

import numpy as np
import pybullet as pb
import pytest
from pybullet_utils.bullet_client import BulletClient

from robots.frames import pad_poses
from robots.quiet import quiet_stdout
from skills.motion.timing import time_path
from tests.sim import Bench, sweep_pose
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


def _asleep_after(rest_s: float) -> bool:
    """Whether a 0.3 kg box left `rest_s` on the table sleeps: gravity turned upwards lifts an
    awake body and leaves a sleeping one where it lies (a change of gravity wakes nothing)."""
    bench = Bench(q0=sweep_pose(-10.0))
    try:
        box = bench.box((0.03, 0.03, 0.1), (0.5, -0.5, 0.1), mass=0.3)
        bench.step(rest_s)
        z = bench.client.getBasePositionAndOrientation(box)[0][2]
        bench.client.setGravity(0, 0, 9.81)
        for _ in range(24):
            bench.client.stepSimulation()
        return bench.client.getBasePositionAndOrientation(box)[0][2] == z
    finally:
        bench.close()


def test_an_object_left_at_rest_falls_asleep_after_two_seconds() -> None:
    assert not _asleep_after(1.0)
    assert _asleep_after(3.0)


def _pushed_by_the_forearm(rest_s: float) -> tuple[np.ndarray, float]:
    """A 0.3 kg box left `rest_s` on the table, then met by the forearm turning from -10 to
    +10 deg: how far it was pushed (m, x y) and the forearm pads' peak pressure above rest (Pa)."""
    bench = Bench(q0=sweep_pose(-10.0))
    try:
        centre = pad_poses(sweep_pose(0.0))[6][:3, 3]
        box = bench.box((0.03, 0.03, 0.1), (centre[0], centre[1], 0.1), mass=0.3)
        bench.step(rest_s)
        start = np.array(bench.client.getBasePositionAndOrientation(box)[0][:2])
        q = bench.robot.commanded_q
        bench.robot.execute(time_path(np.vstack([q, sweep_pose(10.0)]), speed_scale=0.05))
        peak = [0.0]

        def watch(snap) -> None:
            peak[0] = max(
                peak[0], float(np.max(snap.pad_pressure[5:8] - bench.robot.skin.true_baseline()[5:8]))
            )

        bench.step(8.0, on_physics=watch)
        return np.array(bench.client.getBasePositionAndOrientation(box)[0][:2]) - start, peak[0]
    finally:
        bench.close()


def test_an_object_asleep_on_the_table_is_pushed_as_an_awake_one_is() -> None:
    """Objects at rest sleep (no collision tests against the table: twice the physics' speed). One
    that slept 3 s must meet the arm as one just set down does: pushed the same way, pressing
    the pads as hard. Were it not woken, it would stand like a post and stop the arm."""
    awake, awake_peak = _pushed_by_the_forearm(0.2)
    asleep, asleep_peak = _pushed_by_the_forearm(3.0)
    assert np.linalg.norm(awake) > 0.02  # the sweep did push it
    assert np.linalg.norm(asleep - awake) < 0.002
    assert asleep_peak == pytest.approx(awake_peak, rel=0.1)


@pytest.mark.parametrize("iterations", [150, 60])
def test_the_scenarios_solver_iterations_reach_the_physics(iterations: int) -> None:
    """`sim.solver_iterations` is what PyBullet's solver runs each step (150 unless set)."""
    path = next(p for p in shipped_scenario_paths() if p.name == "three_objects.yaml")
    scenario = load_scenario(path)
    if iterations != 150:
        scenario = scenario.model_copy(
            update={"sim": scenario.sim.model_copy(update={"solver_iterations": iterations})}
        )
    with quiet_stdout():
        client = BulletClient(pb.DIRECT)
    try:
        build_world(client, scenario, np.random.default_rng(0))
        assert client.getPhysicsEngineParameters()["numSolverIterations"] == iterations
    finally:
        client.disconnect()

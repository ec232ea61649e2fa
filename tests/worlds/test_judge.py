"""The judge: where objects are, whether they fell, landed in the bin or broke."""

import numpy as np
import pybullet as pb
import pytest
from pybullet_utils.bullet_client import BulletClient

from robots.quiet import quiet_stdout
from robots.robot import Robot, RobotConfig
from worlds.judge import Judge
from worlds.scenario import load_scenario, shipped_scenario_paths
from worlds.scene import build_world


@pytest.fixture
def setup():
    path = next(p for p in shipped_scenario_paths() if p.stem == "fragile")
    scenario = load_scenario(path)
    with quiet_stdout():
        client = BulletClient(pb.DIRECT)
    world = build_world(client, scenario, np.random.default_rng(0))
    robot = Robot(client, RobotConfig(), np.random.default_rng(0))
    yield world, robot, Judge(world, robot.id)
    client.disconnect()


def test_objects_start_upright_spaced_and_in_the_region(setup):
    world, _, judge = setup
    region = world.scenario.world.region
    verdict = judge.evaluate()
    xy = np.array([o["initial_position"][:2] for o in verdict["objects"]])
    assert all(region.x[0] <= x <= region.x[1] and region.y[0] <= y <= region.y[1] for x, y in xy)
    d = np.linalg.norm(xy[:, None] - xy[None], axis=-1) + np.eye(len(xy))
    assert d.min() >= world.scenario.world.min_spacing
    assert verdict["toppled"] == 0 and verdict["in_bin"] == 0 and verdict["broken"] == 0


def test_judge_sees_a_toppled_object_and_one_in_the_bin(setup):
    world, _, judge = setup
    c = world.client
    fallen, binned = world.objects[0], world.objects[1]
    pos = fallen.initial_position
    c.resetBasePositionAndOrientation(
        fallen.body, (pos[0], pos[1], 0.05), c.getQuaternionFromEuler((1.57, 0, 0))
    )
    bx, by = world.scenario.world.bin.position
    c.resetBasePositionAndOrientation(binned.body, (bx, by, 0.15), (0, 0, 0, 1))
    for _ in range(240):
        c.stepSimulation()
    judge.control_update(1.0)
    reports = {r["name"]: r for r in judge.evaluate()["objects"]}
    assert reports[fallen.name]["toppled"] and not reports[fallen.name]["in_bin"]
    assert reports[binned.name]["in_bin"] and not reports[binned.name]["toppled"]


def test_a_fragile_object_breaks_when_pressed_harder_than_its_break_force(setup):
    world, robot, judge = setup
    glass = next(o for o in world.objects if o.break_force_n is not None)
    c = world.client
    # Press the glass with the gripper pad: move the glass under the tool and push the tool into it.
    tcp = np.array(c.getLinkState(robot.id, robot.link_index("tcp"))[4])
    c.resetBasePositionAndOrientation(glass.body, (tcp[0], tcp[1], glass.height / 2), (0, 0, 0, 1))
    broke_at = None
    for step in range(480):
        c.applyExternalForce(glass.body, -1, (0, 0, 60.0 * step / 480), (tcp[0], tcp[1], 0.0), pb.WORLD_FRAME)
        robot.pre_step()
        c.stepSimulation()
        robot.post_step()
        judge.post_step(step / 240)
        if broke_at is None and judge.evaluate()["broken"]:
            broke_at = step
    report = next(r for r in judge.evaluate()["objects"] if r["name"] == glass.name)
    assert report["broken"] and report["max_force_n"] > glass.break_force_n


def test_a_contact_is_labelled_with_the_object_where_it_stood_at_the_time(setup):
    world, _, judge = setup
    c = world.client
    can = world.objects[1]
    x, y, _ = can.initial_position
    judge.control_update(0.0)
    side = [x - 0.5 * can.footprint[0], y, 0.1]  # on its side, where it stood
    c.resetBasePositionAndOrientation(can.body, (-0.1, 0.8, 0.2), (0, 0, 0, 1))  # carried to the bin
    judge.control_update(10.0)
    then, now = ({"point": side, "time_s": 5.0}, {"point": side, "time_s": 12.0})
    labelled = judge.label_contacts([then, now])
    assert labelled[0]["object"] == can.name and labelled[0]["distance_m"] < 0.005
    assert labelled[1]["object"] != can.name

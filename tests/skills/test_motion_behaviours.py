"""Motion behaviours in simulation: planned moves avoid what the robot knows, lines are straight,
guarded lines stop on touch, impossible requests fail with their reason."""

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from robots.kinematics import tool_pose
from robots.model import HOME
from skills.guards import GuardSpec
from skills.motion.collision import CollisionModel
from skills.motion.obstacles import BoxObstacle, default_workcell
from skills.move import MoveJoints, MoveStraight, MoveToPose
from tests.sim import Bench

DT = 1 / 60


@pytest.fixture
def bench():
    py_trees.blackboard.Blackboard.clear()
    b = Bench()
    yield b
    b.close()
    py_trees.blackboard.Blackboard.clear()


def _run(bench: Bench, node, world: CollisionModel, seconds: float = 20.0, on_physics=None) -> list[Status]:
    node.setup(robot=bench.robot, world_model=world)
    statuses = []
    for _ in range(round(seconds / DT)):
        node.tick_once()
        statuses.append(node.status)
        if node.status != Status.RUNNING:
            break
        bench.step(DT, on_physics=on_physics)
    return statuses


def _outcome():
    return py_trees.blackboard.Blackboard.get("/motion/outcome")


def test_move_to_pose_puts_the_tcp_there(bench):
    world = CollisionModel(default_workcell())
    target = tool_pose(HOME)
    target[:3, 3] += [0.25, -0.2, -0.15]
    statuses = _run(bench, MoveToPose("Go", pose=target, guard=GuardSpec.none()), world)
    assert statuses[-1] == Status.SUCCESS
    bench.step(0.2)
    assert np.linalg.norm(bench.link_position("tcp") - target[:3, 3]) < 0.002


def test_planned_move_goes_around_a_known_wall_without_touching_it(bench):
    q_goal = np.array(HOME) + np.array([0.9, 0.0, 0.0, 0.0, 0.0, 0.0])
    start_tcp, goal_tcp = tool_pose(HOME)[:3, 3], tool_pose(q_goal)[:3, 3]
    middle = (start_tcp + goal_tcp) / 2
    wall = BoxObstacle("wall", (middle[0], middle[1], 0.3), (0.08, 0.08, 0.6))
    body = bench.box((0.04, 0.04, 0.3), (middle[0], middle[1], 0.3))
    world = CollisionModel([*default_workcell(), wall], clearance=0.01)
    touched = []

    def watch(snap):
        if bench.client.getContactPoints(bodyA=bench.robot.id, bodyB=body):
            touched.append(snap.time)

    statuses = _run(bench, MoveJoints("Around", goal=q_goal, guard=GuardSpec.none()), world, on_physics=watch)
    assert statuses[-1] == Status.SUCCESS and not touched
    assert np.allclose(_outcome().q, q_goal, atol=2e-3)


def test_straight_descent_is_straight_and_a_guarded_one_stops_on_the_box(bench):
    world = CollisionModel(default_workcell())
    start = bench.link_position("tcp")
    path = []
    statuses = _run(
        bench,
        MoveStraight("Down", target=np.array([0.0, 0.0, -0.15]), guard=GuardSpec.none()),
        world,
        on_physics=lambda s: path.append(bench.link_position("tcp")),
    )
    assert statuses[-1] == Status.SUCCESS
    off_line = [np.linalg.norm(np.cross(p - start, [0, 0, 1])) for p in path]
    assert max(off_line) < 0.003 and abs(path[-1][2] - (start[2] - 0.15)) < 0.002
    # A box under the closed fingers: a descent guarded by the wrench stops on its top.
    bench.robot.set_gripper(0.0)
    bench.step(1.5)
    tcp = bench.link_position("tcp")
    bench.box((0.05, 0.05, 0.05), (tcp[0], tcp[1], 0.05))
    guard = GuardSpec(pads=None, wrench_force_n=5.0)
    statuses = _run(bench, MoveStraight("Probe", target=np.array([0.0, 0.0, -0.2]), guard=guard), world)
    outcome = _outcome()
    assert statuses[-1] == Status.FAILURE and outcome.touched and outcome.reason.startswith("wrench")
    fingertip_bottom = bench.link_position("tcp")[2] - 0.026
    assert fingertip_bottom == pytest.approx(0.10, abs=0.015)  # stopped at the box's top


def test_impossible_requests_fail_at_once_with_a_reason(bench):
    world = CollisionModel(default_workcell())
    far = tool_pose(HOME)
    far[:3, 3] = [2.5, 0.0, 0.3]
    statuses = _run(bench, MoveToPose("Far", pose=far), world)
    assert statuses == [Status.FAILURE] and "unreachable" in _outcome().reason
    statuses = _run(bench, MoveStraight("Into table", target=np.array([0.0, 0.0, -0.6])), world)
    assert statuses == [Status.FAILURE] and "collision" in _outcome().reason

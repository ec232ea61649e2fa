"""Guarded joint moves: a touch stops the arm within one control period and says which pad."""

import math

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from robots.frames import pad_poses
from skills.calibrate import CalibrateSkin
from skills.guards import GuardSpec
from skills.move import MoveJoints
from tests.sim import Bench, sweep_pose

CONTROL_DT = 1 / 60


def _calibrated(bench: Bench) -> None:
    node = CalibrateSkin()
    node.setup(robot=bench.robot)
    while node.status != Status.SUCCESS:
        node.tick_once()
        bench.step(CONTROL_DT)


def _run(bench: Bench, node, seconds: float, on_physics=None):
    node.setup(robot=bench.robot)
    statuses = []
    for _ in range(round(seconds / CONTROL_DT)):
        node.tick_once()
        statuses.append(node.status)
        if node.status != Status.RUNNING:
            break
        bench.step(CONTROL_DT, on_physics=on_physics)
    return statuses


@pytest.fixture
def bench():
    py_trees.blackboard.Blackboard.clear()
    q = sweep_pose(-20.0)
    b = Bench(q0=q)
    yield b
    b.close()
    py_trees.blackboard.Blackboard.clear()


def test_guarded_sweep_stops_on_a_post_within_one_control_period(bench):
    _calibrated(bench)
    # A fixed post in the forearm's path at 0 deg; the sweep turns the base from -20 deg towards +20 deg.
    centre = pad_poses(sweep_pose(0.0))[6][:3, 3]
    bench.box((0.02, 0.02, 0.1), (centre[0], centre[1], 0.1))
    goal = sweep_pose(20.0)
    first_over = []
    cal = py_trees.blackboard.Blackboard.get("/skin/calibration")

    def watch(snap):
        if not first_over and len(cal.touched(snap.pad_pressure)):
            first_over.append(snap.time)

    move = MoveJoints("Sweep", goal=goal, guard=GuardSpec(), speed_scale=0.04, touch_is_success=True)
    statuses = _run(bench, move, 20.0, watch)
    outcome = py_trees.blackboard.Blackboard.get("/motion/outcome")
    assert statuses[-1] == Status.SUCCESS and outcome.touched
    assert outcome.reason.startswith("pad ")
    touched = {int(part.split(" ")[0]) for part in outcome.reason[4:].split(",")}
    assert touched & {5, 6, 7}  # a forearm pad near the post
    # The first physics step with a pad over threshold, to the controller's stop: at most one period.
    assert 0 <= outcome.time - first_over[0] <= CONTROL_DT + 1e-9
    assert outcome.q[0] < goal[0] - math.radians(5)  # far short of the goal


def test_unguarded_move_reaches_its_goal_and_tracks_it(bench):
    goal = sweep_pose(-20.0) + np.array([0.3, -0.2, 0.1, 0.1, 0.1, 0.1])
    move = MoveJoints("Move", goal=goal, guard=GuardSpec.none())
    statuses = _run(bench, move, 10.0)
    outcome = py_trees.blackboard.Blackboard.get("/motion/outcome")
    assert statuses[-1] == Status.SUCCESS and not outcome.touched
    assert np.allclose(outcome.q, goal, atol=1e-3)
    assert outcome.tracking_error < 0.02


def test_cancelled_move_stops_the_arm(bench):
    goal = sweep_pose(40.0)
    move = MoveJoints("Move", goal=goal, guard=GuardSpec.none(), speed_scale=0.2)
    move.setup(robot=bench.robot)
    for _ in range(30):
        move.tick_once()
        bench.step(CONTROL_DT)
    move.stop(Status.INVALID)
    bench.step(0.5)
    snap = bench.robot.sense()
    assert np.max(np.abs(snap.qd)) < 1e-3 and snap.q[0] < goal[0] - 0.1


def test_a_protective_stop_lets_the_arm_retreat_but_not_press_again(bench):
    from robots.snapshot import MotionState
    from skills.motion.timing import time_path

    centre = pad_poses(sweep_pose(0.0))[6][:3, 3]
    bench.box((0.02, 0.02, 0.1), (centre[0], centre[1], 0.1))

    def go(goal: np.ndarray, seconds: float):
        bench.robot.execute(time_path([bench.robot.commanded_q, goal], speed_scale=0.3))
        bench.step(seconds)
        return bench.robot.sense().motion

    pressed = go(sweep_pose(20.0), 6.0)  # unguarded, into the post
    assert pressed.state is MotionState.PROTECTIVE_STOP and "unrequested contact force" in pressed.reason
    retreat = go(sweep_pose(-20.0), 6.0)
    assert retreat.state is MotionState.DONE
    again = go(sweep_pose(20.0), 6.0)
    assert again.state is MotionState.PROTECTIVE_STOP


def test_a_guarded_move_may_leave_a_touch_but_stops_pressing_harder(bench):
    _calibrated(bench)
    centre = pad_poses(sweep_pose(0.0))[6][:3, 3]
    bench.box((0.02, 0.02, 0.1), (centre[0], centre[1], 0.1))

    def move(name: str, goal: np.ndarray) -> tuple[list, object]:
        node = MoveJoints(name, goal=goal, guard=GuardSpec(), speed_scale=0.04, touch_is_success=True)
        statuses = _run(bench, node, 20.0)
        return statuses, py_trees.blackboard.Blackboard.get("/motion/outcome")

    _, hit = move("Sweep", sweep_pose(20.0))
    assert hit.touched
    bench.step(0.5)  # resting against the post: the pad reads it pressed as the next move starts
    cal = py_trees.blackboard.Blackboard.get("/skin/calibration")
    assert len(cal.touched(bench.robot.sense().pad_pressure))
    statuses, back = move("Back", sweep_pose(-20.0))
    assert statuses[-1] == Status.SUCCESS and not back.touched  # the touch eased: let go
    _, again = move("Again", sweep_pose(20.0))
    assert again.touched and again.q[0] < sweep_pose(20.0)[0] - math.radians(5)


def test_a_wrench_guard_started_pressing_lets_go_and_stops_on_pressing_harder(bench):
    from dataclasses import replace

    from skills.guards import make_guard

    rest = bench.robot.sense()

    def at(force) -> object:
        return replace(rest, wrench=np.array([*force, 0.0, 0.0, 0.0]))

    free = make_guard(GuardSpec(pads=None, wrench_force_n=5.0), None, at((0.0, 0.0, 0.0)))
    assert free(at((0.0, 0.0, 3.0))) is None and free(at((0.0, 4.0, 4.0)))
    pressing = make_guard(GuardSpec(pads=None, wrench_force_n=5.0), None, at((0.0, 0.0, 48.0)))
    for easing in (30.0, 18.0, 2.0, 0.0):  # rising off a top: the force falls away
        assert pressing(at((0.0, 0.0, easing))) is None
    assert pressing(at((0.0, 0.0, 54.0))) is not None  # pressed harder still

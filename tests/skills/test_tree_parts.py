"""Tree plumbing on the simulation clock: the sim-time Timeout and the failure observer."""

import py_trees
from py_trees.common import Status

from skills.sim_timeout import SimTimeout
from tasks.tree_observer import FailureObserver


class _Clock:
    """Stands in for the robot: only its clock is read."""

    def __init__(self) -> None:
        self.time = 0.0


def test_sim_timeout_fails_on_simulated_not_wall_time():
    clock = _Clock()
    child = py_trees.behaviours.Running("Forever")
    timeout = SimTimeout("Budget", child, duration_s=1.0)
    timeout.setup(robot=clock)
    statuses = []
    for _ in range(4):
        timeout.tick_once()
        statuses.append(timeout.status)
        clock.time += 0.4
    assert statuses == [Status.RUNNING, Status.RUNNING, Status.RUNNING, Status.FAILURE]
    assert child.status == Status.INVALID  # the child was cancelled


def test_observer_names_the_failing_leaf():
    queue = py_trees.behaviours.StatusQueue("Grasp", queue=[Status.RUNNING, Status.FAILURE], eventually=None)
    root = py_trees.composites.Sequence(
        "Task", memory=True, children=[py_trees.behaviours.Success("Calibrate"), queue]
    )
    tree = py_trees.trees.BehaviourTree(root)
    observer = FailureObserver()
    tree.visitors.append(observer)
    tree.tick()
    assert root.status == Status.RUNNING and observer.reason() is None
    tree.tick()
    assert root.status == Status.FAILURE
    assert observer.reason().startswith("Grasp") and observer.failures == {"Grasp": 1, "Task": 1}

"""Tasks by name: what a scenario's `task:` field may say."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import py_trees

from skills.workcell import Workcell
from worlds.scenario import Scenario


@dataclass(frozen=True)
class Task:
    """A task: how to build its tree, and how to judge an episode of it.

    build: (scenario, workcell) -> the root behaviour (no simulator needed to build it).
    evaluate: (judge's verdict, blackboard results, root status) -> (outcome, reason, extra report).
    """

    name: str
    description: str
    build: Callable[[Scenario, Workcell], py_trees.behaviour.Behaviour]
    evaluate: Callable[
        [dict[str, Any], dict[str, Any], py_trees.common.Status], tuple[str, str, dict[str, Any]]
    ]
    namespace: str


TASKS: dict[str, Task] = {}


def register(task: Task) -> Task:
    if task.name in TASKS:
        raise ValueError(f"task {task.name!r} registered twice")
    TASKS[task.name] = task
    return task


def get_task(name: str) -> Task:
    _load_builtin()
    try:
        return TASKS[name]
    except KeyError:
        raise KeyError(f"unknown task {name!r}; valid tasks: {', '.join(sorted(TASKS))}") from None


def task_names() -> list[str]:
    _load_builtin()
    return sorted(TASKS)


def _load_builtin() -> None:
    # Importing a task module registers it.
    import tasks.clear_table
    import tasks.explore_table
    import tasks.skin_check  # noqa: F401

"""Small explore worlds for the tests: a scenario file in a temporary folder, run step by step.

Tests may read the judge's ground truth to set up and to check; the skills never do.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import py_trees
from py_trees.common import Status

from skills.hypothesis import Hypothesis
from tasks.episode import Episode, start_episode
from worlds.scenario import Scenario, load_scenario

TEMPLATE = """
name: {name}
task: {task}
seed: {seed}
world:
  region: {{x: [{x0}, {x1}], y: [{y0}, {y1}]}}
  min_spacing: {spacing}
  objects:
{objects}
budget: {{robot_time_s: {budget}}}
"""


def scenario(
    folder: Path,
    objects: list[str],
    task: str = "skin_check",
    region: tuple[float, float, float, float] = (0.6, 0.8, -0.1, 0.1),
    spacing: float = 0.15,
    seed: int = 1,
    budget: float = 400,
    name: str = "small",
) -> Scenario:
    """Write and load a scenario; `objects` are YAML flow mappings, one per object."""
    x0, x1, y0, y1 = region
    text = TEMPLATE.format(
        name=name,
        task=task,
        seed=seed,
        x0=x0,
        x1=x1,
        y0=y0,
        y1=y1,
        spacing=spacing,
        objects="\n".join(f"    - {o}" for o in objects),
        budget=budget,
    )
    path = folder / f"{name}.yaml"
    path.write_text(textwrap.dedent(text))
    return load_scenario(path)


def run_until_done(episode: Episode, limit_s: float) -> Status:
    """Tick the episode's tree until it ends (or the robot time limit)."""
    status = Status.RUNNING
    while status in (Status.RUNNING, Status.INVALID) and episode.robot.time < limit_s:
        status = episode.tick()
    return status


def started(scn: Scenario, seed: int | None = None) -> Episode:
    return start_episode(scn, scn.seed if seed is None else seed)


def blackboard(key: str):
    return py_trees.blackboard.Blackboard.storage.get(key)


def with_tree(episode: Episode, root: py_trees.behaviour.Behaviour) -> Episode:
    """The episode with its tree replaced (the world, robot and judge kept)."""
    from skills.world_model import known_world
    from tasks.episode import workcell

    episode.tree = py_trees.trees.BehaviourTree(root)
    episode.tree.setup(robot=episode.robot, world_model=known_world(workcell(episode.scenario)))
    return episode


class Put(py_trees.behaviour.Behaviour):
    """Write a value to a blackboard key (a test's set-up step)."""

    def __init__(self, key: str, value) -> None:
        super().__init__(f"Put {key}")
        self.value = value
        self.bb = self.attach_blackboard_client(self.name)
        self.bb.register_key("value", py_trees.common.Access.WRITE, remap_to=key)

    def update(self) -> Status:
        self.bb.value = self.value
        return Status.SUCCESS


def as_a_sweep_leaves_it(obj) -> tuple[np.ndarray, Hypothesis]:
    """The object's true centre, and a hypothesis where a sweep would have left it.

    Set up from the truth (tests may): 4 cm off along the arm (pads are long) and 1.5 cm
    across, with that doubt, as an unknown shape.
    """
    centre = np.array(obj.initial_position[:2])
    radial = centre / np.linalg.norm(centre)
    guess = centre + 0.04 * radial + 0.015 * np.array([-radial[1], radial[0]])
    h = Hypothesis("h0", tuple(guess), (0.06, 0.06), 0.0, None, 0.05, 0.5, 2, (0.1, 0.03), tuple(radial))
    return centre, h

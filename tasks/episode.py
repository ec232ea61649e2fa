"""One episode: a pure function of (scenario, variant, seed) -> episode record.

No state is shared between episodes: each builds its own PyBullet client, world,
robot, judge and tree, and clears the py_trees blackboard, so any executor (a
process pool today, a distributed engine later) gets the same records.

The loop, every control period: the robot's controller checks its guard, the
tree ticks once, then the physics steps to the next period.
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import py_trees
import pybullet as pb
from py_trees.common import Status
from pybullet_utils.bullet_client import BulletClient

from robots.quiet import quiet_stdout
from robots.robot import PhysicsError, Robot, RobotConfig
from robots.skin import SkinParams
from robots.taxels import TaxelParams
from skills.workcell import Workcell
from skills.world_model import known_world
from tasks.registry import Task, get_task
from tasks.time_ledger import TimeLedger
from tasks.tree_observer import FailureObserver
from worlds.judge import Judge
from worlds.scenario import Scenario
from worlds.scene import PlacementError, build_world


@dataclass
class Episode:
    """A live episode, for callers that want to look inside (tests, the GUI)."""

    scenario: Scenario
    seed: int
    client: BulletClient
    robot: Robot
    judge: Judge
    task: Task
    tree: py_trees.trees.BehaviourTree
    observer: FailureObserver
    steps_per_control: int
    ledger: TimeLedger

    def tick(self) -> Status:
        """One control period: guards, one tick, the physics up to the next period."""
        robot, judge = self.robot, self.judge
        robot.control_update()
        judge.control_update(robot.time)
        tick_tree(self.tree)
        step = self.client.stepSimulation  # BulletClient builds a new partial on every lookup
        for _ in range(self.steps_per_control):
            robot.pre_step()
            step()
            robot.post_step()
            judge.post_step(robot.time)
        return self.tree.root.status


def tick_tree(tree: py_trees.trees.BehaviourTree) -> None:
    """`BehaviourTree.tick`, without its pass over every node when no visitor wants one.

    py_trees walks the whole tree after each tick for "full" visitors; an episode's
    observer visits only the ticked nodes, and the walk cost more than the nodes it visits
    (a clear_table tree has about 100 of them, 60 times a simulated second).
    """
    for handler in tree.pre_tick_handlers:
        handler(tree)
    for visitor in tree.visitors:
        visitor.initialise()
    partial = [v for v in tree.visitors if not v.full]
    for node in tree.root.tick():
        for visitor in partial:
            node.visit(visitor)
    full = [v for v in tree.visitors if v.full]
    if full:
        for node in tree.root.iterate():
            for visitor in full:
                node.visit(visitor)
    for visitor in tree.visitors:
        visitor.finalise()
    for handler in tree.post_tick_handlers:
        handler(tree)
    tree.count += 1


def robot_config(scenario: Scenario) -> RobotConfig:
    r = scenario.robot
    skin = SkinParams(
        update_hz=r.skin.update_hz,
        gain=r.skin.gain,
        lag_s=r.skin.lag_s,
        noise_std=r.skin.noise_std,
        drift_per_min=r.skin.drift_per_min,
        baseline=_interval(r.skin.baseline),
    )
    taxels = TaxelParams(
        rows=r.fingertips.rows,
        cols=r.fingertips.cols,
        spread_m=r.fingertips.spread_m,
        noise_std=r.fingertips.noise_std,
        update_hz=r.fingertips.update_hz,
    )
    return RobotConfig(
        skin=skin,
        taxels=taxels,
        ft_force_noise_n=r.ft.force_noise_n,
        ft_torque_noise_nm=r.ft.torque_noise_nm,
        ft_update_hz=r.ft.update_hz,
        gripper_speed_m_s=r.gripper.speed_m_s,
        gripper_force_n=r.gripper.force_n,
        pad_stiffness=r.skin.stiffness,
    )


def _interval(value: float | tuple[float, float]) -> tuple[float, float]:
    return (
        (float(value), float(value)) if isinstance(value, int | float) else (float(value[0]), float(value[1]))
    )


def workcell(scenario: Scenario) -> Workcell:
    w = scenario.world
    return Workcell(
        table_center=tuple(w.table.center),
        table_size=tuple(w.table.size),
        table_height=w.table.height,
        bin_position=tuple(w.bin.position),
        bin_size=tuple(w.bin.size),
        bin_wall=w.bin.wall,
        region_x=tuple(w.region.x),
        region_y=tuple(w.region.y),
        max_object_height=w.region.max_height,
    )


def start_episode(scenario: Scenario, seed: int, gui: bool = False) -> Episode:
    """Build everything an episode needs; the tree is set up but not yet ticked."""
    py_trees.blackboard.Blackboard.clear()
    world_seq, robot_seq = np.random.SeedSequence(seed).spawn(2)
    with quiet_stdout():
        client = BulletClient(pb.GUI if gui else pb.DIRECT)
    if gui:
        client.configureDebugVisualizer(pb.COV_ENABLE_GUI, 0)
        client.resetDebugVisualizerCamera(1.8, 40, -35, (0.5, 0.0, 0.1))
    world = build_world(client, scenario, np.random.default_rng(world_seq))
    physics_dt = 1.0 / scenario.sim.physics_hz
    robot = Robot(
        client,
        robot_config(scenario),
        np.random.default_rng(robot_seq),
        base_position=(0.0, 0.0, scenario.world.table.height),
        physics_dt=physics_dt,
        control_dt=1.0 / scenario.sim.control_hz,
    )
    judge = Judge(world, robot.id)
    task = get_task(scenario.task)
    root = task.build(scenario, workcell(scenario))
    tree = py_trees.trees.BehaviourTree(root)
    observer = FailureObserver(clock=lambda: robot.time)
    ledger = TimeLedger(clock=lambda: robot.time)
    tree.visitors += [observer, ledger]
    tree.setup(robot=robot, world_model=known_world(workcell(scenario)))
    steps = scenario.sim.physics_hz // scenario.sim.control_hz
    return Episode(scenario, seed, client, robot, judge, task, tree, observer, steps, ledger)


def run_episode(
    scenario: Scenario,
    variant: str | None = None,
    seed: int | None = None,
    gui: bool = False,
    started: Callable[[Episode], None] | None = None,
) -> dict[str, Any]:
    """Run one episode to its end and return its record (JSON-ready).

    Never raises for what can go wrong inside an episode: a physics blow-up, a
    crash in a skill, an unplaceable world or the budget running out end the
    episode with outcome `error` or `failure` and the reason recorded.
    `started(episode)`, if given, runs once the episode is built, before its first tick
    (a benchmark's look inside: `bench/episode_speed.py` times the physics steps).
    """
    wall_start = time.perf_counter()
    scenario = scenario.with_variant(variant)
    seed = scenario.seed if seed is None else seed
    record: dict[str, Any] = {
        "scenario": scenario.name,
        "source": scenario.summary()["source"],
        "task": scenario.task,
        "variant": variant,
        "seed": seed,
    }
    episode: Episode | None = None
    try:
        episode = start_episode(scenario, seed, gui)
        if started is not None:
            started(episode)
        status = Status.RUNNING
        budget = scenario.budget.robot_time_s
        while status in (Status.RUNNING, Status.INVALID):
            if episode.robot.time >= budget:
                episode.tree.interrupt()
                # What the tree did until then still counts: the objects it cleared, what it found.
                record.update(_evaluated(episode, Status.FAILURE))
                raise _BudgetSpentError(budget)
            status = episode.tick()
            if gui:
                time.sleep(episode.robot.control_dt)
        record.update(_evaluated(episode, status))
    except _BudgetSpentError as exc:
        record.update(outcome="failure", reason=f"budget: {exc}")
    except (PhysicsError, PlacementError) as exc:
        record.update(outcome="error", reason=f"{type(exc).__name__}: {exc}")
    except Exception as exc:  # a crash in a skill must not end the trial set
        record.update(
            outcome="error", reason=f"{type(exc).__name__}: {exc}", traceback=traceback.format_exc()
        )
    finally:
        if episode is not None:
            record["robot_time_s"] = round(episode.robot.time, 4)
            record["tree"] = py_trees.display.unicode_tree(episode.tree.root, show_status=True)
            record["node_failures"] = episode.observer.failures
            episode.ledger.close()
            spent = episode.ledger.report()
            record["robot_time_by_node_s"] = spent["by_node"]
            record["robot_time_by_motion_s"] = spent["by_motion"]
            if "objects" not in record:
                record["objects"] = episode.judge.evaluate()["objects"]
            for obj in record["objects"]:  # what the robot was doing when it fell or broke
                for event in ("toppled", "broken"):
                    at = obj.get(f"{event}_at_s")
                    if at is not None:
                        obj[f"{event}_during"] = episode.observer.doing_at(at)
            episode.client.disconnect()
        else:
            record.setdefault("robot_time_s", 0.0)
        record["wall_time_s"] = round(time.perf_counter() - wall_start, 3)
        py_trees.blackboard.Blackboard.clear()
    return record


def _evaluated(episode: Episode, status: Status) -> dict[str, Any]:
    """The task's verdict on the episode as it stands: outcome, reason and its report."""
    results = _blackboard_results(episode.task.namespace)
    verdict = episode.judge.evaluate()
    verdict["contacts"] = episode.judge.label_contacts(felt_contacts(results))
    believed = [h.as_dict() for h in results.get("hypotheses") or [] if hasattr(h, "as_dict")]
    verdict["hypotheses"] = episode.judge.match_hypotheses(believed)
    outcome, reason, extra = episode.task.evaluate(verdict, results, status)
    if outcome != "success" and not reason:
        reason = episode.observer.reason() or "tree failed"
    return {"outcome": outcome, "reason": reason, **extra}


class _BudgetSpentError(Exception):
    def __init__(self, budget: float) -> None:
        super().__init__(f"robot time budget of {budget:g} s spent")


def felt_contacts(results: dict[str, Any]) -> list[dict]:
    """Every look's contacts (clear_table's final look keeps its own key), in the order felt."""
    felt = [c.as_dict() for key, cs in results.items() if key.endswith("contacts") for c in cs or []]
    return sorted(felt, key=lambda c: c["time_s"])


def _blackboard_results(namespace: str) -> dict[str, Any]:
    """Everything the task's tree wrote under its namespace."""
    storage = py_trees.blackboard.Blackboard.storage
    prefix = namespace.rstrip("/") + "/"
    return {k[len(prefix) :]: v for k, v in storage.items() if k.startswith(prefix)}

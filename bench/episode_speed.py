"""Real-time factor of whole episodes on one core, against bare physics measured in the same run.

Runs one episode (scenario, variant, seed) several times and reports its robot time per
CPU second and per wall second. The machine is shared, so CPU time is the steadier figure.
Each run is a fresh process whose imports, and the robot model's self-collision analysis,
are done before the clock starts (a trial worker pays them once), so no run is warmed by
the one before (a second run of the same seed in one process would find its fits
cached). The baseline, measured between the episodes, is bench/sim_speed.py's bare
`stepSimulation` of the default world: the ratio says how much of the physics' own speed
an episode keeps (the tree, the sensors and the judge cost the rest). The episode's own
physics steps are timed too: with its contacts (objects gripped, carried, pushed) they
cost more than bare physics, and their speed is the most any episode on this machine can
reach. The last line is machine-readable.

    python bench/episode_speed.py [--scenario worlds/scenarios/three_objects.yaml]
        [--variant haptic] [--seed 11] [--runs 3]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import statistics
import time

from bench.sim_speed import bare
from skills.motion.collision import CollisionModel
from tasks.episode import run_episode
from tasks.registry import get_task
from worlds.scenario import load_scenario


def _timed_episode(scenario_path: str, variant: str, seed: int) -> tuple[str, float, float, float, float]:
    """In a fresh process: (outcome, robot time, CPU s, wall s, CPU s in its own physics steps)
    of one episode, imports excluded."""
    scenario = load_scenario(scenario_path)
    get_task(scenario.task)  # imports the task's modules
    CollisionModel()  # the robot model's self-collision analysis (0.3 s), cached per process
    physics = [0.0]

    def time_the_steps(episode) -> None:
        step = episode.client.stepSimulation

        def timed_step() -> None:
            start = time.process_time()
            step()
            physics[0] += time.process_time() - start

        episode.client.stepSimulation = timed_step  # the instance's own, ahead of BulletClient's lookup

    wall, cpu = time.perf_counter(), time.process_time()
    record = run_episode(scenario, variant=variant, seed=seed, started=time_the_steps)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    return record["outcome"], record["robot_time_s"], cpu, wall, physics[0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="worlds/scenarios/three_objects.yaml")
    parser.add_argument("--variant", default="haptic")
    parser.add_argument("--seed", type=int, default=11)
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args()
    cpu_rtf, wall_rtf, cpu_s, physics_rtf, own_rtf = [], [], [], [], []
    context = mp.get_context("spawn")
    for run in range(args.runs):
        with context.Pool(1) as pool:
            outcome, robot, cpu, wall, physics = pool.apply(
                _timed_episode, (args.scenario, args.variant, args.seed)
            )
        physics_rtf.append(bare(10.0)[1])
        print(
            f"run {run + 1}: {outcome}, {robot:.1f} s robot time in {cpu:.2f} s CPU"
            f" ({robot / cpu:.1f}x), {wall:.2f} s wall ({robot / wall:.1f}x);"
            f" its physics steps {physics:.2f} s CPU ({robot / physics:.1f}x);"
            f" bare physics {physics_rtf[-1]:.1f}x CPU"
        )
        cpu_rtf.append(robot / cpu)
        wall_rtf.append(robot / wall)
        cpu_s.append(cpu)
        own_rtf.append(robot / physics)
    rtf, rtf_wall = statistics.median(cpu_rtf), statistics.median(wall_rtf)
    cpu, base, own = statistics.median(cpu_s), statistics.median(physics_rtf), statistics.median(own_rtf)
    print(f"median of {args.runs} runs, {args.scenario} {args.variant} seed {args.seed}:")
    print(
        f"  {cpu:.2f} s CPU per episode, {rtf:.1f}x real time by CPU ({rtf_wall:.1f}x by wall);"
        f" bare physics {base:.1f}x; the episode keeps {rtf / base:.0%}"
    )
    # The episode's own stepSimulation calls (its contacts, the objects held and carried) are the
    # ceiling no change to the tree, the sensors or the judge can lift.
    print(f"  its own physics steps alone: {own:.1f}x real time; they take {rtf / own:.0%} of its CPU")
    print(
        f"episode_cpu_s={cpu:.2f} cpu_rtf={rtf:.1f} wall_rtf={rtf_wall:.1f} physics_cpu_rtf={base:.1f}"
        f" own_physics_cpu_rtf={own:.1f}"
    )


if __name__ == "__main__":
    main()

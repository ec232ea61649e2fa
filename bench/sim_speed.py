"""Real-time factor of the default scenario's physics with all sensing on, on one core.

Each run builds the default scenario's world and robot, sends the arm along a
slow sweep, and steps the simulation for SECONDS simulated seconds exactly as an
episode does (guards every control period; pads, taxels, F/T and the judge every
physics step). The baseline, measured in the same run, steps the same world with
bare `stepSimulation` and motor commands only: the ratio is what sensing costs.
Prints the median of several runs, by wall clock and by this process's CPU time (the
machine is shared: CPU time is the steadier figure); the last line is machine-readable.

    python bench/sim_speed.py [--runs 5] [--seconds 10]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from skills.motion.timing import time_path
from tasks.episode import start_episode
from worlds.scenario import default_scenario_path, load_scenario


def _episode_with_motion(seconds: float):
    scenario = load_scenario(default_scenario_path())
    episode = start_episode(scenario, scenario.seed)
    q0 = episode.robot.commanded_q
    target = q0 + np.array([0.6, 0.3, -0.3, 0.2, 0.2, 0.2])
    episode.robot.execute(time_path(np.vstack([q0, target]), speed_scale=0.1))
    return episode, round(seconds * scenario.sim.physics_hz)


def sensed(seconds: float) -> tuple[float, float]:
    """Simulated seconds per wall second and per CPU second, stepping like an episode (no tree)."""
    episode, steps = _episode_with_motion(seconds)
    robot, judge, client = episode.robot, episode.judge, episode.client
    per = episode.steps_per_control
    start, cpu = time.perf_counter(), time.process_time()
    for k in range(steps):
        if k % per == 0:
            robot.control_update()
            judge.control_update(robot.time)
        robot.pre_step()
        client.stepSimulation()
        robot.post_step()
        judge.post_step(robot.time)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    client.disconnect()
    return seconds / wall, seconds / cpu


def bare(seconds: float) -> tuple[float, float]:
    """The same world and motion with nothing sensed: the physics alone (wall, CPU)."""
    episode, steps = _episode_with_motion(seconds)
    robot, client = episode.robot, episode.client
    start, cpu = time.perf_counter(), time.process_time()
    for _ in range(steps):
        robot.pre_step()
        client.stepSimulation()
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    client.disconnect()
    return seconds / wall, seconds / cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--seconds", type=float, default=10.0)
    args = parser.parse_args()
    with_sensing, physics_only = [], []
    for run in range(args.runs):
        with_sensing.append(sensed(args.seconds))
        physics_only.append(bare(args.seconds))
        (sw, sc), (bw, bc) = with_sensing[-1], physics_only[-1]
        print(
            f"run {run + 1}: sensed {sw:.1f}x real time (CPU {sc:.1f}x),"
            f" physics only {bw:.1f}x (CPU {bc:.1f}x)"
        )
    rtf, base = (statistics.median(r[0] for r in runs) for runs in (with_sensing, physics_only))
    rtf_cpu, base_cpu = (statistics.median(r[1] for r in runs) for runs in (with_sensing, physics_only))
    print(f"median over {args.runs} runs of {args.seconds:g} simulated s at 240 Hz, one core:")
    print(
        f"  all sensing on: {rtf:.1f}x real time; physics only: {base:.1f}x; sensing keeps {rtf / base:.0%}"
    )
    print(
        f"  by CPU time: all sensing on {rtf_cpu:.1f}x; physics only {base_cpu:.1f}x;"
        f" sensing keeps {rtf_cpu / base_cpu:.0%}"
    )
    print(
        f"rtf_median={rtf:.1f} physics_only_rtf_median={base:.1f} ratio={rtf / base:.2f}"
        f" cpu_rtf_median={rtf_cpu:.1f} cpu_physics_only_rtf_median={base_cpu:.1f}"
        f" cpu_ratio={rtf_cpu / base_cpu:.2f}"
    )


if __name__ == "__main__":
    main()

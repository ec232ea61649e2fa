"""Real-time factor of whole episodes on one core, against bare physics measured in the same run.

Runs one episode (scenario, variant, seed) several times in this process and reports its
robot time per CPU second and per wall second. The machine is shared, so CPU time is the
steadier figure. The baseline, measured between the episodes, is bench/sim_speed.py's bare
`stepSimulation` of the default world: the ratio says how much of the physics' own speed an
episode keeps (the tree, the sensors, the judge cost the rest). The first episode also pays
the imports a trial worker pays once; it is reported but left out of the median when there
are more than two runs. The last line is machine-readable.

    python bench/episode_speed.py [--scenario worlds/scenarios/three_objects.yaml]
        [--variant haptic] [--seed 11] [--runs 3]
"""

from __future__ import annotations

import argparse
import statistics
import time

from bench.sim_speed import bare
from tasks.episode import run_episode
from worlds.scenario import load_scenario


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="worlds/scenarios/three_objects.yaml")
    parser.add_argument("--variant", default="haptic")
    parser.add_argument("--seed", type=int, default=11)
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    cpu_rtf, wall_rtf, cpu_s, physics_rtf = [], [], [], []
    for run in range(args.runs):
        wall, cpu = time.perf_counter(), time.process_time()
        record = run_episode(scenario, variant=args.variant, seed=args.seed)
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        robot = record["robot_time_s"]
        physics_rtf.append(bare(10.0)[1])
        print(
            f"run {run + 1}: {record['outcome']}, {robot:.1f} s robot time in {cpu:.2f} s CPU"
            f" ({robot / cpu:.1f}x), {wall:.2f} s wall ({robot / wall:.1f}x);"
            f" bare physics {physics_rtf[-1]:.1f}x CPU"
        )
        cpu_rtf.append(robot / cpu)
        wall_rtf.append(robot / wall)
        cpu_s.append(cpu)
    kept = slice(1, None) if args.runs > 2 else slice(None)
    rtf, rtf_wall = statistics.median(cpu_rtf[kept]), statistics.median(wall_rtf[kept])
    cpu, base = statistics.median(cpu_s[kept]), statistics.median(physics_rtf)
    first = 2 if args.runs > 2 else 1
    print(f"median of runs {first}-{args.runs}, {args.scenario} {args.variant} seed {args.seed}:")
    print(
        f"  {cpu:.2f} s CPU per episode, {rtf:.1f}x real time by CPU ({rtf_wall:.1f}x by wall);"
        f" bare physics {base:.1f}x; the episode keeps {rtf / base:.0%}"
    )
    print(f"episode_cpu_s={cpu:.2f} cpu_rtf={rtf:.1f} wall_rtf={rtf_wall:.1f} physics_cpu_rtf={base:.1f}")


if __name__ == "__main__":
    main()

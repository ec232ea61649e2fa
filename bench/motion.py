"""Motion benchmark: plan, time and re-check N seeded random moves in the default workcell.

Run from the repository root: ``python bench/motion.py`` (``--n``, ``--seed``,
``--runs``). Problems: tool positions above the table region (x 0.45..1.0, y
-0.45..0.45, z 0.1..0.5), pointing down with a random yaw, solved by IK to a
collision-free branch, among the table, the bin and a few seeded boxes. Every returned
path is re-checked independently at <= 1 cm of tool travel, and so is the timed
trajectory (the Ruckig corners) at <= 1 cm. Prints a summary and, last, one
machine-readable line.
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import time

import numpy as np
import pybullet as pb
from pybullet_utils.bullet_client import BulletClient

from robots.kinematics import ik, tool_pose
from robots.model import ARM_JOINTS, HOME, LOWER_LIMIT, UPPER_LIMIT
from robots.quiet import quiet_stdout
from robots.urdf import URDF_PATH
from skills.motion.collision import MAX_GRIPPER_WIDTH, CollisionModel
from skills.motion.obstacles import BoxObstacle, default_workcell
from skills.motion.planner import plan
from skills.motion.timing import time_optimal_duration, time_path

REGION = ((0.45, 1.0), (-0.45, 0.45), (0.1, 0.5))


def _down(x: float, y: float, z: float, yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    pose = np.eye(4)
    pose[:3, :3] = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ np.diag([1.0, -1.0, -1.0])
    pose[:3, 3] = (x, y, z)
    return pose


def workcell(rng: np.random.Generator, boxes: int = 3) -> list[BoxObstacle]:
    """The default table and bin plus a few boxes standing on the table region."""
    obstacles = default_workcell()
    for k in range(boxes):
        size = (rng.uniform(0.05, 0.15), rng.uniform(0.05, 0.3), rng.uniform(0.1, 0.4))
        center = (rng.uniform(*REGION[0]), rng.uniform(*REGION[1]), size[2] / 2)
        obstacles.append(BoxObstacle(f"box_{k}", center, size, float(rng.uniform(-np.pi, np.pi))))
    return obstacles


def _random_config(model: CollisionModel, rng: np.random.Generator, near: np.ndarray) -> np.ndarray | None:
    x, y, z = (rng.uniform(*r) for r in REGION)
    for q in ik(_down(x, y, z, rng.uniform(-np.pi, np.pi)), near):
        if model.is_valid(q):
            return q
    return None


def problems(model: CollisionModel, rng: np.random.Generator, n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """n pairs of collision-free configurations with the tool above the table, pointing down."""
    out = []
    while len(out) < n:
        a = _random_config(model, rng, np.array(HOME))
        b = _random_config(model, rng, a) if a is not None else None
        if b is not None:
            out.append((a, b))
    return out


def _tool_resampled(path: np.ndarray, step_m: float) -> np.ndarray:
    """The path resampled so the tool moves at most step_m between rows (measured by FK)."""
    rows = [path[0]]
    for a, b in itertools.pairwise(path):
        fine = a + np.linspace(0.0, 1.0, 60)[:, None] * (b - a)
        tips = np.array([tool_pose(q)[:3, 3] for q in fine])
        travel = float(np.max(np.linalg.norm(np.diff(tips, axis=0), axis=1))) * (len(fine) - 1)
        n = max(1, int(np.ceil(1.5 * travel / step_m)))  # 1.5: the fine polyline under-reads arcs
        rows += list(a + np.linspace(0.0, 1.0, n + 1)[1:, None] * (b - a))
    return np.array(rows)


def _trajectory_valid(model: CollisionModel, path: np.ndarray, step_m: float = 0.01) -> bool:
    traj = time_path(path)
    times = np.arange(0.0, traj.duration + 0.004, 0.004)
    positions, _ = traj.sample_many(times)
    tips = np.array([tool_pose(q)[:3, 3] for q in positions])
    while len(tips) > 1 and np.max(np.linalg.norm(np.diff(tips, axis=0), axis=1)) > step_m:
        times = np.linspace(0.0, traj.duration, 2 * len(times))
        positions, _ = traj.sample_many(times)
        tips = np.array([tool_pose(q)[:3, 3] for q in positions])
    return model.first_invalid(positions) is None


def run_plans(model: CollisionModel, pairs: list[tuple[np.ndarray, np.ndarray]]) -> list:
    return [plan(model, a, b, seed=k) for k, (a, b) in enumerate(pairs)]


def _pybullet_check_time(obstacles: list[BoxObstacle], model: CollisionModel, qs: np.ndarray) -> float:
    """Seconds per configuration for the same check done with getClosestPoints."""
    with quiet_stdout():
        client = BulletClient(pb.DIRECT)
    robot = client.loadURDF(str(URDF_PATH), useFixedBase=True)
    joints, links = {}, {}
    for index in range(client.getNumJoints(robot)):
        info = client.getJointInfo(robot, index)
        joints[info[1].decode()] = index
        links[info[12].decode()] = index
    bodies = []
    for o in obstacles:
        shape = client.createCollisionShape(pb.GEOM_BOX, halfExtents=[s / 2 for s in o.size])
        orn = client.getQuaternionFromEuler((0, 0, o.yaw))
        bodies.append(client.createMultiBody(0, shape, basePosition=o.center, baseOrientation=orn))
    names = set(model.part_names)
    pairs = [
        (links[a], links[b])
        for a, b in itertools.combinations(sorted(names - {"base_link"}), 2)
        if (a, b) not in model.excluded_pairs
    ]
    start = time.perf_counter()
    for q in qs:
        for k, name in enumerate(ARM_JOINTS):
            client.resetJointState(robot, joints[name], q[k])
        # one query per obstacle (the base standing on the table filtered out), one per self pair
        hit = any(p[3] != -1 for body in bodies for p in client.getClosestPoints(robot, body, 0.0))
        hit = hit or any(
            client.getClosestPoints(robot, robot, 0.0, linkIndexA=a, linkIndexB=b) for a, b in pairs
        )
    elapsed = (time.perf_counter() - start) / len(qs)
    client.disconnect()
    return elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=100, help="problems (at least 100 for the issue's figures)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--runs", type=int, default=3, help="planning runs; figures are their medians")
    parser.add_argument("--boxes", type=int, default=3, help="seeded box obstacles on the table")
    args = parser.parse_args()
    wall0 = time.perf_counter()

    rng = np.random.default_rng(args.seed)
    obstacles = workcell(rng, args.boxes)
    model = CollisionModel(obstacles)
    pairs = problems(model, rng, args.n)
    print(f"workcell: {', '.join(o.name for o in obstacles)}; {len(pairs)} problems (seed {args.seed})")

    medians, p95s, ompl_medians, first, repeatable = [], [], [], None, True
    for run in range(args.runs):
        results = run_plans(model, pairs)
        times_ms = [r.plan_time_s * 1e3 for r in results]
        ompl_ms = [r.plan_time_s * 1e3 for r in results if r.ok and not r.straight]
        medians.append(statistics.median(times_ms))
        p95s.append(float(np.percentile(times_ms, 95)))
        ompl_medians.append(statistics.median(ompl_ms) if ompl_ms else float("nan"))
        if first is None:
            first = results
        else:
            repeatable &= all(
                (r.path is None) == (f.path is None) and (r.path is None or np.array_equal(r.path, f.path))
                for r, f in zip(results, first, strict=True)
            )
        print(
            f"run {run + 1}: plan ms median {medians[-1]:.1f}, p95 {p95s[-1]:.1f}, max {max(times_ms):.1f}; "
            f"OMPL-planned only: median {ompl_medians[-1]:.1f}"
        )
    results = first
    solved = [(pair, r) for pair, r in zip(pairs, results, strict=True) if r.ok]
    straight = sum(r.straight for _, r in solved)
    failures = [r.reason for r in results if not r.ok]

    dense_valid = sum(model.first_invalid(_tool_resampled(r.path, 0.01)) is None for _, r in solved)
    trajectory_valid = sum(_trajectory_valid(model, r.path) for _, r in solved)

    timing_ms, ratios = [], []
    for (a, b), r in solved:
        samples = []
        for _ in range(5):
            t = time.perf_counter()
            traj = time_path(r.path)
            samples.append((time.perf_counter() - t) * 1e3)
        timing_ms.append(statistics.median(samples))
        ratios.append(traj.duration / time_optimal_duration(a, b))

    poses = [tool_pose(a) for a, _ in pairs] * max(1, 2000 // len(pairs))
    ik_rates = []
    for _ in range(3):
        t = time.perf_counter()
        for pose in poses:
            ik(pose, HOME)
        ik_rates.append(len(poses) / (time.perf_counter() - t))
    ik_per_s = statistics.median(ik_rates)

    check_q = np.array([q for pair in pairs for q in pair])[:200]
    t = time.perf_counter()
    for q in check_q:
        model.is_valid(q)
    fcl_us = (time.perf_counter() - t) / len(check_q) * 1e6
    random_q = np.random.default_rng(args.seed + 1).uniform(LOWER_LIMIT, UPPER_LIMIT, (200, 6))
    t = time.perf_counter()
    for q in random_q:
        model.is_valid(q, MAX_GRIPPER_WIDTH)
    fcl_random_us = (time.perf_counter() - t) / len(random_q) * 1e6
    pybullet_us = _pybullet_check_time(obstacles, model, check_q) * 1e6

    print(f"solved {len(solved)}/{len(pairs)} ({straight} by the straight segment, no OMPL)")
    print(f"same paths in every run (seeded): {'yes' if repeatable else 'no'}")
    for reason in sorted(set(failures)):
        print(f"  failed x{failures.count(reason)}: {reason}")
    print(f"dense re-check (<= 1 cm tool travel, independent): {dense_valid}/{len(solved)} paths valid")
    print(f"timed trajectories re-checked at <= 1 cm: {trajectory_valid}/{len(solved)} valid")
    print(
        f"ruckig timing ms: median {statistics.median(timing_ms):.3f}, p95 {np.percentile(timing_ms, 95):.3f}"
    )
    print(f"trajectory duration / time-optimal straight joint move: mean {np.mean(ratios):.2f}")
    print(f"IK (all branches) solves per second: {ik_per_s:.0f}")
    print(
        f"collision check per configuration: fcl {fcl_us:.0f} us (free, problem ends), "
        f"{fcl_random_us:.0f} us (random q); pybullet getClosestPoints {pybullet_us:.0f} us: "
        f"{pybullet_us / fcl_us:.1f}x slower"
    )
    print(f"checks per plan: median {statistics.median(r.checks for r in results):.0f}")
    print(f"benchmark wall time {time.perf_counter() - wall0:.1f} s")
    print(
        f"plan_ms_median={statistics.median(medians):.1f} plan_ms_p95={statistics.median(p95s):.1f} "
        f"solved={len(solved)}/{len(pairs)} dense_valid={dense_valid}/{len(solved)} "
        f"time_ms_median={statistics.median(timing_ms):.3f} duration_ratio_mean={np.mean(ratios):.2f} "
        f"ik_per_s={ik_per_s:.0f}"
    )


if __name__ == "__main__":
    main()

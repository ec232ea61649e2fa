"""Grasp-and-place success of the two variants on one object, given a localization error.

Isolates the grasp skills from exploration: each episode stands one object (a can,
a box at a random yaw, a light tall bottle or a 15 N glass, in turn) where the
seed puts it, hands the robot the truth moved by a random error of `--error-cm`
(standard deviation per axis; the height is given exactly), and runs Calibrate Skin
-> Grasp -> Object Held? -> Place In Bin. Like a test, the bench reads the world to
set up and to score; the skills never do.

    python bench/grasp_bench.py --episodes 20 --error-cm 1.5
"""

from __future__ import annotations

import argparse
import collections
import math
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import py_trees
from py_trees.common import Access, Status

from skills.calibrate import CalibrateSkin
from skills.grasp import grasp_sequence
from skills.grasp_plan import GraspParams, ObjectEstimate
from skills.place import PlaceParams, place_sequence
from skills.verify import VerifyGrasp
from tasks.episode import start_episode, workcell
from tasks.registry import task_names
from worlds.scenario import load_scenario

CORRECTIONS = (
    "descent correction",
    "re-centre",
    "lateral re-centre",
    "top felt on the pads",
    "height search",
    "set down what the last grip held",
)
OBJECTS = (
    "{name: can, shape: cylinder, radius: 0.035, height: 0.20, mass: 0.3}",
    "{name: box, shape: box, size: [0.06, 0.06, 0.18], mass: 0.25}",
    "{name: bottle, shape: cylinder, radius: 0.03, height: 0.25, mass: 0.1}",
    "{name: glass, shape: cylinder, radius: 0.03, height: 0.15, mass: 0.2, fragile: {break_force_n: 15}}",
)


def episode(folder: Path, k: int, haptic: bool, error_m: float) -> dict:
    path = folder / f"bench_{k % len(OBJECTS)}.yaml"
    path.write_text(
        f"name: bench\ntask: skin_check\nseed: {k}\nworld:\n  objects:\n    - {OBJECTS[k % len(OBJECTS)]}\n"
    )
    scenario = load_scenario(path, tasks=task_names())
    wall = time.perf_counter()
    ep = start_episode(scenario, 1000 + k)
    try:
        cell = workcell(scenario)
        obj = ep.judge.world.objects[0]
        rng = np.random.default_rng(k)
        x, y, _ = obj.initial_position
        dx, dy = rng.normal(0.0, error_m, 2)
        estimate = ObjectEstimate(
            obj.name, (x + dx, y + dy), obj.footprint, obj.initial_yaw, obj.height, obj.shape == "cylinder"
        )
        bb = py_trees.blackboard.Client(name="bench")
        for key, value in (("/grasp/target", estimate), ("/grasp/hypotheses", [estimate])):
            bb.register_key(key, Access.WRITE)
            bb.set(key, value)
        params = GraspParams(haptic_feedback=haptic)
        pick = py_trees.composites.Sequence(
            "Pick And Place",
            memory=True,
            children=[
                grasp_sequence(cell, params),
                VerifyGrasp(),
                place_sequence(cell, params, PlaceParams()),
            ],
        )
        root = py_trees.composites.Sequence("Bench", memory=True, children=[CalibrateSkin(), pick])
        ep.tree = py_trees.trees.BehaviourTree(root)
        ep.tree.visitors.append(ep.observer)
        ep.tree.setup(robot=ep.robot)
        status = Status.RUNNING
        while status in (Status.RUNNING, Status.INVALID) and ep.robot.time < 60.0:
            status = ep.tick()
        report = ep.judge.evaluate()["objects"][0]
        log = py_trees.blackboard.Blackboard.storage.get("/grasp/log")
        events = [e["event"] for e in (log.events if log else [])]
        return {
            "object": obj.name,
            "error_m": math.hypot(dx, dy),
            "in_bin": report["in_bin"],
            "broken": report["broken"],
            "toppled": report["toppled"],
            "reason": ep.observer.reason() if status != Status.SUCCESS else "",
            "robot_time_s": ep.robot.time,
            "wall_time_s": time.perf_counter() - wall,
            "events": events,
        }
    finally:
        ep.client.disconnect()
        py_trees.blackboard.Blackboard.clear()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20, help="per variant")
    parser.add_argument("--error-cm", type=float, default=1.5)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        for haptic in (True, False):
            rows = [episode(Path(folder), k, haptic, args.error_cm / 100) for k in range(args.episodes)]
            binned = sum(r["in_bin"] for r in rows)
            fragile = [r for r in rows if r["object"] == "glass"]
            name = "haptic" if haptic else "blind"
            broken = sum(r["broken"] for r in fragile)
            toppled = sum(r["toppled"] for r in rows)
            per_pick = statistics.median(r["robot_time_s"] for r in rows)
            speed = sum(r["robot_time_s"] for r in rows) / sum(r["wall_time_s"] for r in rows)
            print(
                f"{name:>6}: in bin {binned}/{len(rows)}, glass broken {broken}/{len(fragile)}, "
                f"toppled {toppled}, robot time per pick {per_pick:.1f} s (median), x real time {speed:.1f}"
            )
            touched = collections.Counter(e for r in rows for e in r["events"] if e in CORRECTIONS)
            if touched:
                print("        " + ", ".join(f"{what} x{n}" for what, n in sorted(touched.items())))
            for r in rows:
                if not r["in_bin"] or r["broken"]:
                    why = r["reason"] or "not in bin"
                    print(f"        {r['object']:>6} off {100 * r['error_m']:.1f} cm: {why}")


if __name__ == "__main__":
    main()

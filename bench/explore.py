"""Explore benchmark: whole-body vs end-effector-only search, on the same seeded tables.

Run from the repository root: ``python bench/explore.py`` (``--episodes`` 10, ``--seed``,
``--workers``, ``--scenario``). Each seed runs the explore_table task twice: whole-body
(the cane sweeps the table, then cane-tip passes look into its shadows) and the
scenario's ``ee_only`` variant (the gripper alone sweeps straight guarded lines, no arm
pad); both then localize every hypothesis the same way. Prints per variant the objects found, false positives,
toppled/pushed objects, the median position, size, yaw and height errors of the
found ones (the judge's matching), the median robot time of the whole task and of
its searching part (the sweeps), and the ratio of end-effector to whole-body search
time (median over seeds). ``--clustering N`` also compares DBSCAN and mean-shift on
the contacts of N sweeps (the measurement behind `ClusterParams.method`). Last, one
machine-readable line:

    found=28/30 pos_err_median_m=0.003 size_err_median=0.02 robot_time_median_s=180 ee_only_ratio=1.4
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

DEFAULT_SCENARIO = Path(__file__).resolve().parents[1] / "worlds" / "scenarios" / "explore.yaml"
SEARCH_PHASES = ("sweep", "shadow sweep")


def _episode(args: tuple[str, str | None, int]) -> dict:
    from tasks.episode import run_episode
    from worlds.scenario import load_scenario

    path, variant, seed = args
    record = run_episode(load_scenario(path), variant=variant, seed=seed)
    keep = (
        "outcome",
        "reason",
        "robot_time_s",
        "wall_time_s",
        "phases_s",
        "objects",
        "explore",
        "false_positives",
    )
    return {"variant": variant, "seed": seed, **{k: record.get(k) for k in keep}}


def _median(values: list[float]) -> float | None:
    return float(statistics.median(values)) if values else None


def _summary(records: list[dict]) -> dict:
    found = total = false_pos = toppled = pushed = 0
    errors: dict[str, list[float]] = {
        "position_error_m": [],
        "size_error": [],
        "yaw_error_deg": [],
        "height_error_m": [],
    }
    times, search = [], []
    for r in records:
        for obj in r.get("objects") or []:
            total += 1
            toppled += bool(obj.get("toppled"))
            pushed += obj.get("max_moved_m", 0.0) > 0.02
            match = obj.get("match") or {}
            if match.get("found"):
                found += 1
                for key, values in errors.items():
                    if match.get(key) is not None:
                        values.append(match[key])
        false_pos += len(r.get("false_positives") or [])
        times.append(r["robot_time_s"])
        phases = r.get("phases_s") or {}
        search.append(sum(phases.get(p, 0.0) for p in SEARCH_PHASES))
    return {
        "found": found,
        "total": total,
        "false_positives": false_pos,
        "toppled": toppled,
        "pushed": pushed,
        **{f"{k}_median": _median(v) for k, v in errors.items()},
        "robot_time_median_s": _median(times),
        "search_time_median_s": _median(search),
        "search_times": search,
    }


def _print(name: str, s: dict) -> None:
    def fmt(value: float | None, scale: float = 1.0, unit: str = "", digits: int = 1) -> str:
        return "-" if value is None else f"{value * scale:.{digits}f}{unit}"

    print(
        f"{name:>10}: found {s['found']}/{s['total']}, false positives {s['false_positives']}, "
        f"toppled {s['toppled']}, pushed >2 cm {s['pushed']}; medians: position "
        f"{fmt(s['position_error_m_median'], 1000, ' mm')}, "
        f"size {fmt(s['size_error_median'], 100, ' %')}, "
        f"yaw {fmt(s['yaw_error_deg_median'], 1, ' deg')}, "
        f"height {fmt(s['height_error_m_median'], 1000, ' mm')}; "
        f"robot time {fmt(s['robot_time_median_s'], 1, ' s', 0)} "
        f"(searching {fmt(s['search_time_median_s'], 1, ' s', 0)})"
    )


def compare_clustering(path: str, seeds: list[int]) -> None:
    """DBSCAN vs mean-shift on the contacts and coverage of whole-table sweeps (skin_check trees)."""
    import py_trees
    from py_trees.common import Status

    from skills.clustering import ClusterParams, cluster_contacts
    from tasks.episode import start_episode
    from worlds.scenario import load_scenario

    scenario = load_scenario(path)
    runs = []
    for seed in seeds:
        sc = scenario.model_copy(update={"task": "skin_check"})
        episode = start_episode(sc, seed)
        status = Status.RUNNING
        while status in (Status.RUNNING, Status.INVALID) and episode.robot.time < sc.budget.robot_time_s:
            status = episode.tick()
        storage = py_trees.blackboard.Blackboard.storage
        sweep = next(b for b in episode.tree.root.iterate() if type(b).__name__ == "SweepTable")
        coverage = sweep.coverage
        truth = [np.array(o.initial_position[:2]) for o in episode.judge.world.objects]
        runs.append((list(storage.get("/skin_check/contacts", [])), coverage, truth))
        episode.client.disconnect()
        py_trees.blackboard.Blackboard.clear()
    print(f"clustering the contacts of {len(runs)} sweeps (a hypothesis within 10 cm of an object finds it):")
    for method in ("dbscan", "meanshift"):
        params = ClusterParams(method=method)
        found = total = false_pos = 0
        errors: list[float] = []
        t0 = time.perf_counter()
        for contacts, coverage, truth in runs:
            cells = np.stack([coverage.x, coverage.y], axis=1)
            hypotheses, _ = cluster_contacts(contacts, cells, coverage.free, params)
            used = set()
            for xy in truth:
                total += 1
                d = [math.dist(h.position, xy) for h in hypotheses]
                if d and min(d) < 0.1:
                    found += 1
                    errors.append(min(d))
                    used.add(int(np.argmin(d)))
            false_pos += len(hypotheses) - len(used)
        wall = time.perf_counter() - t0
        print(
            f"  {method:>9}: found {found}/{total}, false positives {false_pos}, "
            f"median centre error {1000 * (statistics.median(errors) if errors else float('nan')):.0f} mm, "
            f"{1000 * wall / max(len(runs), 1):.0f} ms per table"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=None, help="first seed (default: the scenario's)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--scenario", default=str(DEFAULT_SCENARIO))
    parser.add_argument(
        "--clustering", type=int, default=0, help="also compare DBSCAN and mean-shift on N sweeps"
    )
    args = parser.parse_args()

    from worlds.scenario import load_scenario

    first = load_scenario(args.scenario).seed if args.seed is None else args.seed
    seeds = list(range(first, first + args.episodes))
    jobs = [(args.scenario, variant, seed) for seed in seeds for variant in (None, "ee_only")]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        records = list(pool.map(_episode, jobs))
    wall = time.perf_counter() - t0
    whole = [r for r in records if r["variant"] is None]
    ee = [r for r in records if r["variant"] == "ee_only"]
    for r in sorted(records, key=lambda r: (r["seed"], r["variant"] or "")):
        phases = ", ".join(f"{k} {v:.0f}" for k, v in (r.get("phases_s") or {}).items())
        print(f"seed {r['seed']} {r['variant'] or 'whole_body':>10}: {r['outcome']} {r['reason'] or ''} "
              f"[{r['robot_time_s']:.0f} s robot: {phases}]")  # fmt: skip
    s_whole, s_ee = _summary(whole), _summary(ee)
    _print("whole_body", s_whole)
    _print("ee_only", s_ee)
    ratios = [e / w for w, e in zip(s_whole["search_times"], s_ee["search_times"], strict=True) if w > 0]
    total_ratios = [e["robot_time_s"] / w["robot_time_s"] for w, e in zip(whole, ee, strict=True)]
    ratio = _median(ratios)
    print(
        f"end-effector / whole-body search time: median ratio {ratio:.2f} over {len(ratios)} seeds "
        f"(whole task {_median(total_ratios):.2f}); {len(records)} episodes in {wall:.0f} s wall"
    )
    if args.clustering:
        compare_clustering(args.scenario, seeds[: args.clustering])

    def num(value: float | None, digits: int) -> str:
        return "nan" if value is None else f"{value:.{digits}f}"

    print(
        f"found={s_whole['found']}/{s_whole['total']} "
        f"pos_err_median_m={num(s_whole['position_error_m_median'], 4)} "
        f"size_err_median={num(s_whole['size_error_median'], 3)} "
        f"robot_time_median_s={num(s_whole['robot_time_median_s'], 0)} ee_only_ratio={num(ratio, 2)}"
    )


if __name__ == "__main__":
    main()

"""Trials benchmark: haptic vs blind clear_table, success and time, and how long the set takes.

Run from the repository root: ``python bench/trials.py`` (``--episodes`` 50 per variant,
``--workers`` 2, ``--scenario`` three_objects.yaml, ``--out`` a folder, default a
temporary one). It runs `main.py trials` (the same `tasks.trials.run_trials`) and
prints, per variant: objects binned with the 95 % Wilson interval, grasp success per
attempt, the median robot time per binned object, fragile objects broken, objects
toppled, and the median real-time factor of an episode (robot time / its wall time in
its worker); then the elapsed wall time of the whole set, and the haptic / blind ratio
of robot time per object (the seed: blind only 6.5 % faster), and per variant where the
robot time went (the mean per episode by node and by motion, as in summary.md). Last, one
machine-readable line:

    haptic_success=0.95 haptic_s_per_object=58 blind_success=0.80 blind_s_per_object=61 \
    set_minutes=14.2 x_real_time=21

(one line; broken here)
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

DEFAULT_SCENARIO = Path(__file__).resolve().parents[1] / "worlds" / "scenarios" / "three_objects.yaml"


def _pct(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:.1f} %"


def _num(value: float | None, digits: int = 1) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def _spent(seconds: dict[str, float] | None, top: int = 6) -> str:
    """The largest entries of a summary's time ledger: "Localize 122.6 s, Sweep 91.4 s, ..."."""
    return ", ".join(f"{what} {t:.1f} s" for what, t in list((seconds or {}).items())[:top]) or "-"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--scenario", default=str(DEFAULT_SCENARIO))
    parser.add_argument("--seed", type=int, default=None)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()

    from tasks.trials import run_trials

    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="bench_trials_"))
    start = time.perf_counter()
    result = run_trials(args.scenario, args.episodes, out, workers=args.workers, seed=args.seed)
    elapsed = time.perf_counter() - start
    variants = result.summary["variants"]
    factors: dict[str, float] = {}
    for name, v in variants.items():
        records = [r for r in result.records if (r.get("variant") or "base") == name]
        rtf = [r["robot_time_s"] / r["wall_time_s"] for r in records if r.get("wall_time_s")]
        factors[name] = statistics.median(rtf) if rtf else float("nan")
        ci = v["success_ci95"] or [float("nan")] * 2
        per_object = v["robot_time_per_object_s"]
        print(
            f"{name:>7}: binned {v['objects_in_bin']}/{v['objects']} = {_pct(v['success_rate'])} "
            f"[{100 * ci[0]:.1f}, {100 * ci[1]:.1f}]; grasp success {_pct(v['grasp_success_rate'])}; "
            f"robot time per object {_num(per_object)} s (median); fragile broken "
            f"{v['fragile_broken']}/{v['fragile_objects']}; toppled {v['toppled']}; "
            f"episode {factors[name]:.1f}x real time (median, one worker each)"
        )
    for name, v in variants.items():
        print(f"{name:>7}: robot time per episode (mean) by node: {_spent(v.get('robot_time_by_node_s'))}")
        print(f"{'':>7}  by motion: {_spent(v.get('robot_time_by_motion_s'))}")
    print(
        f"{len(result.records)} episodes on {args.workers} workers in {elapsed / 60:.1f} min "
        f"(wrote {out}/summary.md)"
    )
    haptic, blind = variants.get("haptic"), variants.get("blind")
    if haptic and blind and haptic["robot_time_per_object_s"] and blind["robot_time_per_object_s"]:
        ratio = haptic["robot_time_per_object_s"] / blind["robot_time_per_object_s"]
        print(f"haptic / blind robot time per object: {ratio:.2f}")
    fields = []
    for name in ("haptic", "blind"):
        if name in variants:
            v = variants[name]
            fields += [
                f"{name}_success={_num(v['success_rate'], 3)}",
                f"{name}_s_per_object={_num(v['robot_time_per_object_s'], 0)}",
            ]
    rtf_all = [f for f in factors.values() if f == f]
    fields += [f"set_minutes={elapsed / 60:.1f}", f"x_real_time={statistics.median(rtf_all):.1f}"]
    print(" ".join(fields))


if __name__ == "__main__":
    main()

"""Trial summaries: success rate with a Wilson interval, time per object, why episodes failed.

Read from episode records only (what `run_episode` returns), so any executor's records
summarize the same way. The figures follow the seed's comparison (seed 002): success
rate and robot time per object, with haptic feedback against without.

Per variant:
- success_rate: objects in the bin / objects, with a 95 % Wilson interval (scipy);
- grasp_success_rate: grasps verified as held / grasp attempts (tasks that grasp);
- robot_time_per_object_s: median over episodes of robot time / objects binned (an
  episode that bins nothing counts as infinitely slow, so it moves the median up);
  robot_time_per_binned_object_s pools them: all robot time / all objects binned;
- failure_reasons: the node that failed, counted over objects given up on (tasks that
  report per-object failures) or over failed episodes;
- node_failures: every failure of every node, summed (retries included).
"""

from __future__ import annotations

import json
import math
import statistics
from collections import Counter
from pathlib import Path
from typing import Any

from scipy.stats import binomtest

from tasks.trials import variant_label


def wilson_interval(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float] | None:
    """The Wilson score interval of a binomial proportion, or None when there were no trials."""
    if trials <= 0:
        return None
    ci = binomtest(successes, trials).proportion_ci(confidence_level=confidence, method="wilson")
    return float(ci.low), float(ci.high)


# The episode records' time ledger (`tasks.time_ledger`); the summary gives the mean per episode.
LEDGER_KEYS = ("robot_time_by_node_s", "robot_time_by_motion_s")
TOP_MOTIONS = 12  # the motions listed in summary.md (summary.json keeps all)


def _node(reason: str) -> str:
    """A reason reads 'Node Name: what it said'; the node is what is counted."""
    return reason.split(":", 1)[0].strip() or "unknown"


def _median(values: list[float]) -> float | None:
    if not values:
        return None
    m = statistics.median(values)
    return None if math.isinf(m) else float(m)


def summarize_variant(records: list[dict[str, Any]]) -> dict[str, Any]:
    """The figures of one variant's records."""
    outcomes = Counter(r.get("outcome", "error") for r in records)
    objects = binned = attempts = held = fragile = broken = toppled = 0
    per_object_times: list[float] = []
    reasons: Counter[str] = Counter()
    node_failures: Counter[str] = Counter()
    upset_by: Counter[str] = Counter()  # the leaf running when an object fell or broke
    robot_time = wall_time = 0.0
    spent = {key: Counter() for key in LEDGER_KEYS}  # robot time by node, by motion
    for r in records:
        for key, counter in spent.items():
            counter.update(r.get(key) or {})
        objs = r.get("objects") or []
        n_bin = sum(bool(o.get("in_bin")) for o in objs)
        objects += len(objs)
        binned += n_bin
        fragile += sum(bool(o.get("fragile")) for o in objs)
        broken += sum(bool(o.get("fragile")) and bool(o.get("broken")) for o in objs)
        toppled += sum(bool(o.get("toppled")) for o in objs)
        for o in objs:
            upset_by.update(
                f"{event} during {o.get(f'{event}_during') or 'unknown'}"
                for event in ("toppled", "broken")
                if o.get(event)
            )
        attempts += int(r.get("grasp_attempts", 0) or 0)
        held += int(r.get("grasps_held", 0) or 0)
        t = float(r.get("robot_time_s", 0.0) or 0.0)
        robot_time += t
        wall_time += float(r.get("wall_time_s", 0.0) or 0.0)
        if objs:
            per_object_times.append(t / n_bin if n_bin else math.inf)
        if r.get("failures") is not None:
            reasons.update(_node(f.get("reason", "")) for f in r["failures"])
        elif r.get("outcome") != "success":
            reasons[_node(r.get("reason") or "unknown")] += 1
        node_failures.update(r.get("node_failures") or {})
    ci = wilson_interval(binned, objects)
    episode_ci = wilson_interval(outcomes.get("success", 0), len(records))
    return {
        "episodes": len(records),
        "outcomes": dict(sorted(outcomes.items())),
        "episode_success_rate": outcomes.get("success", 0) / len(records) if records else None,
        "episode_success_ci95": list(episode_ci) if episode_ci else None,
        "objects": objects,
        "objects_in_bin": binned,
        "success_rate": binned / objects if objects else None,
        "success_ci95": list(ci) if ci else None,
        "grasp_attempts": attempts,
        "grasps_held": held,
        "grasp_success_rate": held / attempts if attempts else None,
        "robot_time_per_object_s": _median(per_object_times),
        "robot_time_per_binned_object_s": robot_time / binned if binned else None,
        "robot_time_s": round(robot_time, 3),
        "wall_time_s": round(wall_time, 3),
        "wall_time_per_episode_s": _median([float(r.get("wall_time_s", 0.0) or 0.0) for r in records]),
        "real_time_factor": robot_time / wall_time if wall_time > 0 else None,
        "fragile_objects": fragile,
        "fragile_broken": broken,
        "toppled": toppled,
        "failure_reasons": dict(reasons.most_common()),
        "node_failures": dict(node_failures.most_common()),
        "upset_by": dict(upset_by.most_common()),
        **{
            key: {k: round(v / len(records), 2) for k, v in counter.most_common()}
            for key, counter in spent.items()
        },
    }


def summarize(
    records: list[dict[str, Any]],
    scenario: str,
    variants: list[str | None],
    interrupted: bool = False,
) -> dict[str, Any]:
    """Per variant figures, in the order the variants were asked for."""
    by_variant: dict[str, list[dict[str, Any]]] = {variant_label(v): [] for v in variants}
    for r in records:
        by_variant.setdefault(variant_label(r.get("variant")), []).append(r)
    return {
        "scenario": scenario,
        "interrupted": interrupted,
        "variants": {name: summarize_variant(rs) for name, rs in by_variant.items()},
    }


def _pct(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:.1f} %"


def _ci(interval: list[float] | None) -> str:
    return "" if not interval else f" [{100 * interval[0]:.1f}, {100 * interval[1]:.1f}]"


def _seconds(value: float | None) -> str:
    return "-" if value is None else f"{value:.1f} s"


def markdown(summary: dict[str, Any]) -> str:
    """The summary as the seed's comparison table, then the failure reasons per variant."""
    lines = [f"# Trials: {summary['scenario']}", ""]
    if summary.get("interrupted"):
        lines += ["Interrupted: the figures cover the episodes that finished.", ""]
    lines += [
        "| variant | episodes | objects in bin | success rate [95 % CI] | grasp success | "
        "robot time per object (median) | pooled | fragile broken | toppled | wall time | x real time |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, v in summary["variants"].items():
        fragile = f"{v['fragile_broken']}/{v['fragile_objects']}" if v["fragile_objects"] else "-"
        rtf = "-" if v["real_time_factor"] is None else f"{v['real_time_factor']:.1f}"
        lines.append(
            f"| {name} | {v['episodes']} | {v['objects_in_bin']}/{v['objects']} | "
            f"{_pct(v['success_rate'])}{_ci(v['success_ci95'])} | {_pct(v['grasp_success_rate'])} | "
            f"{_seconds(v['robot_time_per_object_s'])} | {_seconds(v['robot_time_per_binned_object_s'])} | "
            f"{fragile} | {v['toppled']} | "
            f"{_seconds(v['wall_time_s'])} | {rtf} |"
        )
    lines.append("")
    for name, v in summary["variants"].items():
        outcomes = ", ".join(f"{k} {n}" for k, n in v["outcomes"].items()) or "none"
        lines.append(f"## {name}")
        lines.append("")
        lines.append(
            f"Episodes: {outcomes}; episode success {_pct(v['episode_success_rate'])}"
            f"{_ci(v['episode_success_ci95'])}."
        )
        lines.append("")
        if v["failure_reasons"]:
            lines.append("| failed node | count |")
            lines.append("|---|---|")
            lines += [f"| {node} | {n} |" for node, n in v["failure_reasons"].items()]
        else:
            lines.append("No failures.")
        lines.append("")
        if v.get("upset_by"):
            lines.append("| objects toppled or broken, by what the robot was doing | count |")
            lines.append("|---|---|")
            lines += [f"| {what} | {n} |" for what, n in v["upset_by"].items()]
            lines.append("")
        lines += _time_spent(v)
    return "\n".join(lines)


def _time_spent(v: dict[str, Any]) -> list[str]:
    """Where the robot time went, per episode: by node, then the motions of the stepping skills."""
    by_node, by_motion = (v.get(key) or {} for key in LEDGER_KEYS)
    total = sum(by_node.values())
    if not total:
        return []
    lines = ["| where the robot time went (mean per episode) | s | share |", "|---|---|---|"]
    lines += [f"| {node} | {t:.1f} | {100 * t / total:.0f} % |" for node, t in by_node.items()]
    lines += ["", "| the sweeps' and localization's motions (mean per episode) | s | share |"]
    lines.append("|---|---|---|")
    top = list(by_motion.items())[:TOP_MOTIONS]
    lines += [f"| {motion} | {t:.1f} | {100 * t / total:.0f} % |" for motion, t in top]
    return [*lines, ""]


def plot(summary: dict[str, Any], path: Path) -> None:
    """Success rate with its interval and robot time per object, by variant, side by side."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(summary["variants"])
    variants = [summary["variants"][n] for n in names]
    x = list(range(len(names)))
    fig, (ax_rate, ax_time) = plt.subplots(1, 2, figsize=(9, 3.8))
    rates = [100 * (v["success_rate"] or 0.0) for v in variants]
    low = [
        r - 100 * v["success_ci95"][0] if v["success_ci95"] else 0.0
        for r, v in zip(rates, variants, strict=True)
    ]
    high = [
        100 * v["success_ci95"][1] - r if v["success_ci95"] else 0.0
        for r, v in zip(rates, variants, strict=True)
    ]
    ax_rate.bar(x, rates, yerr=[low, high], capsize=6, color="#4c72b0")
    ax_rate.set_ylim(0, 105)
    ax_rate.set_ylabel("objects in bin (%)")
    ax_rate.set_title("success rate, 95 % Wilson interval")
    times = [v["robot_time_per_object_s"] or 0.0 for v in variants]
    ax_time.bar(x, times, color="#dd8452")
    ax_time.set_ylabel("robot time per object (s)")
    ax_time.set_title("median robot time per binned object")
    for ax in (ax_rate, ax_time):
        ax.set_xticks(x, names)
    fig.suptitle(summary["scenario"])
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_summary(summary: dict[str, Any], out: Path) -> list[Path]:
    """DIR/summary.json, DIR/summary.md and DIR/summary.png."""
    out = Path(out)
    paths = [out / "summary.json", out / "summary.md", out / "summary.png"]
    paths[0].write_text(json.dumps(summary, indent=2) + "\n")
    paths[1].write_text(markdown(summary) + "\n")
    plot(summary, paths[2])
    return paths

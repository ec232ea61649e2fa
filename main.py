"""blindgrasp command line: run, validate and draw task scenarios.

Thin on purpose: it parses, calls the tasks and worlds packages, and prints.
User errors (a bad scenario) end with one line and exit status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

EXIT_USER_ERROR = 2
console = Console(highlight=False)


def _load(path: str | None, variant: str | None = None):
    from tasks.registry import task_names
    from worlds.scenario import default_scenario_path, load_scenario

    scenario = load_scenario(path or default_scenario_path(), tasks=task_names())
    if variant is not None:
        scenario.with_variant(variant)  # fails early, with the valid names, on a typo
    return scenario


def cmd_run(args: argparse.Namespace) -> int:
    from tasks.episode import run_episode

    scenario = _load(args.scenario, args.variant)
    seed = args.seed if args.seed is not None else scenario.seed
    console.print(f"[bold]{scenario.name}[/] ({scenario.task}), seed {seed}")
    record = run_episode(scenario, variant=args.variant, seed=args.seed, gui=args.gui)
    _print_record(record)
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "episode.json").write_text(json.dumps(record, indent=2) + "\n")
        written = [out / "episode.json"]
        if record.get("hypotheses") is not None:  # tasks that explore: what was felt and concluded
            from tasks.plots import plot_contacts

            plot_contacts(record, out / "contacts.png")
            written.append(out / "contacts.png")
        console.print("wrote " + ", ".join(str(p) for p in written))
    return 0 if record["outcome"] != "error" else 1


def _print_record(record: dict[str, Any]) -> None:
    console.print(record.get("tree", ""), markup=False)
    contacts = record.get("contacts") or []
    if contacts:
        table = Table(title=f"contacts felt ({len(contacts)})", title_justify="left")
        for col in ("t (s)", "while", "pad", "point (m)", "on (judge)"):
            table.add_column(col)
        for c in contacts:
            point = ", ".join(f"{v:+.3f}" for v in c["point"])
            on = c.get("object") or "[red]nothing[/]"
            table.add_row(f"{c['time_s']:.2f}", c.get("source", ""), str(c["pad"]), point, on)
        console.print(table)
    objects = record.get("objects") or []
    if objects:
        table = Table(title="the judge", title_justify="left")
        for col in ("object", "felt", "moved (m)", "toppled", "in bin", "broken"):
            table.add_column(col)
        touched = {c.get("object") for c in contacts}
        for o in objects:
            felt = "yes" if o.get("touched", o["name"] in touched) else "[red]no[/]"
            table.add_row(
                o["name"],
                felt,
                f"{o['max_moved_m']:.3f}",
                _flag(o["toppled"]),
                _flag(o["in_bin"]),
                _flag(o["broken"]),
            )
        console.print(table)
    per_object = record.get("object_results") or []
    if per_object:
        table = Table(title="what the robot did per hypothesis", title_justify="left")
        for col in ("look", "hypothesis", "estimate (m)", "attempts", "cleared", "failures"):
            table.add_column(col)
        for r in per_object:
            xy = ", ".join(f"{v:+.3f}" for v in r.get("estimate_xy", []))
            failures = "; ".join(r.get("failures", [])) or "-"
            cleared = "yes" if r["cleared"] else "[red]no[/]"
            table.add_row(r.get("look", ""), r["hypothesis"], xy, str(r["attempts"]), cleared, failures)
        console.print(table)
    _print_time_spent(record)
    colour = {"success": "green", "failure": "yellow", "error": "red"}[record["outcome"]]
    reason = f" ({record['reason']})" if record.get("reason") else ""
    console.print(f"outcome: [{colour}]{record['outcome']}[/]{reason}", markup=True)
    console.print(f"robot time {record['robot_time_s']:.1f} s, wall time {record['wall_time_s']:.1f} s")
    if record.get("traceback"):
        console.print(record["traceback"], markup=False)


def _print_time_spent(record: dict[str, Any], motions: int = 8) -> None:
    """Where the robot time went: by node, and the sweeps' and localization's longest motions."""
    by_node = record.get("robot_time_by_node_s") or {}
    total = sum(by_node.values())
    if not total:
        return
    rows = [*by_node.items(), *list((record.get("robot_time_by_motion_s") or {}).items())[:motions]]
    table = Table(title="where the robot time went", title_justify="left")
    for col in ("node (: motion)", "s", "share"):
        table.add_column(col)
    for k, (what, t) in enumerate(rows):
        table.add_row(what, f"{t:.1f}", f"{100 * t / total:.0f} %", end_section=k == len(by_node) - 1)
    console.print(table)


def _flag(value: bool) -> str:
    return "[red]yes[/]" if value else "no"


def cmd_validate(args: argparse.Namespace) -> int:
    for path in args.scenarios:
        scenario = _load(path)
        variants = ", ".join(scenario.variants) or "none"
        console.print(f"{path}: ok ({scenario.name}, task {scenario.task}, variants: {variants})")
    return 0


def cmd_tree(args: argparse.Namespace) -> int:
    import py_trees

    from tasks.episode import workcell
    from tasks.registry import get_task

    scenario = _load(args.scenario)
    root = get_task(scenario.task).build(scenario, workcell(scenario))
    if args.format == "dot":
        print(py_trees.display.dot_tree(root).to_string())
    else:
        print(py_trees.display.unicode_tree(root))
    return 0


def cmd_trials(args: argparse.Namespace) -> int:
    from tasks.trials import TrialProgress, run_trials
    from worlds.scenario import default_scenario_path

    path = args.scenario or str(default_scenario_path())
    variants = [v.strip() for v in args.variants.split(",") if v.strip()] if args.variants else None
    with TrialProgress(console) as progress:
        result = run_trials(
            path,
            args.episodes,
            args.out,
            workers=args.workers,
            resume=args.resume,
            seed=args.seed,
            variants=variants,
            on_start=progress.start,
            on_record=progress.record,
        )
    from tasks.summary import markdown

    console.print(markdown(result.summary), markup=False, soft_wrap=True)
    note = " (interrupted)" if result.interrupted else ""
    console.print(
        f"ran {result.ran} episodes, {result.skipped} already done{note}; wrote {result.out}/"
        "episodes.jsonl, summary.json, summary.md, summary.png"
    )
    return 130 if result.interrupted else 0


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="main.py", description="blindgrasp: find, grasp and bin objects by touch alone, in simulation."
    )
    sub = p.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="run one episode of a scenario and show what the robot did")
    run.add_argument("scenario", nargs="?", help="scenario YAML (default: worlds/scenarios/default.yaml)")
    run.add_argument("--seed", type=int, help="world seed (default: the scenario's)")
    run.add_argument("--variant", help="a named variant of the scenario")
    run.add_argument("--gui", action="store_true", help="show the episode in the PyBullet window")
    run.add_argument("--out", help="write DIR/episode.json (and DIR/contacts.png for exploring tasks)")
    run.set_defaults(func=cmd_run)

    validate = sub.add_parser("validate", help="check scenario files; exit 2 on the first invalid one")
    validate.add_argument("scenarios", nargs="+")
    validate.set_defaults(func=cmd_validate)

    tree = sub.add_parser("tree", help="print the behaviour tree of a scenario's task")
    tree.add_argument("scenario", nargs="?")
    tree.add_argument("--format", choices=("unicode", "dot"), default="unicode", help="dot: Graphviz source")
    tree.set_defaults(func=cmd_tree)

    trials = sub.add_parser("trials", help="run seeded episodes per variant in worker processes, summarize")
    trials.add_argument("scenario", nargs="?", help="scenario YAML (default: worlds/scenarios/default.yaml)")
    trials.add_argument("--episodes", type=int, default=10, help="episodes per variant (default 10)")
    trials.add_argument("--workers", type=int, help="worker processes (default: cores; 0: in this process)")
    trials.add_argument("--out", default="trials", help="output folder (default: ./trials)")
    trials.add_argument("--resume", action="store_true", help="skip episodes already in DIR/episodes.jsonl")
    trials.add_argument(
        "--seed", type=int, help="base seed, episode k uses seed + k (default: the scenario's)"
    )
    trials.add_argument("--variants", help="comma-separated variants (default: all the scenario has)")
    trials.set_defaults(func=cmd_trials)
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    from worlds.scenario import ScenarioError

    try:
        return args.func(args)
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_USER_ERROR
    except KeyError as exc:  # unknown task or variant names
        print(f"error: {exc.args[0]}", file=sys.stderr)
        return EXIT_USER_ERROR


if __name__ == "__main__":
    sys.exit(main())

"""Trial sets: many seeded episodes of a scenario, per variant, in worker processes.

An episode is a pure function of (scenario, variant, seed) -> record
(`tasks.episode.run_episode`), so a trial set is only bookkeeping around it:

- episode k of a variant uses seed ``base_seed + k``; jobs are interleaved across
  variants so the running success rates compare like with like;
- each worker process loads the scenario and builds its own PyBullet client per
  episode (inside `run_episode`), so nothing is shared between episodes and a
  parallel set gives the same records as a serial one;
- every finished record is appended to ``DIR/episodes.jsonl`` and flushed at once,
  so an interrupted set loses nothing, and ``resume`` skips the (variant, seed)
  pairs already there;
- a worker that dies (a segfault in the physics, an out-of-memory kill) or hangs
  past ``episode_wall_limit_s`` costs only its own episode, which is recorded as an
  error with the reason, and a fresh worker takes its place.

The trial runner only ever sees episode records: a later distributed backend (Ray)
only has to map `run_job` over the same jobs.
"""

from __future__ import annotations

import contextlib
import json
import multiprocessing as mp
import os
import signal
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from pathlib import Path
from typing import Any

from worlds.scenario import Scenario, load_scenario

EPISODES_FILE = "episodes.jsonl"
DEFAULT_EPISODE_WALL_LIMIT_S = 1800.0


@dataclass(frozen=True)
class Job:
    """One episode to run: the variant (None: the base scenario), its seed and its index in the set."""

    variant: str | None
    seed: int
    index: int

    @property
    def key(self) -> tuple[str | None, int]:
        return (self.variant, self.seed)


def variant_label(variant: str | None) -> str:
    """How a variant is named in summaries: the base scenario is "base"."""
    return variant if variant is not None else "base"


def select_variants(scenario: Scenario, variants: Iterable[str] | None) -> list[str | None]:
    """The variants a set runs: the ones asked for (checked), else all, else the base scenario.

    Raises:
        ScenarioError: an unknown variant name (the message lists the valid ones).
    """
    names = list(variants) if variants is not None else list(scenario.variants)
    for name in names:
        scenario.with_variant(name)
    return names if names else [None]


def plan_jobs(variants: list[str | None], episodes: int, base_seed: int) -> list[Job]:
    """Episode k of every variant, then k + 1: seed = base_seed + k."""
    return [Job(v, base_seed + k, k) for k in range(episodes) for v in variants]


def read_records(path: Path) -> list[dict[str, Any]]:
    """The records of an episodes.jsonl; a line cut short by an interrupted write is skipped."""
    if not path.exists():
        return []
    records = []
    for line in path.read_text().splitlines():
        line = line.strip()
        if not line:
            continue
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return records


def _drop_partial_line(path: Path) -> None:
    """Cut a last line that an interrupted write left without its newline, so appends stay whole."""
    if not path.exists():
        return
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        with path.open("r+b") as f:
            f.truncate(data.rfind(b"\n") + 1)


def run_job(scenario: Scenario, job: Job) -> dict[str, Any]:
    """Run one job's episode; the record says which job it was."""
    from tasks.episode import run_episode

    record = run_episode(scenario, variant=job.variant, seed=job.seed)
    record["episode_index"] = job.index
    return record


def _failed_job_record(scenario_name: str, job: Job, reason: str, wall_time_s: float) -> dict[str, Any]:
    """The record of an episode whose worker died or hung: it is an error, with its reason."""
    return {
        "scenario": scenario_name,
        "variant": job.variant,
        "seed": job.seed,
        "episode_index": job.index,
        "outcome": "error",
        "reason": reason,
        "robot_time_s": 0.0,
        "wall_time_s": round(wall_time_s, 3),
        "objects": [],
    }


def _load_in_worker(path: str) -> Scenario:
    from tasks.registry import task_names

    return load_scenario(path, tasks=task_names())


def _worker(conn: Connection, scenario_path: str) -> None:
    """A worker process: load the scenario once, then run the jobs it is sent until told to stop."""
    # Ctrl-C reaches the whole process group: the parent decides, the workers just keep quiet.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    scenario = _load_in_worker(scenario_path)
    while True:
        try:
            message = conn.recv()
        except EOFError:
            return
        if message is None:
            return
        conn.send(run_job(scenario, Job(*message)))


class _WorkerSlot:
    """One worker process, its pipe and the job it is running."""

    def __init__(self, context: mp.context.BaseContext, scenario_path: str) -> None:
        self.conn, child = context.Pipe()
        self.process = context.Process(target=_worker, args=(child, scenario_path), daemon=True)
        self.process.start()
        child.close()
        self.job: Job | None = None
        self.started = 0.0

    def send(self, job: Job) -> None:
        self.job, self.started = job, time.perf_counter()
        self.conn.send((job.variant, job.seed, job.index))

    def close(self, timeout: float = 2.0) -> None:
        if self.process.is_alive():
            with contextlib.suppress(BrokenPipeError, OSError):
                self.conn.send(None)
            self.process.join(timeout)
        if self.process.is_alive():
            self.process.kill()
            self.process.join()
        self.conn.close()


def _run_parallel(
    scenario_path: str,
    scenario_name: str,
    jobs: list[Job],
    workers: int,
    emit: Callable[[dict[str, Any]], None],
    episode_wall_limit_s: float,
) -> None:
    context = mp.get_context("spawn")  # no forked copies of the parent's threads (the progress bar)
    pending = list(reversed(jobs))
    slots = [_WorkerSlot(context, scenario_path) for _ in range(min(workers, len(jobs)))]
    try:
        for slot in slots:
            if pending:
                slot.send(pending.pop())
        while any(slot.job is not None for slot in slots):
            busy = [s for s in slots if s.job is not None]
            deadline = min(s.started for s in busy) + episode_wall_limit_s
            timeout = min(1.0, max(0.0, deadline - time.perf_counter()))
            ready = wait([s.conn for s in busy] + [s.process.sentinel for s in busy], timeout=timeout)
            now = time.perf_counter()
            for index, slot in enumerate(slots):
                job = slot.job
                if job is None:
                    continue
                record = None
                if slot.conn in ready:
                    try:
                        record = slot.conn.recv()
                    except (EOFError, OSError):
                        record = None
                if record is None:
                    died = slot.process.sentinel in ready or not slot.process.is_alive()
                    if not died and now - slot.started <= episode_wall_limit_s:
                        continue  # still running
                    if died:
                        slot.process.join(1.0)
                        reason = f"worker: process died (exit code {slot.process.exitcode})"
                    else:
                        reason = f"worker: episode exceeded the wall-time limit of {episode_wall_limit_s:g} s"
                    record = _failed_job_record(scenario_name, job, reason, now - slot.started)
                    slot.close(timeout=0.5)
                    slot = slots[index] = _WorkerSlot(context, scenario_path)
                slot.job = None
                emit(record)
                if pending:
                    slot.send(pending.pop())
    finally:
        for slot in slots:
            slot.close()


def _stop_on_sigterm():
    """A SIGTERM (a scheduler's stop, a kill) ends the set like Ctrl-C: finished episodes are kept."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None

    def interrupt(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    return signal.signal(signal.SIGTERM, interrupt)


@dataclass
class TrialSet:
    """What a finished (or interrupted) set holds: every record in episodes.jsonl, and the summary."""

    out: Path
    records: list[dict[str, Any]]
    ran: int
    skipped: int
    interrupted: bool
    summary: dict[str, Any]


def run_trials(
    scenario_path: str | Path,
    episodes: int,
    out: str | Path,
    workers: int | None = None,
    resume: bool = False,
    seed: int | None = None,
    variants: Iterable[str] | None = None,
    on_record: Callable[[dict[str, Any]], None] | None = None,
    on_start: Callable[[list[Job], list[dict[str, Any]]], None] | None = None,
    episode_wall_limit_s: float = DEFAULT_EPISODE_WALL_LIMIT_S,
) -> TrialSet:
    """Run a trial set and write DIR/episodes.jsonl, DIR/summary.json, .md and .png.

    Args:
        scenario_path: the scenario file (loaded here and in every worker).
        episodes: episodes per variant.
        out: the output folder (created).
        workers: worker processes (default: the number of cores); 0 runs the episodes in this
            process, one after another (the serial reference a parallel set must match).
        resume: keep episodes.jsonl and skip the (variant, seed) pairs already in it; without
            it an existing episodes.jsonl is replaced.
        seed: the base seed (default: the scenario's); episode k uses seed + k.
        variants: the variants to run (default: all the scenario has; none: the base scenario).
        on_record: called with every new record as it is written (a progress bar).
        on_start: called once with the jobs to run and the records resumed.
        episode_wall_limit_s: a worker running one episode longer than this is killed and
            the episode recorded as an error.

    Raises:
        ScenarioError: the scenario or a variant name is invalid (nothing is run).
    """
    from tasks.registry import task_names
    from tasks.summary import summarize, write_summary

    scenario = load_scenario(scenario_path, tasks=task_names())
    chosen = select_variants(scenario, variants)
    base_seed = scenario.seed if seed is None else seed
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    episodes_path = out / EPISODES_FILE
    if not resume and episodes_path.exists():
        episodes_path.unlink()
    _drop_partial_line(episodes_path)
    previous = read_records(episodes_path)
    done = {(r.get("variant"), r.get("seed")) for r in previous}
    jobs = [j for j in plan_jobs(chosen, episodes, base_seed) if j.key not in done]
    skipped = episodes * len(chosen) - len(jobs)
    if on_start is not None:
        on_start(jobs, previous)
    if workers is None:
        workers = os.cpu_count() or 1

    new: list[dict[str, Any]] = []
    interrupted = False
    with episodes_path.open("a") as sink:

        def emit(record: dict[str, Any]) -> None:
            sink.write(json.dumps(record) + "\n")
            sink.flush()
            new.append(record)
            if on_record is not None:
                on_record(record)

        previous_term = _stop_on_sigterm()
        try:
            if workers <= 0:
                for job in jobs:
                    emit(run_job(scenario, job))
            else:
                _run_parallel(str(scenario_path), scenario.name, jobs, workers, emit, episode_wall_limit_s)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            if previous_term is not None:
                signal.signal(signal.SIGTERM, previous_term)

    records = read_records(episodes_path)
    wanted = {(v, base_seed + k) for v in chosen for k in range(episodes)}
    in_set = [r for r in records if (r.get("variant"), r.get("seed")) in wanted]
    summary = summarize(in_set, scenario.name, chosen, interrupted=interrupted)
    write_summary(summary, out)
    return TrialSet(out, in_set, len(new), skipped, interrupted, summary)


class TrialProgress:
    """A rich progress bar per variant with its running success rates; use as a context manager.

    Pass `start` as `run_trials(on_start=...)` and `record` as `on_record`.
    """

    def __init__(self, console: Any = None) -> None:
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

        self._progress = Progress(
            TextColumn("{task.description:>10}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("{task.fields[rates]}"),
            TimeElapsedColumn(),
            console=console,
        )
        self._tasks: dict[str, Any] = {}
        self._counts: dict[str, list[int]] = {}

    def __enter__(self) -> TrialProgress:
        self._progress.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        self._progress.__exit__(*exc)

    def start(self, jobs: list[Job], resumed: list[dict[str, Any]]) -> None:
        totals: dict[str, int] = {}
        for job in jobs:
            label = variant_label(job.variant)
            totals[label] = totals.get(label, 0) + 1
        for record in resumed:
            label = variant_label(record.get("variant"))
            if label in totals or not jobs:
                totals[label] = totals.get(label, 0) + 1
        for label, total in totals.items():
            self._counts[label] = [0, 0, 0, 0]  # episodes, successes, objects, in bin
            self._tasks[label] = self._progress.add_task(label, total=total, rates="")
        for record in resumed:
            if variant_label(record.get("variant")) in self._tasks:
                self.record(record)

    def record(self, record: dict[str, Any]) -> None:
        label = variant_label(record.get("variant"))
        if label not in self._tasks:
            return
        c = self._counts[label]
        objects = record.get("objects") or []
        c[0] += 1
        c[1] += record.get("outcome") == "success"
        c[2] += len(objects)
        c[3] += sum(bool(o.get("in_bin")) for o in objects)
        rates = f"episodes ok {100 * c[1] / c[0]:.0f} %"
        if c[2]:
            rates += f", binned {c[3]}/{c[2]} ({100 * c[3] / c[2]:.0f} %)"
        self._progress.update(self._tasks[label], advance=1, rates=rates)

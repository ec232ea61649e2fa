"""Trial sets: Wilson interval, parallel == serial, resume, a hung worker, a bad scenario."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import main
from tasks.summary import markdown, summarize, wilson_interval
from tasks.trials import read_records, run_trials

# A short skin_check: the budget ends each episode after a few simulated seconds, so a
# set of four episodes costs about a second of wall time and still runs the real loop.
SCENARIO = """\
name: tiny
task: skin_check
seed: 3
world:
  objects:
    - {shape: cylinder, radius: 0.035, height: 0.20, mass: 0.3}
budget: {robot_time_s: 2.5}
variants:
  soft: {robot: {gripper: {force_n: 30}}}
  firm: {robot: {gripper: {force_n: 60}}}
"""


@pytest.fixture
def scenario_file(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.yaml"
    path.write_text(SCENARIO)
    return path


def _comparable(records: list[dict]) -> list[dict]:
    keep = [{k: v for k, v in r.items() if k != "wall_time_s"} for r in records]
    return sorted(keep, key=lambda r: (r["variant"], r["seed"]))


def test_wilson_interval_matches_the_closed_form() -> None:
    low, high = wilson_interval(45, 50)
    # (p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n), p = 0.9, z = 1.959964
    assert low == pytest.approx(0.786398, abs=1e-5)
    assert high == pytest.approx(0.956524, abs=1e-5)
    assert wilson_interval(0, 0) is None


def test_the_summary_counts_what_the_robot_was_doing_when_objects_fell() -> None:
    def obj(toppled_during: str | None = None) -> dict:
        return {
            "in_bin": toppled_during is None,
            "toppled": toppled_during is not None,
            **({"toppled_during": toppled_during} if toppled_during else {}),
        }

    records = [
        {"variant": "haptic", "outcome": "failure", "objects": [obj("Sweep"), obj(), obj("Localize")]},
        {"variant": "haptic", "outcome": "failure", "objects": [obj("Sweep"), obj(), obj()]},
    ]
    summary = summarize(records, "three", ["haptic"])
    haptic = summary["variants"]["haptic"]
    assert haptic["toppled"] == 3 and haptic["objects_in_bin"] == 3
    assert haptic["upset_by"] == {"toppled during Sweep": 2, "toppled during Localize": 1}
    assert "| toppled during Sweep | 2 |" in markdown(summary)


def test_the_summary_says_where_the_robot_time_went_per_episode() -> None:
    records = [
        {
            "variant": "haptic",
            "outcome": "success",
            "robot_time_by_node_s": {"Localize": 60.0, "Sweep": 30.0},
            "robot_time_by_motion_s": {"Localize: probe": 20.0, "Sweep: lower": 10.0},
        },
        {
            "variant": "haptic",
            "outcome": "success",
            "robot_time_by_node_s": {"Localize": 40.0, "Carry To Bin": 10.0},
            "robot_time_by_motion_s": {"Localize: probe": 30.0},
        },
    ]
    summary = summarize(records, "three", ["haptic"])
    haptic = summary["variants"]["haptic"]
    # The mean per episode, an episode without a node counting as none of it; largest first.
    assert haptic["robot_time_by_node_s"] == {"Localize": 50.0, "Sweep": 15.0, "Carry To Bin": 5.0}
    assert list(haptic["robot_time_by_motion_s"].items()) == [
        ("Localize: probe", 25.0),
        ("Sweep: lower", 5.0),
    ]
    text = markdown(summary)
    assert "| Localize | 50.0 | 71 % |" in text and "| Localize: probe | 25.0 | 36 % |" in text


def test_parallel_set_gives_the_serial_records(scenario_file: Path, tmp_path: Path) -> None:
    serial = run_trials(scenario_file, 2, tmp_path / "serial", workers=0)
    parallel = run_trials(scenario_file, 2, tmp_path / "parallel", workers=2)
    assert len(serial.records) == len(parallel.records) == 4
    assert {(r["variant"], r["seed"]) for r in parallel.records} == {
        (v, s) for v in ("soft", "firm") for s in (3, 4)
    }
    assert _comparable(serial.records) == _comparable(parallel.records)
    for name in ("episodes.jsonl", "summary.json", "summary.md", "summary.png"):
        assert (tmp_path / "parallel" / name).stat().st_size > 0
    summary = json.loads((tmp_path / "parallel" / "summary.json").read_text())
    assert list(summary["variants"]) == ["soft", "firm"]
    assert summary["variants"]["soft"]["episodes"] == 2
    assert summary["variants"]["soft"]["failure_reasons"] == {"budget": 2}


def test_resume_runs_only_the_missing_episodes(scenario_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "set"
    first = run_trials(scenario_file, 1, out, workers=0, variants=["soft"])
    assert first.ran == 1
    again = run_trials(scenario_file, 2, out, workers=0, variants=["soft"], resume=True)
    assert (again.ran, again.skipped) == (1, 1)
    seeds = [r["seed"] for r in read_records(out / "episodes.jsonl")]
    assert seeds == [3, 4]
    # a line cut short by an interrupted write is skipped, and its episode run again
    with (out / "episodes.jsonl").open("a") as f:
        f.write('{"variant": "soft", "seed": 5, "outc')
    third = run_trials(scenario_file, 3, out, workers=0, variants=["soft"], resume=True)
    assert (third.ran, third.skipped) == (1, 2)
    assert sorted(r["seed"] for r in third.records) == [3, 4, 5]


def test_a_hung_worker_costs_only_its_episode(scenario_file: Path, tmp_path: Path) -> None:
    result = run_trials(
        scenario_file, 1, tmp_path / "hung", workers=2, variants=["soft", "firm"], episode_wall_limit_s=0.0
    )
    assert len(result.records) == 2
    assert all(r["outcome"] == "error" and "wall-time limit" in r["reason"] for r in result.records)
    assert result.summary["variants"]["soft"]["failure_reasons"] == {"worker": 1}


def test_bad_scenario_exits_2_with_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\ntask: skin_check\nbudget: {robot_time_s: -1}\n")
    assert main.main(["trials", str(bad), "--episodes", "1", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.yaml:3" in err[0]
    assert main.main(["trials", str(bad).replace("bad", "nope"), "--out", str(tmp_path / "o")]) == 2

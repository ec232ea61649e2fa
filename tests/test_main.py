"""The command line as a user meets it."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _main(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(ROOT / "main.py"), *args], cwd=cwd, capture_output=True, text=True
    )


def test_validate_names_file_line_and_field_and_exits_2(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        "name: bad\ntask: skin_check\nworld:\n  objects:\n    - {shape: cylinder, radus: 0.03, height: 0.2}\n"
    )
    result = _main("validate", str(bad))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr
    assert f"{bad}:5" in lines[0] and "world.objects[0].radus" in lines[0]


def test_unknown_task_and_variant_are_user_errors(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("name: s\ntask: juggle\n")
    result = _main("validate", str(path))
    assert result.returncode == 2 and "skin_check" in result.stderr  # lists the valid tasks
    result = _main("run", str(ROOT / "worlds/scenarios/default.yaml"), "--variant", "nope")
    assert result.returncode == 2 and "unknown variant" in result.stderr


def test_tree_prints_unicode_and_dot():
    unicode = _main("tree", str(ROOT / "worlds/scenarios/default.yaml"))
    assert unicode.returncode == 0 and "Calibrate Skin" in unicode.stdout
    dot = _main("tree", str(ROOT / "worlds/scenarios/default.yaml"), "--format", "dot")
    assert dot.returncode == 0 and dot.stdout.lstrip().startswith(("digraph", "strict digraph"))


def test_run_writes_the_episode_record(tmp_path):
    scenario = tmp_path / "one.yaml"
    scenario.write_text(
        "name: one\ntask: skin_check\nseed: 1\nworld:\n  region: {x: [0.6, 0.8], y: [-0.1, 0.1]}\n"
        "  objects:\n    - {shape: box, size: [0.06, 0.06, 0.18], mass: 0.25}\n"
    )
    result = _main("run", str(scenario), "--out", str(tmp_path / "out"))
    assert result.returncode == 0, result.stderr
    record = json.loads((tmp_path / "out" / "episode.json").read_text())
    for key in (
        "scenario",
        "task",
        "variant",
        "seed",
        "outcome",
        "reason",
        "robot_time_s",
        "wall_time_s",
        "objects",
    ):
        assert key in record
    assert record["objects"][0]["name"] == "box_0"
    assert "outcome:" in result.stdout and "robot time" in result.stdout

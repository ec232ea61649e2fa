"""explore_table end to end: a short episode finds the object, pins it down, and reports it."""

import json

from tasks.episode import run_episode
from tasks.plots import plot_contacts
from tests.explore_setup import scenario

CAN = "{name: can, shape: cylinder, radius: 0.035, height: 0.2, mass: 0.3}"


def test_short_explore_episode_finds_and_localizes_the_object(tmp_path):
    scn = scenario(
        tmp_path, [CAN], task="explore_table", region=(0.62, 0.78, -0.08, 0.08), seed=5, budget=300
    )
    record = run_episode(scn)
    assert record["outcome"] == "success", (record["reason"], record.get("traceback"))
    (can,) = record["objects"]
    match = can["match"]
    assert match["found"] and match["position_error_m"] < 0.01
    assert match["size_error"] < 0.1 and match["height_error_m"] < 0.01
    assert not can["toppled"] and can["max_moved_m"] < 0.02
    assert record["false_positives"] == []
    (h,) = record["hypotheses"]
    assert h["localized"] and h["shape"] == "cylinder"
    assert set(record["phases_s"]) >= {"sweep", "localize"}
    assert any(c["hypothesis"] == h["name"] for c in record["contacts"])
    json.dumps(record)  # the record is JSON, as trials store it
    assert plot_contacts(record, tmp_path / "contacts.png").stat().st_size > 10_000

"""The scenario format: shipped files validate, and every user error names file, line and field."""

from __future__ import annotations

import inspect
import pickle
import textwrap
from pathlib import Path

import numpy as np
import pybullet_data
import pydantic
import pytest

from worlds import scenario as scenario_module
from worlds.scenario import (
    Scenario,
    ScenarioError,
    bounds,
    default_scenario_path,
    load_scenario,
    sample,
    shipped_scenario_paths,
)
from worlds.yaml_lines import load_yaml

TASKS = ("clear_table", "explore_table", "skin_check")

BASE = """\
name: test
task: skin_check
world:
  objects:
    - shape: cylinder
      radius: 0.035
      height: 0.20
    - {shape: box, size: [0.06, 0.06, 0.18]}
"""


def write(tmp_path: Path, text: str, name: str = "s.yaml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def error_of(path: Path, **kwargs: object) -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        load_scenario(path, **kwargs)  # type: ignore[arg-type]
    return info.value


def line_number(path: Path, needle: str) -> int:
    """The 1-based line of the only line holding ``needle``."""
    hits = [i for i, line in enumerate(path.read_text().splitlines(), 1) if needle in line]
    assert len(hits) == 1, hits
    return hits[0]


# --- shipped scenarios -----------------------------------------------------------------------


def test_the_expected_scenarios_are_shipped() -> None:
    names = {p.name for p in shipped_scenario_paths()}
    expected = {"default.yaml", "three_objects.yaml", "four_objects.yaml", "explore.yaml", "fragile.yaml"}
    assert expected <= names
    assert default_scenario_path() in shipped_scenario_paths()


@pytest.mark.parametrize("path", shipped_scenario_paths(), ids=lambda p: p.name)
def test_shipped_scenario_validates_with_every_variant(path: Path) -> None:
    scenario = load_scenario(path, tasks=TASKS)
    assert scenario.source == path.resolve()
    for name in [None, *scenario.variants]:
        varied = scenario.with_variant(name)
        assert varied.variant == name
        assert 2 <= len(varied.world.objects) <= 4  # the size class: 2-4 per table


@pytest.mark.parametrize("path", shipped_scenario_paths(), ids=lambda p: p.name)
def test_shipped_objects_are_sized_for_the_sweep(path: Path) -> None:
    """10-25 cm tall, 4-12 cm wide, 0.1-0.4 kg, over the whole of every range."""
    scenario = load_scenario(path)
    for variant in [None, *scenario.variants]:
        for obj in scenario.with_variant(variant).world.objects:
            assert obj.shape in ("cylinder", "box"), "a URDF's size cannot be checked here"
            if obj.shape == "cylinder":
                widths, height = [tuple(2 * r for r in bounds(obj.radius))], bounds(obj.height)
            else:
                widths, height = [bounds(obj.size[0]), bounds(obj.size[1])], bounds(obj.size[2])
            assert 0.10 <= height[0] <= height[1] <= 0.25, obj
            for width in widths:
                assert 0.04 <= width[0] <= width[1] <= 0.12, obj
            mass = bounds(obj.mass)
            assert 0.1 <= mass[0] <= mass[1] <= 0.4, obj


def test_shipped_scenarios_cover_the_tasks_and_a_fragile_object() -> None:
    by_name = {p.stem: load_scenario(p) for p in shipped_scenario_paths()}
    assert by_name["default"].task == "clear_table"
    assert by_name["sweep_check"].task == "skin_check"
    assert by_name["explore"].task == "explore_table"
    assert any(o.fragile is not None for o in by_name["fragile"].world.objects)
    assert set(by_name["three_objects"].variants) == {"haptic", "blind"}


def test_defaults_are_the_documented_ones(tmp_path: Path) -> None:
    s = load_scenario(write(tmp_path, "name: x\ntask: skin_check\n"))
    assert (s.seed, s.sim.physics_hz, s.sim.control_hz, s.budget.robot_time_s) == (0, 240, 60, 600.0)
    assert s.robot.skin.baseline == (180.0, 220.0) and s.robot.skin.stiffness == 1000.0
    assert (s.robot.fingertips.rows, s.robot.fingertips.cols) == (13, 6)
    assert s.robot.ft.force_noise_n <= 5.5 and s.robot.gripper.force_n == 40.0
    assert s.world.table.size == (1.2, 0.9) and s.world.region.x == (0.45, 1.0)
    assert s.world.region.max_height == 0.25  # the size class: objects 10-25 cm tall
    assert s.world.objects == [] and s.skills == {} and s.variants == {}


# --- errors name file, line and field -------------------------------------------------------


def test_typo_names_file_line_and_field_path(tmp_path: Path) -> None:
    path = write(tmp_path, BASE.replace("radius: 0.035", "radus: 0.035"))
    err = error_of(path)
    line = line_number(path, "radus")
    assert (err.file, err.line, err.field) == (str(path), line, "world.objects[0].radus")
    assert str(err).startswith(f"{path}:{line}: world.objects[0].radus: unknown field")
    assert "did you mean 'radius'" in str(err)
    assert "\n" not in str(err)


def test_wrong_type_names_the_line_of_the_value(tmp_path: Path) -> None:
    # The value sits on the line after its key: the error must point at the value.
    path = write(tmp_path, BASE.replace("height: 0.20", "height:\n        tall"))
    err = error_of(path)
    assert err.field == "world.objects[0].height"
    assert err.line == line_number(path, "tall")
    assert "number" in err.message


def test_wrong_type_in_a_flow_mapping(tmp_path: Path) -> None:
    path = write(tmp_path, BASE.replace("0.06, 0.06, 0.18", "0.06, wide, 0.18"))
    err = error_of(path)
    assert (err.field, err.line) == ("world.objects[1].size[1]", line_number(path, "wide"))


def test_bad_range_is_rejected(tmp_path: Path) -> None:
    path = write(tmp_path, BASE.replace("radius: 0.035", "radius: [0.2, 0.1]"))
    err = error_of(path)
    assert (err.field, err.line) == ("world.objects[0].radius", line_number(path, "radius"))
    assert "low > high" in err.message


@pytest.mark.parametrize("value", ["[0.1, 0.2, 0.3]", "[0.1]", "true", "'0.1'", "[-0.1, 0.1]", "0"])
def test_malformed_ranges_are_rejected(tmp_path: Path, value: str) -> None:
    err = error_of(write(tmp_path, BASE.replace("radius: 0.035", f"radius: {value}")))
    assert err.field == "world.objects[0].radius"


def test_missing_field_names_the_object(tmp_path: Path) -> None:
    path = write(tmp_path, BASE.replace("      height: 0.20\n", ""))
    err = error_of(path)
    assert err.field == "world.objects[0].height"
    assert err.line == line_number(path, "shape: cylinder")
    assert "missing" in err.message


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        ("height: 0.20", "height: [0.2, 0.27]", "world.objects[0].height"),
        ("0.06, 0.06, 0.18", "0.06, 0.06, 0.26", "world.objects[1].size"),
    ],
)
def test_an_object_taller_than_the_region_allows_names_its_line(
    tmp_path: Path, old: str, new: str, field: str
) -> None:
    # The robot is told the size class (region.max_height) and hovers just above it: an
    # object taller than that would be swept into, not over.
    path = write(tmp_path, BASE.replace(old, new))
    err = error_of(path)
    assert (err.field, err.line) == (field, line_number(path, new))
    assert "above region.max_height 0.25" in err.message
    ok = write(tmp_path, BASE.replace(old, new) + "  region: {max_height: 0.27}\n", "ok.yaml")
    assert load_scenario(ok).world.region.max_height == 0.27


def test_unknown_shape_lists_the_shapes(tmp_path: Path) -> None:
    path = write(tmp_path, BASE.replace("shape: box", "shape: sphere"))
    err = error_of(path)
    assert (err.field, err.line) == ("world.objects[1].shape", line_number(path, "sphere"))
    assert err.message == "unknown shape 'sphere' (valid: cylinder, box, urdf)"


def test_several_errors_report_the_first_by_line(tmp_path: Path) -> None:
    text = BASE.replace("height: 0.20", "height: x") + "budget: {robot_time_s: -1}\nseed: -3\n"
    path = write(tmp_path, text)
    err = error_of(path)
    assert err.field == "world.objects[0].height" and err.more == 2
    assert str(err).endswith("(+2 more)")


def test_yaml_syntax_error_names_file_and_line(tmp_path: Path) -> None:
    path = write(tmp_path, "name: x\ntask: skin_check\nworld: {objects: [\n  {shape: box\n")
    err = error_of(path)
    assert err.file == str(path) and err.line is not None and err.line >= 3
    assert str(err).startswith(f"{path}:{err.line}: YAML syntax error")


def test_duplicate_key_is_an_error(tmp_path: Path) -> None:
    path = write(tmp_path, "name: x\ntask: skin_check\nseed: 1\nseed: 2\n")
    err = error_of(path)
    assert err.line == 4 and "duplicate key 'seed'" in err.message


def test_missing_file_names_the_file(tmp_path: Path) -> None:
    err = error_of(tmp_path / "nope.yaml")
    assert str(err) == f"{tmp_path / 'nope.yaml'}: no such file"


def test_a_scenario_must_be_a_mapping(tmp_path: Path) -> None:
    assert "mapping" in error_of(write(tmp_path, "- 1\n- 2\n")).message
    assert "mapping" in error_of(write(tmp_path, "")).message


def test_yaml_tags_that_build_objects_are_refused(tmp_path: Path) -> None:
    path = write(tmp_path, "name: !!python/object/apply:os.system ['echo hacked']\ntask: skin_check\n")
    assert error_of(path).line == 1


def test_exponent_floats_parse_as_numbers(tmp_path: Path) -> None:
    s = load_scenario(write(tmp_path, "name: x\ntask: skin_check\nrobot: {fingertips: {spread_m: 3e-3}}\n"))
    assert s.robot.fingertips.spread_m == pytest.approx(0.003)


# --- extra="forbid" at every level ----------------------------------------------------------


def test_every_model_forbids_extra_keys_and_is_frozen() -> None:
    models = [
        m
        for _, m in inspect.getmembers(scenario_module, inspect.isclass)
        if issubclass(m, pydantic.BaseModel) and m.__module__ == scenario_module.__name__
    ]
    assert len(models) >= 17
    for model in models:
        assert model.model_config.get("extra") == "forbid", model
        assert model.model_config.get("frozen") is True, model


LEVELS = {
    "": "",
    "sim": "sim: {physics_hz: 240, bogus: 1}\n",
    "robot": "robot: {bogus: 1}\n",
    "robot.skin": "robot: {skin: {bogus: 1}}\n",
    "robot.fingertips": "robot: {fingertips: {bogus: 1}}\n",
    "robot.ft": "robot: {ft: {bogus: 1}}\n",
    "robot.gripper": "robot: {gripper: {bogus: 1}}\n",
    "world": "world: {bogus: 1}\n",
    "world.table": "world: {table: {bogus: 1}}\n",
    "world.bin": "world: {bin: {bogus: 1}}\n",
    "world.region": "world: {region: {bogus: 1}}\n",
    "world.objects[0]": "world: {objects: [{shape: cylinder, radius: 0.03, height: 0.2, bogus: 1}]}\n",
    "world.objects[1]": "world: {objects: [{shape: cylinder, radius: 0.03, height: 0.2},\n"
    "  {shape: box, size: [0.1, 0.1, 0.1], bogus: 1}]}\n",
    "world.objects[0].fragile": "world: {objects: [{shape: cylinder, radius: 0.03, height: 0.2,\n"
    "  fragile: {break_force_n: 5, bogus: 1}}]}\n",
    "world.objects[2]": "world: {objects: [{shape: box, size: [0.1, 0.1, 0.1]},\n"
    "  {shape: box, size: [0.1, 0.1, 0.1]},\n"
    "  {shape: urdf, path: 'pybullet_data:duck_vhacd.urdf', bogus: 1}]}\n",
    "budget": "budget: {bogus: 1}\n",
}


@pytest.mark.parametrize("level", LEVELS, ids=lambda level: level or "top")
def test_unknown_key_is_rejected_at_every_level(tmp_path: Path, level: str) -> None:
    text = "name: x\ntask: skin_check\n" + (LEVELS[level] or "bogus: 1\n")
    path = write(tmp_path, text)
    err = error_of(path)
    assert err.field == (f"{level}.bogus" if level else "bogus")
    assert err.line == line_number(path, "bogus")


def test_scenarios_are_frozen() -> None:
    s = load_scenario(default_scenario_path())
    with pytest.raises(pydantic.ValidationError):
        s.seed = 3  # type: ignore[misc]
    with pytest.raises(pydantic.ValidationError):
        s.world.objects[0].mass = 1.0  # type: ignore[misc]


# --- checks across fields --------------------------------------------------------------------


@pytest.mark.parametrize(
    ("snippet", "field", "needle"),
    [
        ("sim: {physics_hz: 240, control_hz: 50}", "sim.control_hz", "multiple"),
        ("sim: {physics_hz: 0}", "sim.physics_hz", "greater than 0"),
        ("robot: {gripper: {force_n: 130}}", "robot.gripper.force_n", "120"),
        ("robot: {gripper: {force_n: 20}}", "robot.gripper.force_n", "25"),
        ("robot: {ft: {force_noise_n: 6.0}}", "robot.ft.force_noise_n", "5.5"),
        ("robot: {ft: {torque_noise_nm: 0.6}}", "robot.ft.torque_noise_nm", "0.5"),
        ("world: {region: {x: [0.45, 1.2]}}", "world.region", "on the table"),
        ("world: {region: {x: [0.9, 0.5]}}", "world.region.x", "low < high"),
        ("world: {bin: {position: [0.7, 0.0]}}", "world.bin", "overlaps"),
        ("world: {bin: {size: [0.4, 0.3, 0.15], wall: 0.2}}", "world.bin.wall", "no room"),
        (
            "world: {objects: [{shape: box, size: [0.1, 0.1, 0.1], color: [1, 0, 0]}]}",
            "world.objects[0].color",
            "too few values",
        ),
        ("world: {table: {size: [0.5, 0.5]}}", "world.region", "on the table"),
        ("world: {bin: {size: [0.015, 0.3, 0.15]}}", "world.bin.wall", "no room"),
        (
            "world: {objects: [{shape: box, size: [0.1, 0.1, 0.1]},"
            " {shape: box, size: [0.1, 0.1, 0.1], name: box_0}]}",
            "world.objects",
            "both named 'box_0'",
        ),
    ],
)
def test_values_that_cannot_work_are_rejected(tmp_path: Path, snippet: str, field: str, needle: str) -> None:
    path = write(tmp_path, f"name: x\ntask: skin_check\n{snippet}\n")
    err = error_of(path)
    assert err.field == field
    assert err.line == 3
    assert needle in err.message


def test_resolved_names() -> None:
    s = load_scenario(shipped_scenario_paths()[0].parent / "three_objects.yaml")
    assert s.world.object_names() == ["cylinder_0", "box_1", "cylinder_2"]
    assert load_scenario(default_scenario_path()).world.objects[0].resolved_name(0) == "can"


# --- tasks -----------------------------------------------------------------------------------


def test_unknown_task_lists_the_valid_ones(tmp_path: Path) -> None:
    path = write(tmp_path, BASE.replace("task: skin_check", "task: clear_tabel"))
    load_scenario(path)  # without a registry any name goes
    err = error_of(path, tasks=TASKS)
    assert (err.field, err.line) == ("task", 2)
    assert "clear_tabel" in err.message and "clear_table, explore_table, skin_check" in err.message


def test_unknown_task_in_a_variant(tmp_path: Path) -> None:
    path = write(tmp_path, BASE + "variants:\n  other:\n    task: nope\n")
    err = error_of(path, tasks=TASKS)
    assert (err.field, err.line) == ("variants.other.task", line_number(path, "nope"))


# --- variants --------------------------------------------------------------------------------

VARIANTS = """\
robot:
  skin: {update_hz: 50, noise_std: 0.5}
skills: {grasp: {speed: 0.1}}
variants:
  haptic:
    skills: {grasp: {haptic_feedback: true}}
    robot: {skin: {noise_std: 0.2}}
  one_object:
    seed: 5
    world:
      objects:
        - {shape: box, size: [0.05, 0.05, 0.2]}
"""


def test_variant_merge(tmp_path: Path) -> None:
    base = load_scenario(write(tmp_path, BASE + VARIANTS))
    assert base.with_variant(None) is base
    haptic = base.with_variant("haptic")
    assert haptic.skills == {"grasp": {"speed": 0.1, "haptic_feedback": True}}
    assert (haptic.robot.skin.noise_std, haptic.robot.skin.update_hz) == (0.2, 50.0)
    assert haptic.world == base.world and haptic.name == base.name
    assert haptic.summary() == {**base.summary(), "variant": "haptic"}
    one = base.with_variant("one_object")
    assert one.seed == 5 and one.world.object_names() == ["box_0"]  # lists are replaced whole
    assert base.skills == {"grasp": {"speed": 0.1}}  # the base is untouched
    assert one.with_variant("haptic").seed == 5


def test_unknown_variant_lists_the_valid_ones(tmp_path: Path) -> None:
    base = load_scenario(write(tmp_path, BASE + VARIANTS))
    with pytest.raises(ScenarioError, match=r"unknown variant 'blind' \(valid: haptic, one_object\)"):
        base.with_variant("blind")
    with pytest.raises(ScenarioError, match="none defined"):
        load_scenario(write(tmp_path, BASE, "plain.yaml")).with_variant("haptic")


def test_bad_variant_field_reports_its_line(tmp_path: Path) -> None:
    path = write(tmp_path, BASE + VARIANTS.replace("noise_std: 0.2", "noise_sdt: 0.2"))
    err = error_of(path)
    assert err.field == "variants.haptic.robot.skin.noise_sdt"
    assert err.line == line_number(path, "noise_sdt")
    assert "did you mean 'noise_std'" in err.message


def test_bad_variant_value_inside_a_replaced_list(tmp_path: Path) -> None:
    path = write(tmp_path, BASE + VARIANTS.replace("[0.05, 0.05, 0.2]", "[0.05, 0.05, -0.2]"))
    err = error_of(path)
    assert err.field == "variants.one_object.world.objects[0].size[2]"
    assert err.line == line_number(path, "-0.2")


def test_variant_that_breaks_a_base_rule_says_so(tmp_path: Path) -> None:
    path = write(tmp_path, BASE + "variants:\n  fast:\n    sim: {physics_hz: 250}\n")
    err = error_of(path)
    assert err.field == "variants.fast.sim.control_hz" and "multiple" in err.message
    assert err.line == line_number(path, "physics_hz: 250")


@pytest.mark.parametrize("key", ["name", "variants"])
def test_variant_cannot_override_name_or_variants(tmp_path: Path, key: str) -> None:
    path = write(tmp_path, BASE + f"variants:\n  v:\n    seed: 1\n    {key}: {{}}\n")
    err = error_of(path)
    assert (err.field, err.line) == (f"variants.v.{key}", line_number(path, f"{key}: {{}}"))


# --- URDF objects ----------------------------------------------------------------------------


def test_urdf_from_pybullet_data(tmp_path: Path) -> None:
    s = load_scenario(
        write(
            tmp_path,
            "name: x\ntask: t\nworld: {objects: [{shape: urdf, path: 'pybullet_data:duck_vhacd.urdf'}]}\n",
        )
    )
    obj = s.world.objects[0]
    assert obj.resolved_path() == (Path(pybullet_data.getDataPath()) / "duck_vhacd.urdf").resolve()
    assert obj.path == str(obj.resolved_path())  # ready for loadURDF
    assert obj.resolved_path().is_file() and obj.mass is None and obj.resolved_name(0) == "urdf_0"


def test_urdf_relative_to_the_scenario_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "models").mkdir()
    (tmp_path / "models" / "thing.urdf").write_text("<robot name='thing'/>")
    (tmp_path / "scenarios").mkdir()
    text = (
        "name: x\ntask: t\nworld: {objects: [{shape: urdf, path: ../models/thing.urdf, scale: [0.9, 1.1]}]}\n"
    )
    text += "variants: {big: {seed: 3}}\n"
    path = write(tmp_path / "scenarios", text)
    monkeypatch.chdir(tmp_path / "models")  # not the scenario's folder
    s = load_scenario(path)
    expected = (tmp_path / "scenarios" / ".." / "models" / "thing.urdf").resolve()
    assert s.world.objects[0].resolved_path().resolve() == expected
    assert s.with_variant("big").world.objects[0].resolved_path().resolve() == expected
    copied = pickle.loads(pickle.dumps(s))  # worker processes get scenarios by pickle
    assert copied.world.objects[0].resolved_path().resolve() == expected and copied.source == s.source


@pytest.mark.parametrize("urdf", ["missing.urdf", "pybullet_data:no_such_duck.urdf"])
def test_missing_urdf_names_the_path_line(tmp_path: Path, urdf: str) -> None:
    text = (
        f"name: x\ntask: t\nworld:\n  objects:\n    - shape: urdf\n      scale: 1.0\n      path: '{urdf}'\n"
    )
    path = write(tmp_path, text)
    err = error_of(path)
    assert (err.field, err.line) == ("world.objects[0].path", 7)
    assert "no such file" in err.message


def test_urdf_must_be_a_urdf(tmp_path: Path) -> None:
    (tmp_path / "mesh.obj").write_text("v 0 0 0\n")
    err = error_of(write(tmp_path, "name: x\ntask: t\nworld: {objects: [{shape: urdf, path: mesh.obj}]}\n"))
    assert err.field == "world.objects[0].path" and ".urdf" in err.message


# --- ranges ----------------------------------------------------------------------------------


def test_range_sampling_is_deterministic_for_a_seeded_rng() -> None:
    values = [0.3, (0.1, 0.2), (-180.0, 180.0), (0.5, 0.5)]
    first = [sample(v, np.random.default_rng(7)) for v in values]
    again = [sample(v, np.random.default_rng(7)) for v in values]
    assert first == again
    assert first[0] == 0.3 and 0.1 <= first[1] <= 0.2 and first[3] == 0.5
    rng = np.random.default_rng(1)
    draws = [sample((0.1, 0.2), rng) for _ in range(200)]
    assert min(draws) >= 0.1 and max(draws) <= 0.2 and len(set(draws)) == 200
    assert [sample((0.1, 0.2), np.random.default_rng(8)) for _ in range(2)] != first[1:2] * 2


def test_a_fixed_number_does_not_consume_the_rng() -> None:
    rng = np.random.default_rng(3)
    sample(0.3, rng)
    assert rng.uniform() == np.random.default_rng(3).uniform()
    assert bounds(0.3) == (0.3, 0.3) and bounds((0.1, 0.2)) == (0.1, 0.2)


def test_ranges_round_trip_through_a_dump(tmp_path: Path) -> None:
    s = load_scenario(shipped_scenario_paths()[0].parent / "explore.yaml")
    assert s.world.objects[0].radius == (0.03, 0.045)
    again = Scenario.model_validate(s.model_dump(mode="json"))
    assert again.model_dump() == s.model_dump()


# --- the line-aware YAML loader --------------------------------------------------------------


def test_yaml_lines_follow_anchors_and_merge_keys() -> None:
    doc = load_yaml("base: &b {x: 1, y: 2}\nother:\n  <<: *b\n  y: 3\n")
    assert doc.data == {"base": {"x": 1, "y": 2}, "other": {"x": 1, "y": 3}}
    assert doc.line_of(("other", "y")) == 4
    assert doc.line_of(("other", "x")) == 1
    assert doc.line_of(("other", "z")) == 2

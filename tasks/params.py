"""Per-skill parameters from a scenario's `skills:` section, validated with file and line."""

from __future__ import annotations

from typing import TypeVar

from pydantic import BaseModel, ValidationError

from worlds.scenario import Scenario, ScenarioError
from worlds.yaml_lines import load_yaml

P = TypeVar("P", bound=BaseModel)


def skill_params(scenario: Scenario, skill: str, model: type[P]) -> P:
    """The skill's parameter model with the scenario's overrides applied.

    Raises:
        ScenarioError: an unknown or invalid parameter, naming the file, line and field path.
    """
    try:
        return model.model_validate(scenario.skill_params(skill))
    except ValidationError as exc:
        error = exc.errors()[0]
        loc = ("skills", skill, *error["loc"])
        field = ".".join(str(p) for p in loc)
        message = "unknown field" if error["type"] == "extra_forbidden" else error["msg"]
        line = None
        source = scenario.source
        if source is not None and source.exists():
            line = load_yaml(source.read_text()).line_of(loc, key=error["type"] == "extra_forbidden")
        file = scenario.summary()["source"] or (str(source) if source else None)
        more = len(exc.errors()) - 1
        raise ScenarioError(message, file=file, line=line, field=field, more=more) from None

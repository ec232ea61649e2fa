"""The scenario: one YAML file that says what an episode is.

A scenario names the task, the base seed, the robot's sensor and gripper
settings, the workcell (table, bin, the region where objects stand), the objects
and how they are randomized, per-skill parameter overrides, the robot-time
budget, and named variants (overrides compared side by side in trials).

Every model forbids unknown keys and is frozen. Wherever randomization makes
sense a value may be a number or a ``[low, high]`` range (`Range`), drawn with
`sample` from the episode's seeded generator by the scene builder.

`load_scenario` validates a file and raises `ScenarioError` with ONE line that
names the file, the line and the field path, e.g.::

    worlds/scenarios/bad.yaml:12: world.objects[1].radius: Input should be a number or a [low, high] range

All variants are validated at load time too; `Scenario.with_variant` applies one.

Units are SI (m, kg, N, s) unless a name says otherwise (``yaw_deg``,
``drift_per_min``); pad pressures are in Pa.
"""

from __future__ import annotations

import copy
import difflib
import types
import typing
from collections.abc import Callable, Collection, Mapping
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import pybullet_data
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    PrivateAttr,
    ValidationError,
    ValidationInfo,
    field_validator,
)
from pydantic_core import PydanticCustomError

from worlds.yaml_lines import Path_, YamlDocument, YamlError, load_yaml

__all__ = [
    "BinConfig",
    "BoxSpec",
    "BudgetConfig",
    "CylinderSpec",
    "FTConfig",
    "FingertipConfig",
    "FragileConfig",
    "GripperConfig",
    "ObjectSpec",
    "Range",
    "RangeValue",
    "RegionConfig",
    "RobotConfig",
    "Scenario",
    "ScenarioError",
    "SimConfig",
    "SkinConfig",
    "TableConfig",
    "UrdfSpec",
    "WorldConfig",
    "bounds",
    "default_scenario_path",
    "load_scenario",
    "sample",
    "shipped_scenario_paths",
]

SCENARIO_DIR = Path(__file__).parent / "scenarios"
PYBULLET_DATA_PREFIX = "pybullet_data:"

# The datasheet accuracy of the wrist F/T sensor (seed 002, 3.1.1): a simulated
# sensor noisier than the real one would make the simulation pessimistic for no reason.
FT_FORCE_ACCURACY_N = 5.5
FT_TORQUE_ACCURACY_NM = 0.5
# OnRobot RG6 datasheet grip force.
GRIPPER_FORCE_RANGE_N = (25.0, 120.0)

_TOLERANCE = 1e-9


# ---------------------------------------------------------------------------------------------
# Errors


class ScenarioError(Exception):
    """A scenario that cannot be used, told in one line.

    Attributes:
        message: what is wrong.
        file: the scenario file as the user named it, or None.
        line: the 1-based line to blame, or None.
        field: the field path (``world.objects[1].radius``), or None.
        more: how many further errors pydantic found (reported as ``(+N more)``).
    """

    def __init__(
        self,
        message: str,
        *,
        file: str | None = None,
        line: int | None = None,
        field: str | None = None,
        more: int = 0,
    ) -> None:
        super().__init__(message)
        self.message = message
        self.file = file
        self.line = line
        self.field = field
        self.more = more

    def __str__(self) -> str:
        where = ""
        if self.file is not None:
            where = self.file if self.line is None else f"{self.file}:{self.line}"
        parts = [p for p in (where, self.field) if p]
        text = self.message + (f" (+{self.more} more)" if self.more else "")
        return ": ".join([*parts, text])


# ---------------------------------------------------------------------------------------------
# Values that may be randomized

RangeValue = float | tuple[float, float]
"""A validated `Range`: a fixed number or an inclusive ``(low, high)`` to draw from."""


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _range_check(ge: float | None = None, gt: float | None = None) -> Callable[[object], RangeValue]:
    def check(value: object) -> RangeValue:
        if _is_number(value):
            numbers = (float(value),)  # type: ignore[arg-type]
        elif isinstance(value, list | tuple) and len(value) == 2 and all(_is_number(v) for v in value):
            numbers = (float(value[0]), float(value[1]))
            if numbers[0] > numbers[1]:
                raise PydanticCustomError(
                    "range_order",
                    "range [{low}, {high}] has low > high",
                    {"low": value[0], "high": value[1]},
                )
        else:
            raise PydanticCustomError("range_type", "Input should be a number or a [low, high] range")
        for n in numbers:
            if gt is not None and not n > gt:
                raise PydanticCustomError("range_bound", "Input should be greater than {gt}", {"gt": gt})
            if ge is not None and not n >= ge:
                raise PydanticCustomError(
                    "range_bound", "Input should be greater than or equal to {ge}", {"ge": ge}
                )
        return numbers[0] if len(numbers) == 1 else numbers  # type: ignore[return-value]

    return check


Range = Annotated[RangeValue, BeforeValidator(_range_check())]
"""A number or ``[low, high]`` (low <= high) in YAML."""
PositiveRange = Annotated[RangeValue, BeforeValidator(_range_check(gt=0.0))]
NonNegativeRange = Annotated[RangeValue, BeforeValidator(_range_check(ge=0.0))]


def sample(value: RangeValue, rng: np.random.Generator) -> float:
    """Draw a value: a number is returned as is (without touching ``rng``), a range uniformly.

    Args:
        value: a validated `Range`.
        rng: the episode's seeded generator.
    """
    if isinstance(value, tuple):
        low, high = value
        return float(rng.uniform(low, high))
    return float(value)


def bounds(value: RangeValue) -> tuple[float, float]:
    """The smallest and largest value a `Range` can take (for sizing and checks)."""
    if isinstance(value, tuple):
        return float(value[0]), float(value[1])
    return float(value), float(value)


def _check_interval(value: tuple[float, float]) -> tuple[float, float]:
    if not value[0] < value[1]:
        raise PydanticCustomError(
            "interval_order", "interval [{low}, {high}] needs low < high", {"low": value[0], "high": value[1]}
        )
    return value


Interval = Annotated[tuple[float, float], AfterValidator(_check_interval)]
"""A fixed ``[low, high]`` with low < high (not randomized)."""
Positive = Annotated[float, Field(gt=0.0)]
NonNegative = Annotated[float, Field(ge=0.0)]
Unit = Annotated[float, Field(ge=0.0, le=1.0)]


class _Model(BaseModel):
    # Defaults are validated too: a default (control_hz, region) can clash with a given field.
    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)


# ---------------------------------------------------------------------------------------------
# Simulation and robot


class SimConfig(_Model):
    """Physics and control rates: the tree ticks every ``physics_hz // control_hz`` steps.

    `solver_iterations`: PyBullet's constraint solver iterations per step. A step with an
    object gripped costs about 2 us per iteration (460 us at 150, 350 us at 100; the free arm
    converges early and costs the same at any count). STACK_NOTES measured grasps holding at
    150. At 100 (three_objects, seeds 7-56, both variants) the softer contacts toppled 6
    objects, against 3 at 150, and 3 grasp attempts of 297 failed, against none: a quarter
    off the steps that touch something (a seventh of an episode's) is not worth that.
    """

    physics_hz: int = Field(240, gt=0)
    control_hz: int = Field(60, gt=0)
    solver_iterations: int = Field(150, gt=0)

    @field_validator("control_hz")
    @classmethod
    def _divides_physics(cls, control_hz: int, info: ValidationInfo) -> int:
        physics_hz = info.data.get("physics_hz")
        if physics_hz is not None and physics_hz % control_hz:
            raise PydanticCustomError(
                "rate_ratio",
                "physics_hz ({physics_hz}) must be a multiple of control_hz ({control_hz})",
                {"physics_hz": physics_hz, "control_hz": control_hz},
            )
        return control_hz


class SkinConfig(_Model):
    """The AIRSKIN pads: pressure = baseline + gain x summed normal force, lagged, drifting, noisy.

    Attributes:
        update_hz: the rate at which all pads are sampled.
        noise_std: Gaussian noise on each sample, Pa (0.5 Pa / 10 Pa/N = 0.05 N, the
            level that keeps a 0.25 N detection threshold free of false stops).
        gain: Pa per N of summed normal contact force.
        lag_s: time constant of the first-order lag of the air chamber.
        drift_per_min: slow baseline drift (the pad warms up), Pa per minute.
        baseline: each pad's resting pressure, Pa; a range gives each pad its own.
        stiffness: contact stiffness of the soft pad, N/m per contact point; 0 makes the
            pads rigid. 1000 gives a flat touch (four contact points) about 0.4 N/mm: at
            3000 a pad lowered onto a 15 N glass at 8 cm/s broke it before the 25 Hz pad
            could stop the arm.
    """

    update_hz: float = Field(25.0, gt=0.0)
    noise_std: NonNegative = 0.5
    gain: Positive = 10.0
    lag_s: NonNegative = 0.02
    drift_per_min: float = 1.0
    baseline: PositiveRange = (180.0, 220.0)
    stiffness: NonNegative = 1000.0


class FingertipConfig(_Model):
    """The taxel grid on each finger pad (13 x 6 matches T-SPoE's features).

    Attributes:
        rows: taxels along the finger.
        cols: taxels across the finger.
        noise_std: Gaussian noise per taxel, N.
        spread_m: standard deviation of the kernel that spreads a contact's force
            onto the taxels around it.
        update_hz: sampling rate of the grids.
    """

    rows: int = Field(13, ge=1)
    cols: int = Field(6, ge=1)
    noise_std: NonNegative = 0.02
    spread_m: Positive = 0.003
    update_hz: float = Field(100.0, gt=0.0)


class FTConfig(_Model):
    """The wrist force/torque sensor.

    The noise is the standard deviation of Gaussian noise on each axis. The
    datasheet accuracy (5.5 N, 0.5 Nm) bounds it: a value above is rejected. A
    rate above the physics rate means one sample per physics step.
    """

    force_noise_n: float = Field(1.0, ge=0.0, le=FT_FORCE_ACCURACY_N)
    torque_noise_nm: float = Field(0.05, ge=0.0, le=FT_TORQUE_ACCURACY_NM)
    update_hz: float = Field(500.0, gt=0.0)


class GripperConfig(_Model):
    """The RG6 closing: finger speed and the force it stops at (25-120 N, datasheet)."""

    speed_m_s: Positive = 0.1
    force_n: float = Field(40.0, ge=GRIPPER_FORCE_RANGE_N[0], le=GRIPPER_FORCE_RANGE_N[1])


class RobotConfig(_Model):
    """The robot's senses and gripper; its shape lives in `robots.model`."""

    skin: SkinConfig = Field(default_factory=SkinConfig)
    fingertips: FingertipConfig = Field(default_factory=FingertipConfig)
    ft: FTConfig = Field(default_factory=FTConfig)
    gripper: GripperConfig = Field(default_factory=GripperConfig)


# ---------------------------------------------------------------------------------------------
# World


class TableConfig(_Model):
    """The table, in the world frame whose origin is the robot's base.

    Attributes:
        size: x, y extent of the top.
        center: x, y of the top's centre.
        height: z of the top relative to the robot's base plane.
        friction: lateral friction of the top.
    """

    size: tuple[Positive, Positive] = (1.2, 0.9)
    center: tuple[float, float] = (0.45, 0.0)
    height: float = 0.0
    friction: NonNegative = 0.6

    def contains(self, x: tuple[float, float], y: tuple[float, float]) -> bool:
        """Whether the rectangle ``x`` by ``y`` lies on the top."""
        (cx, cy), (sx, sy) = self.center, self.size
        return (
            x[0] >= cx - sx / 2 - _TOLERANCE
            and x[1] <= cx + sx / 2 + _TOLERANCE
            and y[0] >= cy - sy / 2 - _TOLERANCE
            and y[1] <= cy + sy / 2 + _TOLERANCE
        )


class RegionConfig(_Model):
    """Where objects may stand: x and y intervals in the world frame; it must lie on the table.

    ``max_height``: the tallest object that may stand there, the size class the robot is
    told (the sweeps hover, and tops are felt for, below it); every object must fit it.
    """

    x: Interval = (0.45, 1.0)
    y: Interval = (-0.45, 0.45)
    max_height: Positive = 0.25


class BinConfig(_Model):
    """The open bin objects are placed in.

    Attributes:
        position: x, y of the bin's centre, standing at table height.
        size: outer x, y, z.
        wall: wall thickness (less than half of x and y).
    """

    position: tuple[float, float] = (-0.1, 0.8)
    size: tuple[Positive, Positive, Positive] = (0.4, 0.3, 0.15)
    wall: Positive = 0.01

    @field_validator("wall")
    @classmethod
    def _wall_fits(cls, wall: float, info: ValidationInfo) -> float:
        size = info.data.get("size")
        if size is not None and 2 * wall >= min(size[0], size[1]):
            raise PydanticCustomError("bin_wall", "wall {wall} leaves no room inside the bin", {"wall": wall})
        return wall

    def footprint(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """The bin's x and y intervals."""
        (px, py), (sx, sy, _) = self.position, self.size
        return (px - sx / 2, px + sx / 2), (py - sy / 2, py + sy / 2)


class FragileConfig(_Model):
    """A fragile object breaks when the contact force on it exceeds ``break_force_n`` (the judge)."""

    break_force_n: Positive


class _ObjectSpec(_Model):
    name: str | None = Field(None, min_length=1)
    friction: NonNegativeRange = 1.0
    fragile: FragileConfig | None = None
    color: tuple[Unit, Unit, Unit, Unit] | None = None

    def resolved_name(self, index: int) -> str:
        """The object's name: its ``name``, else ``<shape>_<index>`` (index in the object list)."""
        return self.name if self.name is not None else f"{self.shape}_{index}"  # type: ignore[attr-defined]


class CylinderSpec(_ObjectSpec):
    """An upright cylinder. Its yaw is invisible to the physics, so it defaults to 0."""

    shape: Literal["cylinder"]
    radius: PositiveRange
    height: PositiveRange
    mass: PositiveRange = 0.3
    yaw_deg: Range = 0.0


class BoxSpec(_ObjectSpec):
    """A box standing on its x-y face; ``size`` is x, y, z.

    ``yaw_deg`` defaults to ``[-180, 180]``: an object placed by the seed faces a
    random direction unless the scenario says otherwise.
    """

    shape: Literal["box"]
    size: tuple[PositiveRange, PositiveRange, PositiveRange]
    mass: PositiveRange = 0.3
    yaw_deg: Range = (-180.0, 180.0)


class UrdfSpec(_ObjectSpec):
    """An object from a URDF file, loaded upright as the file describes it.

    ``path`` is written as ``pybullet_data:NAME`` (a file shipped with pybullet) or
    a path relative to the scenario file's folder; validation resolves it to an
    absolute path (so ``path`` is ready for ``loadURDF``) and fails if the file is
    missing. The file is only ever read by PyBullet's URDF parser, never executed.
    ``mass`` None keeps the file's mass. ``yaw_deg`` defaults to ``[-180, 180]``
    as for boxes.
    """

    shape: Literal["urdf"]
    path: str = Field(min_length=1)
    scale: PositiveRange = 1.0
    mass: PositiveRange | None = None
    yaw_deg: Range = (-180.0, 180.0)

    @field_validator("path")
    @classmethod
    def _resolve(cls, path: str, info: ValidationInfo) -> str:
        file = _urdf_file(path, _context_dir(info))
        if not file.is_file():
            raise PydanticCustomError("urdf_missing", "no such file: {file}", {"file": str(file)})
        if file.suffix.lower() != ".urdf":
            raise PydanticCustomError("urdf_suffix", "not a .urdf file: {file}", {"file": str(file)})
        return str(file)

    def resolved_path(self) -> Path:
        """The URDF file (``path``, already resolved at validation)."""
        return Path(self.path)


def _context_dir(info: ValidationInfo) -> Path | None:
    context = info.context if isinstance(info.context, Mapping) else {}
    base_dir = context.get("base_dir")
    return Path(base_dir) if base_dir is not None else None


def _urdf_file(path: str, base_dir: Path | None) -> Path:
    if path.startswith(PYBULLET_DATA_PREFIX):
        return Path(pybullet_data.getDataPath()) / path[len(PYBULLET_DATA_PREFIX) :]
    file = Path(path).expanduser()
    if not file.is_absolute():
        file = (base_dir if base_dir is not None else Path.cwd()) / file
    return file.resolve()


ObjectSpec = Annotated[CylinderSpec | BoxSpec | UrdfSpec, Field(discriminator="shape")]
"""One object of the world, told apart by ``shape``."""


class WorldConfig(_Model):
    """The workcell the robot knows (table, bin) and the objects it does not.

    Objects are placed by the episode's seed: at random in ``region``, at least
    ``min_spacing`` apart (centre to centre), standing upright.
    """

    table: TableConfig = Field(default_factory=TableConfig)
    region: RegionConfig = Field(default_factory=RegionConfig)
    bin: BinConfig = Field(default_factory=BinConfig)
    min_spacing: NonNegative = 0.15
    objects: list[ObjectSpec] = Field(default_factory=list)

    @field_validator("region")
    @classmethod
    def _region_on_table(cls, region: RegionConfig, info: ValidationInfo) -> RegionConfig:
        table = info.data.get("table")
        if table is not None and not table.contains(region.x, region.y):
            (cx, cy), (sx, sy) = table.center, table.size
            raise PydanticCustomError(
                "region_off_table",
                "region x {x} y {y} must lie on the table (x {tx}, y {ty})",
                {
                    "x": list(region.x),
                    "y": list(region.y),
                    "tx": [round(cx - sx / 2, 6), round(cx + sx / 2, 6)],
                    "ty": [round(cy - sy / 2, 6), round(cy + sy / 2, 6)],
                },
            )
        return region

    @field_validator("bin")
    @classmethod
    def _bin_outside_region(cls, bin_: BinConfig, info: ValidationInfo) -> BinConfig:
        region = info.data.get("region")
        if region is not None:
            bx, by = bin_.footprint()
            if bx[0] < region.x[1] and region.x[0] < bx[1] and by[0] < region.y[1] and region.y[0] < by[1]:
                raise PydanticCustomError("bin_in_region", "the bin overlaps the region where objects stand")
        return bin_

    @field_validator("objects")
    @classmethod
    def _within_size_class(
        cls, objects: list[CylinderSpec | BoxSpec | UrdfSpec], info: ValidationInfo
    ) -> list[CylinderSpec | BoxSpec | UrdfSpec]:
        region = info.data.get("region")
        if region is None:
            return objects
        for index, obj in enumerate(objects):
            height = obj.size[2] if isinstance(obj, BoxSpec) else getattr(obj, "height", None)
            tallest = bounds(height)[1] if height is not None else 0.0  # a URDF's is its own
            if tallest > region.max_height + _TOLERANCE:
                raise PydanticCustomError(
                    "taller_than_region",
                    "object {index} ('{name}') may be {height} m tall, above region.max_height {max}",
                    {
                        "index": index,
                        "name": obj.resolved_name(index),
                        "height": tallest,
                        "max": region.max_height,
                        "at": (index, "size" if isinstance(obj, BoxSpec) else "height"),
                    },
                )
        return objects

    @field_validator("objects")
    @classmethod
    def _unique_names(
        cls, objects: list[CylinderSpec | BoxSpec | UrdfSpec]
    ) -> list[CylinderSpec | BoxSpec | UrdfSpec]:
        seen: dict[str, int] = {}
        for index, obj in enumerate(objects):
            name = obj.resolved_name(index)
            if name in seen:
                raise PydanticCustomError(
                    "duplicate_name",
                    "objects {first} and {second} are both named '{name}'",
                    {"first": seen[name], "second": index, "name": name},
                )
            seen[name] = index
        return objects

    def object_names(self) -> list[str]:
        """The resolved name of every object, in order."""
        return [obj.resolved_name(i) for i, obj in enumerate(self.objects)]


class BudgetConfig(_Model):
    """What an episode may spend: robot time is simulated seconds."""

    robot_time_s: Positive = 600.0


# ---------------------------------------------------------------------------------------------
# The scenario

_NOT_OVERRIDABLE = ("name", "variants")


class Scenario(_Model):
    """One validated scenario file.

    Attributes:
        name: the scenario's name.
        task: a registered task (checked by `load_scenario` when given the registry).
        seed: base seed; episode k of a trial set uses ``seed + k``.
        description: free text.
        sim: physics and control rates.
        robot: sensor and gripper settings.
        world: table, bin, region and objects.
        skills: per-skill parameter overrides, ``{skill: {param: value}}``, checked by each skill.
        budget: the robot-time budget of an episode.
        variants: named overrides of any field except ``name`` and ``variants``,
            deep-merged by `with_variant` (mappings merge key by key; lists and
            scalars are replaced whole).
    """

    name: str = Field(min_length=1)
    task: str = Field(min_length=1)
    seed: int = Field(0, ge=0)
    description: str = ""
    sim: SimConfig = Field(default_factory=SimConfig)
    robot: RobotConfig = Field(default_factory=RobotConfig)
    world: WorldConfig = Field(default_factory=WorldConfig)
    skills: dict[str, dict[str, Any]] = Field(default_factory=dict)
    budget: BudgetConfig = Field(default_factory=BudgetConfig)
    variants: dict[str, dict[str, Any]] = Field(default_factory=dict)
    _source: Path | None = PrivateAttr(None)
    _source_as_given: str | None = PrivateAttr(None)
    _variant: str | None = PrivateAttr(None)

    @property
    def source(self) -> Path | None:
        """The file the scenario was loaded from (relative paths resolve against its folder)."""
        return self._source

    @property
    def variant(self) -> str | None:
        """The variant applied by `with_variant`, or None for the base scenario."""
        return self._variant

    def skill_params(self, skill: str) -> dict[str, Any]:
        """The overrides for one skill (empty when there are none)."""
        return dict(self.skills.get(skill, {}))

    def with_variant(self, name: str | None) -> Scenario:
        """The scenario with variant ``name`` deep-merged in and re-validated.

        Args:
            name: a key of ``variants``; None returns the base scenario itself.

        Raises:
            ScenarioError: no such variant (the message lists the valid names), or
                the merged scenario is invalid.
        """
        if name is None:
            return self
        file = self._source_as_given
        if name not in self.variants:
            valid = ", ".join(sorted(self.variants)) or "none defined"
            raise ScenarioError(f"unknown variant '{name}' (valid: {valid})", file=file, field="variants")
        base = self.model_dump(mode="python")
        merged = _merge_variant(base, self.variants[name])
        try:
            scenario = Scenario.model_validate(merged, context=_context(self._source))
        except ValidationError as exc:
            raise _from_validation(exc, merged, file=file, doc=None, variant=None) from None
        scenario._source = self._source
        scenario._source_as_given = self._source_as_given
        scenario._variant = name
        return scenario

    def summary(self) -> dict[str, Any]:
        """What the episode record keeps about its scenario.

        ``source`` is the path as it was given to `load_scenario` (so that two
        clones of the project write the same record), None if not loaded from a file.
        """
        return {
            "name": self.name,
            "task": self.task,
            "seed": self.seed,
            "variant": self._variant,
            "source": self._source_as_given,
        }


def default_scenario_path() -> Path:
    """The scenario ``python main.py run`` uses when none is given."""
    return SCENARIO_DIR / "default.yaml"


def shipped_scenario_paths() -> list[Path]:
    """Every scenario shipped in ``worlds/scenarios/``, sorted by name."""
    return sorted(SCENARIO_DIR.glob("*.yaml"))


def load_scenario(path: str | Path, tasks: Collection[str] | None = None) -> Scenario:
    """Read and validate a scenario file, and every variant in it.

    Args:
        path: the YAML file; error messages name it as given.
        tasks: the registered task names; when given, an unknown ``task`` (also in
            a variant) is an error that lists them.

    Raises:
        ScenarioError: the file is missing, is not YAML, or does not validate.
    """
    file = str(path)
    source = Path(path)
    try:
        text = source.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError("no such file", file=file) from None
    except IsADirectoryError:
        raise ScenarioError("is a directory, not a scenario file", file=file) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"cannot read: {exc}", file=file) from None
    try:
        doc = load_yaml(text)
    except YamlError as exc:
        raise ScenarioError(exc.message, file=file, line=exc.line) from None
    if not isinstance(doc.data, dict):
        raise ScenarioError("a scenario must be a YAML mapping (name: ..., task: ...)", file=file, line=1)

    source = source.resolve()
    context = _context(source)
    try:
        scenario = Scenario.model_validate(doc.data, context=context)
    except ValidationError as exc:
        raise _from_validation(exc, doc.data, file=file, doc=doc, variant=None) from None
    scenario._source = source
    scenario._source_as_given = file

    if tasks is not None:
        _check_task(scenario.task, tasks, file, doc.line_of(("task",)), "task")
    for name, overrides in scenario.variants.items():
        for key in _NOT_OVERRIDABLE:
            if key in overrides:
                raise ScenarioError(
                    f"a variant cannot override '{key}'",
                    file=file,
                    line=doc.line_of(("variants", name, key), key=True),
                    field=_format_path(("variants", name, key)),
                )
        merged = _merge_variant(doc.data, overrides)
        try:
            varied = Scenario.model_validate(merged, context=context)
        except ValidationError as exc:
            raise _from_validation(exc, merged, file=file, doc=doc, variant=name) from None
        if tasks is not None and "task" in overrides:
            path_ = ("variants", name, "task")
            _check_task(varied.task, tasks, file, doc.line_of(path_), _format_path(path_))
    return scenario


def _check_task(task: str, tasks: Collection[str], file: str, line: int | None, field: str) -> None:
    if task not in tasks:
        valid = ", ".join(sorted(tasks)) or "none registered"
        raise ScenarioError(f"unknown task '{task}' (valid: {valid})", file=file, line=line, field=field)


def _context(source: Path | None) -> dict[str, Any]:
    return {"base_dir": source.parent if source is not None else None}


def _merge_variant(base: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    merged = _deep_merge(base, overrides)
    merged["variants"] = copy.deepcopy(base.get("variants", {}))
    return merged


def _deep_merge(base: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    merged = copy.deepcopy(dict(base))
    for key, value in overrides.items():
        if isinstance(value, Mapping) and isinstance(merged.get(key), Mapping):
            merged[key] = _deep_merge(merged[key], value)
        else:
            merged[key] = copy.deepcopy(value)
    return merged


# ---------------------------------------------------------------------------------------------
# From pydantic's errors to one line


def _format_path(path: Path_) -> str:
    out = ""
    for part in path:
        if isinstance(part, int) and not isinstance(part, bool):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else str(part)
    return out


def _data_path(loc: tuple[str | int, ...], data: Any) -> Path_:
    """Pydantic's ``loc`` without the tags it inserts for discriminated unions."""
    path: list[str | int] = []
    node = data
    for part in loc:
        if part == "[key]":
            break
        if isinstance(node, Mapping) and part not in node and node.get("shape") == part:
            continue  # the union's tag ("cylinder"), not a key of the data
        path.append(part)
        if isinstance(node, Mapping):
            node = node.get(part)
        elif isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node):
            node = node[part]
        else:
            node = None
    return tuple(path)


def _unwrap(annotation: Any) -> list[Any]:
    """The concrete types inside Annotated / Optional / unions."""
    origin = typing.get_origin(annotation)
    if origin is Annotated:
        return _unwrap(typing.get_args(annotation)[0])
    if origin in (typing.Union, types.UnionType):
        return [t for arg in typing.get_args(annotation) for t in _unwrap(arg)]
    return [annotation]


def _models_at(loc: tuple[str | int, ...]) -> list[type[BaseModel]]:
    """The models whose fields may sit at ``loc`` (pydantic's loc, tags included)."""
    current: list[Any] = [Scenario]
    for part in loc:
        following: list[Any] = []
        for annotation in current:
            for kind in _unwrap(annotation):
                origin, args = typing.get_origin(kind), typing.get_args(kind)
                if isinstance(kind, type) and issubclass(kind, BaseModel):
                    if isinstance(part, str) and part in kind.model_fields:
                        following.append(kind.model_fields[part].annotation)
                    elif "shape" in kind.model_fields and part in typing.get_args(
                        kind.model_fields["shape"].annotation
                    ):
                        following.append(kind)  # the union's tag selects this model
                elif origin is list and isinstance(part, int):
                    following.append(args[0])
                elif origin is tuple and isinstance(part, int) and part < len(args):
                    following.append(args[part])
                elif origin is dict:
                    following.append(args[1])
        current = following
    return [k for a in current for k in _unwrap(a) if isinstance(k, type) and issubclass(k, BaseModel)]


def _message(error: Any) -> str:
    kind, loc = error["type"], error["loc"]
    if kind == "extra_forbidden":
        valid = sorted({f for model in _models_at(loc[:-1]) for f in model.model_fields})
        close = difflib.get_close_matches(str(loc[-1]), valid, n=1)
        if close:
            return f"unknown field (did you mean '{close[0]}'?)"
        return f"unknown field (valid: {', '.join(valid)})" if valid else "unknown field"
    if kind == "missing":
        return "missing required field"
    if kind == "union_tag_invalid":
        ctx = error.get("ctx", {})
        expected = str(ctx.get("expected_tags", "")).replace("'", "")
        return f"unknown shape '{ctx.get('tag')}' (valid: {expected})"
    if kind == "union_tag_not_found":
        return "missing 'shape' (cylinder, box or urdf)"
    message = str(error["msg"])
    return message.removeprefix("Value error, ")


def _from_validation(
    exc: ValidationError, data: Any, *, file: str | None, doc: YamlDocument | None, variant: str | None
) -> ScenarioError:
    """The first error by line, located in the file (inside the variant when it came from one).

    Missing fields rank after the other errors: a typo'd key shows up as both an
    unknown field and a missing one, and the unknown one says what to fix.
    """
    located: list[tuple[bool, float, int, str, int | None, str]] = []
    for order, error in enumerate(exc.errors()):
        # A check over a list may name the item and field at fault (ctx "at"): its own line.
        path = (*_data_path(error["loc"], data), *error.get("ctx", {}).get("at", ()))
        message = _message(error)
        if error["type"] in ("union_tag_invalid", "union_tag_not_found"):
            path = (*path, "shape")
        elif error["type"] == "missing" and path and isinstance(path[-1], int):
            path, message = path[:-1], f"too few values (no item [{path[-1]}])"
        if variant is not None and doc is not None:
            overrides = doc.data.get("variants", {}).get(variant, {})
            if YamlDocument(overrides, {}).deepest(path):
                path = ("variants", variant, *path)
            else:
                message += f" (with variant '{variant}')"
        line = doc.line_of(path, key=error["type"] == "extra_forbidden") if doc is not None else None
        rank = line if line is not None else float("inf")
        located.append((error["type"] == "missing", rank, order, _format_path(path), line, message))
    located.sort()
    *_, field, line, message = located[0]
    return ScenarioError(message, file=file, line=line, field=field or None, more=len(located) - 1)

"""Study protocol files: TOML in, frozen validated models out.

A protocol says everything a study needs to run: its factors (within or between participants),
their levels and what each level sets on the robot (``[factors.robot]``: level -> dotted keys of
the ``[robot.*]`` tables), the tasks of a session, the questionnaires and interviews, the
counterbalancing scheme, the target N, the predictions to test and the robot's parameters. Its
exact text and SHA-256 are stored with the study, so every result can be traced back to the file
that produced it. The code never names a factor: it asks the design (``study_app.design``).
"""

from __future__ import annotations

import hashlib
import itertools
import tomllib
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from study_app.design.legacy import upgrade_format_1
from study_app.robot.overrides import Scalar
from study_app.robot.params import (
    NavigatorParams,
    PerceptionParams,
    PlannerParams,
    RobotBodyParams,
    RobotParams,
)


class ProtocolError(ValueError):
    """A protocol file that cannot be used; the message names the file, the key and the problem."""


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class StudyInfo(_Frozen):
    name: str = Field(pattern=r"^[a-z0-9][a-z0-9_-]*$", description="short machine name")
    title: str
    target_n: int = Field(gt=0, description="participants to analyse")
    reference: str = ""


FactorKind = Literal["within", "between"]


class Factor(_Frozen):
    id: str = Field(pattern=r"^[a-z][a-z0-9_]*$")
    label: str = Field("", description="readable name (default: the id)")
    short: str = Field(
        "", max_length=3, description="unused since condition labels are factor=level pairs"
    )
    kind: FactorKind = Field(
        "within", description="within: every participant runs every level; between: one each"
    )
    levels: tuple[str, ...] = Field(min_length=2)
    level_labels: dict[str, str] = Field(default_factory=dict)
    robot: dict[str, dict[str, Scalar]] = Field(
        default_factory=dict,
        description="level -> robot parameter overrides, dotted keys of the [robot.*] tables "
        "(e.g. 'planner.cruise_speed_mps'); every level or none",
    )

    @field_validator("robot", mode="before")
    @classmethod
    def _dotted_keys(cls, value: Any) -> Any:
        # An unquoted key (planner.cruise_speed_mps = 0.4) is a nested table in TOML; both
        # spellings mean the same dotted key.
        if not isinstance(value, dict):
            return value
        return {
            level: flatten_keys(overrides) if isinstance(overrides, dict) else overrides
            for level, overrides in value.items()
        }

    @model_validator(mode="after")
    def _levels_unique_and_labelled(self) -> Factor:
        if len(set(self.levels)) != len(self.levels):
            raise ValueError(f"factor '{self.id}' lists a level twice: {list(self.levels)}")
        if any(not level or "," in level or "=" in level for level in self.levels):
            raise ValueError(
                f"factor '{self.id}': a level name may not be empty or hold ',' or '=' "
                f"(they separate condition labels), got {list(self.levels)}"
            )
        unknown = set(self.level_labels) - set(self.levels)
        if unknown:
            raise ValueError(f"level_labels of '{self.id}' name unknown levels {sorted(unknown)}")
        if self.robot:
            strangers = [level for level in self.robot if level not in self.levels]
            if strangers:
                raise ValueError(
                    f"factors.robot of '{self.id}' names unknown levels {strangers}; its levels: "
                    f"{list(self.levels)}"
                )
            missing = [level for level in self.levels if level not in self.robot]
            if missing:
                raise ValueError(
                    f"factors.robot of '{self.id}' sets the robot for some levels but not for "
                    f"{missing}: give every level its overrides (an empty table {{}} keeps the "
                    "protocol's [robot] values)"
                )
        return self

    @property
    def name(self) -> str:
        """The label, or the id when the protocol gives none."""
        return self.label or self.id

    @property
    def robot_keys(self) -> tuple[str, ...]:
        """Every robot parameter some level of this factor sets, in first-seen order."""
        keys: dict[str, None] = {}
        for overrides in self.robot.values():
            keys.update(dict.fromkeys(overrides))
        return tuple(keys)


def flatten_keys(table: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"planner": {"cruise_speed_mps": 0.4}}`` -> ``{"planner.cruise_speed_mps": 0.4}``."""
    flat: dict[str, Any] = {}
    for key, value in table.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(flatten_keys(value, prefix=f"{dotted}."))
        else:
            flat[dotted] = value
    return flat


class Task(_Frozen):
    number: int = Field(gt=0)
    aisle: str
    robot_waits_at: str
    products: tuple[str, ...] = ()
    description: str = ""


class SessionPlan(_Frozen):
    tasks: tuple[Task, ...] = Field(min_length=1)

    @field_validator("tasks")
    @classmethod
    def _numbered_in_order(cls, tasks: tuple[Task, ...]) -> tuple[Task, ...]:
        numbers = [task.number for task in tasks]
        if numbers != list(range(1, len(tasks) + 1)):
            raise ValueError(f"tasks must be numbered 1..{len(tasks)} in order, got {numbers}")
        return tasks


class InstrumentChoice(_Frozen):
    id: str
    subscales: tuple[str, ...] = Field(min_length=1)

    @model_validator(mode="after")
    def _known_subscales(self) -> InstrumentChoice:
        # The instruments' data files are the one list of what exists.
        from study_app.questionnaires.instruments import load_instruments

        instruments = {instrument.id: instrument for instrument in load_instruments()}
        if self.id not in instruments:
            raise ValueError(f"unknown instrument '{self.id}'; known: {sorted(instruments)}")
        known = [subscale.id for subscale in instruments[self.id].subscales]
        unknown = [s for s in self.subscales if s not in known]
        if unknown:
            raise ValueError(f"instrument '{self.id}' has no subscale {unknown}; it has {known}")
        return self


class QuestionnairePlan(_Frozen):
    scale_points: int = Field(7, ge=2, le=11)
    instruments: tuple[InstrumentChoice, ...] = Field(min_length=1)
    languages: tuple[Literal["en", "ja"], ...] = ("en", "ja")
    min_seconds_per_item: float = Field(
        1.0, ge=0, description="pages answered faster than this per item are flagged"
    )

    @property
    def measures(self) -> tuple[str, ...]:
        return tuple(s for instrument in self.instruments for s in instrument.subscales)


class Interviews(_Frozen):
    after_session: str
    final: str


Scheme = Literal["williams", "latin", "full_permutation", "random"]


class Counterbalancing(_Frozen):
    scheme: Scheme = Field(
        "williams",
        description="williams: balanced Latin square (two squares for an odd number of "
        "conditions); latin: cyclic Latin square; full_permutation: every order; random: "
        "target_n orders drawn from 'seed'",
    )
    seed: int = Field(0, description="draws the orders of the 'random' scheme")


class Prediction(_Frozen):
    id: str
    dv: str
    effect: str
    direction: str = Field(
        pattern=r"^[a-z0-9_]+ > [a-z0-9_]+$", description="e.g. 'on > off': which level is higher"
    )
    text: str = ""


class AnalysisPlan(_Frozen):
    correction: Literal["holm", "bonferroni", "none"] = Field(
        "holm",
        description="correction of p across the measures, per effect, for the report's "
        "corrected reading of the predictions (the uncorrected reading is always shown too)",
    )


class RobotSection(_Frozen):
    map: str = Field("senft2020_store", description="bundled map name or path to a map TOML")
    body: RobotBodyParams = RobotBodyParams()
    planner: PlannerParams = PlannerParams()
    navigator: NavigatorParams = NavigatorParams()
    perception: PerceptionParams = PerceptionParams()

    def params(self) -> RobotParams:
        """The robot-side parameter object the controller and simulator take."""
        return RobotParams(
            body=self.body,
            planner=self.planner,
            navigator=self.navigator,
            perception=self.perception,
        )


class Protocol(_Frozen):
    """A whole study protocol, validated."""

    study: StudyInfo
    factors: tuple[Factor, ...] = Field(min_length=1)
    session: SessionPlan
    questionnaire: QuestionnairePlan
    interviews: Interviews
    counterbalancing: Counterbalancing = Counterbalancing()
    predictions: tuple[Prediction, ...] = ()
    analysis: AnalysisPlan = AnalysisPlan()
    robot: RobotSection = RobotSection()

    @model_validator(mode="after")
    def _cross_references(self) -> Protocol:
        factor_ids = [f.id for f in self.factors]
        if len(set(factor_ids)) != len(factor_ids):
            raise ValueError(f"factor ids must be unique, got {factor_ids}")
        if not any(f.kind == "within" for f in self.factors):
            raise ValueError(
                "the design needs at least one within factor: a participant's sessions are "
                "the conditions of the within factors"
            )
        setters: dict[str, str] = {}
        for factor in self.factors:
            for key in factor.robot_keys:
                if key in setters:
                    raise ValueError(
                        f"factors '{setters[key]}' and '{factor.id}' both set the robot's "
                        f"'{key}': a parameter can follow one factor only"
                    )
                setters[key] = factor.id
        by_id = {f.id: f for f in self.factors}
        effects = set(factor_ids) | {
            ":".join(pair)
            for r in range(2, len(factor_ids) + 1)
            for pair in itertools.combinations(factor_ids, r)
        }
        for prediction in self.predictions:
            if prediction.dv not in self.questionnaire.measures:
                raise ValueError(
                    f"prediction {prediction.id}: dv '{prediction.dv}' is not a measure of the "
                    f"questionnaire {list(self.questionnaire.measures)}"
                )
            if prediction.effect not in effects:
                raise ValueError(
                    f"prediction {prediction.id}: effect '{prediction.effect}' is not one of "
                    f"{sorted(effects)}"
                )
            if prediction.effect in by_id:
                levels = by_id[prediction.effect].levels
                named = prediction.direction.split(" > ")
                unknown = [level for level in named if level not in levels]
                if unknown:
                    raise ValueError(
                        f"prediction {prediction.id}: direction '{prediction.direction}' names "
                        f"{unknown}, not levels of '{prediction.effect}' {list(levels)}"
                    )
        return self

    @property
    def within_factors(self) -> tuple[Factor, ...]:
        return tuple(f for f in self.factors if f.kind == "within")

    @property
    def between_factors(self) -> tuple[Factor, ...]:
        return tuple(f for f in self.factors if f.kind == "between")

    @property
    def measures(self) -> tuple[str, ...]:
        return self.questionnaire.measures


class LoadedProtocol(_Frozen):
    """A protocol with the exact text it was parsed from and that text's SHA-256."""

    protocol: Protocol
    text: str
    sha256: str
    source: str


def _format_location(location: tuple[int | str, ...]) -> str:
    parts: list[str] = []
    for item in location:
        if isinstance(item, int):
            parts.append(f"[{item}]")
        else:
            parts.append(("." if parts else "") + item)
    return "".join(parts) or "(top level)"


def _describe(error: ValidationError, text: str = "") -> str:
    from study_app.design.toml_lines import factor_line

    lines = []
    for problem in error.errors():
        location = tuple(problem["loc"])
        key = _format_location(location)
        if len(location) >= 2 and location[0] == "factors" and isinstance(location[1], int):
            level = str(location[3]) if len(location) >= 4 and location[2] == "robot" else None
            line = factor_line(text, location[1], level)
            key = f"line {line}: {key}" if line is not None else key
        message = problem["msg"].removeprefix("Value error, ")
        if problem["type"] == "extra_forbidden":
            message = "unknown key (not part of the protocol format)"
        elif problem["type"] == "missing":
            message = "required key is missing"
        lines.append(f"  {key}: {message}")
    return "\n".join(lines)


def _check_against_world(protocol: Protocol) -> None:
    from study_app.robot.world import load_world

    try:
        world = load_world(protocol.robot.map)
    except (ValueError, OSError) as exc:
        raise ProtocolError(f"  robot.map: cannot load map '{protocol.robot.map}': {exc}") from exc
    problems = []
    for index, task in enumerate(protocol.session.tasks):
        if task.aisle not in world.aisle_names:
            problems.append(
                f"  session.tasks[{index}].aisle: aisle '{task.aisle}' does not exist in map "
                f"'{protocol.robot.map}' (its aisles: {', '.join(world.aisle_names)})"
            )
        for key, place in [("robot_waits_at", task.robot_waits_at)] + [
            (f"products[{i}]", p) for i, p in enumerate(task.products)
        ]:
            if place not in world.place_names:
                problems.append(
                    f"  session.tasks[{index}].{key}: place '{place}' does not exist in map "
                    f"'{protocol.robot.map}'"
                )
    if problems:
        raise ProtocolError("\n".join(problems))


def parse_protocol(text: str, *, source: str = "<string>") -> LoadedProtocol:
    """Parse and validate protocol ``text``; raise `ProtocolError` naming every bad key."""
    from study_app.design.robot_levels import check_robot_levels

    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ProtocolError(f"protocol {source} is not valid TOML: {exc}") from exc
    try:
        protocol = Protocol.model_validate(upgrade_format_1(raw))
    except ValidationError as exc:
        raise ProtocolError(f"protocol {source} is invalid:\n{_describe(exc, text)}") from exc
    try:
        _check_against_world(protocol)
        check_robot_levels(protocol, text)
    except ProtocolError as exc:
        raise ProtocolError(f"protocol {source} is invalid:\n{exc}") from exc
    return LoadedProtocol(
        protocol=protocol,
        text=text,
        sha256=hashlib.sha256(text.encode("utf-8")).hexdigest(),
        source=source,
    )


def load_protocol(path: str | Path) -> LoadedProtocol:
    """Read and validate the protocol file at ``path``."""
    file = Path(path)
    try:
        text = file.read_text(encoding="utf-8")
    except OSError as exc:
        raise ProtocolError(f"cannot read protocol file {file}: {exc.strerror}") from exc
    return parse_protocol(text, source=str(file))

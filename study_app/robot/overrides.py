"""Parameter overrides: how a study condition changes the robot (issue 24).

A condition of a study is a label plus a few robot parameters set to other values, e.g.
``{"planner.cruise_speed_mps": 0.4}``. The keys are the dotted names of the leaf fields of
:class:`~study_app.robot.params.RobotParams` (``section.field``, the ``[robot.<section>]``
tables of a protocol file); the paper's two switches are ``planner.rotation_enabled`` and
``planner.slide_enabled``.

Everything that takes overrides from outside (a protocol file, the wire's ``configure``)
validates them here, against the parameter models themselves, so that a bad value is refused
with the key named before anything runs with it:

>>> validate_overrides({"planner.cruise_speed_mps": 0.4})
{'planner.cruise_speed_mps': 0.4}
>>> try:
...     validate_overrides({"planner.cruise_sped_mps": 0.4})
... except OverrideError as error:
...     print(error.key, "-", error.problem.split(";")[0])
planner.cruise_sped_mps - unknown parameter
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from functools import cache
from typing import Any, Literal, get_args, get_origin

from pydantic import BaseModel, ValidationError

from study_app.robot.params import RobotParams

__all__ = [
    "OverrideError",
    "OverrideKey",
    "Scalar",
    "apply_overrides",
    "override_keys",
    "validate_overrides",
]

Scalar = bool | int | float | str
"""A value an override may set (TOML and JSON give these)."""


class OverrideError(ValueError):
    """An override the robot cannot take: ``key`` names it, ``problem`` says why."""

    def __init__(self, key: str, problem: str) -> None:
        super().__init__(f"{key}: {problem}")
        self.key = key
        self.problem = problem


@dataclass(frozen=True)
class OverrideKey:
    """One parameter a condition may override: its type, default and documentation."""

    key: str
    kind: str  # "bool", "int", "float" or "str" (with ``choices``)
    default: Scalar
    description: str
    choices: tuple[str, ...] = ()


def _kind(annotation: Any) -> tuple[str, tuple[str, ...]] | None:
    """The scalar kind of a field's annotation, or ``None`` for a non-scalar (a tuple)."""
    if get_origin(annotation) is Literal:
        return "str", tuple(str(a) for a in get_args(annotation))
    for kind in (bool, int, float, str):
        if annotation is kind:
            return kind.__name__, ()
    return None


def _sections() -> dict[str, type[BaseModel]]:
    sections: dict[str, type[BaseModel]] = {}
    for name, field in RobotParams.model_fields.items():
        model = field.annotation
        assert isinstance(model, type) and issubclass(model, BaseModel)
        sections[name] = model
    return sections


@cache
def _all_leaves() -> tuple[dict[str, OverrideKey], frozenset[str]]:
    """(the scalar leaves, the non-scalar ones); the models never change at run time."""
    scalars: dict[str, OverrideKey] = {}
    others: set[str] = set()
    for section, model in _sections().items():
        for name, field in model.model_fields.items():
            key = f"{section}.{name}"
            kind = _kind(field.annotation)
            if kind is None:
                others.add(key)
                continue
            scalars[key] = OverrideKey(
                key=key,
                kind=kind[0],
                default=field.default,
                description=field.description or "",
                choices=kind[1],
            )
    return scalars, frozenset(others)


def override_keys() -> dict[str, OverrideKey]:
    """Every key a condition may override (dotted ``section.field``), sorted."""
    return dict(sorted(_all_leaves()[0].items()))


def _unknown_key_problem(key: str) -> str:
    scalars, others = _all_leaves()
    if key in others:
        return "not a single value (a list parameter): a condition cannot override it"
    if "." not in key and key in _sections():
        return "a whole section: name one of its parameters (e.g. planner.cruise_speed_mps)"
    # a field name without its section, or a near miss of the full key
    candidates = [k for k in scalars if k.split(".", 1)[1] == key.split(".")[-1]]
    candidates += difflib.get_close_matches(key, scalars, n=3, cutoff=0.75)
    unique = list(dict.fromkeys(candidates))[:3]
    if unique:
        return f"unknown parameter; did you mean {' or '.join(unique)}?"
    return "unknown parameter (the keys are the fields of study_app/robot/params.py)"


def _check_scalar(key: str, spec: OverrideKey, value: object) -> None:
    """Refuse what pydantic's strict mode would let through or explain poorly."""
    if not isinstance(value, bool | int | float | str):
        raise OverrideError(key, f"expected a {spec.kind}, got {type(value).__name__}")
    if spec.kind != "bool" and isinstance(value, bool):
        raise OverrideError(key, f"expected a {spec.kind}, got a boolean ({value})")
    if spec.kind == "bool" and not isinstance(value, bool):
        raise OverrideError(key, f"expected true or false, got {value!r}")
    if isinstance(value, float) and not math.isfinite(value):
        raise OverrideError(key, f"must be a finite number, got {value!r}")


def _nested(overrides: Mapping[str, Scalar]) -> dict[str, dict[str, Scalar]]:
    nested: dict[str, dict[str, Scalar]] = {}
    for key, value in overrides.items():
        section, name = key.split(".", 1)
        nested.setdefault(section, {})[name] = value
    return nested


def _validated(base: RobotParams, overrides: Mapping[str, object]) -> RobotParams:
    """``base`` with ``overrides`` applied and every validator of the models run."""
    scalars = _all_leaves()[0]
    for key, value in overrides.items():
        if not isinstance(key, str):
            raise OverrideError(str(key), "a parameter key must be a string")
        spec = scalars.get(key)
        if spec is None:
            raise OverrideError(key, _unknown_key_problem(key))
        _check_scalar(key, spec, value)
    if not overrides:
        return base
    data = base.model_dump()
    for section, values in _nested(overrides).items():  # type: ignore[arg-type]
        data[section].update(values)
    try:
        return type(base).model_validate(data, strict=True)
    except ValidationError as error:
        first = error.errors()[0]
        message = first["msg"].removeprefix("Value error, ")  # pydantic's prefix says nothing
        loc = ".".join(str(part) for part in first["loc"][:2])
        if loc in overrides:
            raise OverrideError(loc, f"{message} (got {overrides[loc]!r})") from None
        # a cross-field check of a section (or of the whole model): name what was overridden
        section = str(first["loc"][0]) if first["loc"] else ""
        involved = sorted(k for k in overrides if not section or k.startswith(section + "."))
        raise OverrideError(", ".join(involved) or section, message) from None


def validate_overrides(
    overrides: Mapping[str, object], *, base: RobotParams | None = None
) -> dict[str, Scalar]:
    """The overrides, checked against the parameter models and normalised (an int given for
    a float parameter becomes a float); sorted by key. Raises :class:`OverrideError` naming
    the first bad key: unknown (with close keys suggested), wrong type, out of range, or
    breaking a cross-field check of the models (run on ``base``, default: the defaults)."""
    params = _validated(base or RobotParams(), overrides)
    out: dict[str, Scalar] = {}
    for key in sorted(overrides):
        section, name = key.split(".", 1)
        out[key] = getattr(getattr(params, section), name)
    return out


def apply_overrides(
    params: RobotParams, overrides: Mapping[str, object] | Iterable[tuple[str, object]]
) -> RobotParams:
    """``params`` with ``overrides`` set (validated as :func:`validate_overrides`); no
    overrides give ``params`` itself."""
    mapping = dict(overrides.items() if isinstance(overrides, Mapping) else overrides)
    return _validated(params, mapping)

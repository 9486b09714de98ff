"""The metrics of one simulated run as flat rows: one schema for ``--json``, tables and sweeps.

A run's report - what ``study-app simulate --json`` prints for a crossing
(``SimResult.report()`` in ``sim/run.py``: the
:class:`~study_app.robot.types.CrossingMetrics` of the run, the perception it used, and with
LiDAR perception its accuracy) - or a scenario's metrics (``CrossingMetrics.to_dict``) is
what :func:`metric_row` flattens into one row of scalars, :func:`person_rows` its ``people``
into one row per person; ``RUN_COLUMNS`` and ``PERSON_COLUMNS`` name and type every column, derived
from the metric dataclasses so a metric added there is a column here without more code.

Flattening: ``condition`` becomes the columns ``condition_label`` and the paper's switches
``rotation`` and ``slide`` (``None`` when the condition does not set them);
``safety_stop_reasons`` one string, the reasons joined by ``"; "`` (``""``: none), and so
every tuple-valued metric (``contact_robot_speeds_mps``: ``"0.0; 0.02"``);
``people`` goes to :func:`person_rows`. Every other value is already a scalar (``None``
where a metric did not happen, or a report leaves it out, e.g. the LiDAR accuracy of a
model-perception run).
"""

from __future__ import annotations

import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any, Literal

from study_app.robot.perception.evaluation import PerceptionAccuracy
from study_app.robot.types import ROTATION_KEY, SLIDE_KEY, CrossingMetrics, PersonMetrics

Kind = Literal["bool", "int", "float", "str"]
Scalar = bool | int | float | str | None

__all__ = [
    "PERSON_COLUMNS",
    "RUN_COLUMNS",
    "Column",
    "metric_row",
    "person_rows",
]

REASONS_SEPARATOR = "; "


@dataclass(frozen=True, slots=True)
class Column:
    """One column of a metric table: its name and the kind of its values (``None`` allowed)."""

    name: str
    kind: Kind


_KINDS: dict[type, Kind] = {bool: "bool", int: "int", float: "float", str: "str"}


def _kind_of(annotation: Any) -> Kind:
    """``float | None`` -> ``"float"``; a tuple of strings -> ``"str"`` (joined)."""
    options = (
        typing.get_args(annotation)
        if isinstance(annotation, types.UnionType) or typing.get_origin(annotation) is typing.Union
        else (annotation,)
    )
    for option in options:
        if option is type(None):
            continue
        if typing.get_origin(option) is tuple:
            return "str"
        if option in _KINDS:
            return _KINDS[option]
    raise TypeError(f"no column kind for {annotation!r}")


def _columns(cls: type, *, skip: tuple[str, ...]) -> tuple[Column, ...]:
    hints = typing.get_type_hints(cls)
    return tuple(Column(f.name, _kind_of(hints[f.name])) for f in fields(cls) if f.name not in skip)


RUN_COLUMNS: tuple[Column, ...] = (
    Column("condition_label", "str"),
    Column("rotation", "bool"),
    Column("slide", "bool"),
    *_columns(CrossingMetrics, skip=("condition", "people")),
    Column("perception", "str"),
    *_columns(PerceptionAccuracy, skip=()),
)
PERSON_COLUMNS: tuple[Column, ...] = _columns(PersonMetrics, skip=())


def metric_row(report: Mapping[str, Any]) -> dict[str, Scalar]:
    """One flat row (``RUN_COLUMNS``, in order) of a report or of ``CrossingMetrics.to_dict``.

    A key the report lacks is ``None``; a key the schema does not know is an error (a metric
    that would silently be dropped from every table)."""
    unknown = set(report) - {c.name for c in RUN_COLUMNS} - {"condition", "people"}
    if unknown:
        raise ValueError(f"metric report keys with no column: {sorted(unknown)}")
    flat: dict[str, Any] = dict(report)
    condition = flat.pop("condition", None) or {}
    overrides = condition.get("overrides", {})
    flat["condition_label"] = condition.get("label")
    flat["rotation"] = overrides.get(ROTATION_KEY, condition.get("rotation"))
    flat["slide"] = overrides.get(SLIDE_KEY, condition.get("slide"))
    for column in RUN_COLUMNS:  # tuples (reasons, contact speeds): one joined string
        value = flat.get(column.name)
        if column.kind == "str" and isinstance(value, list | tuple):
            flat[column.name] = REASONS_SEPARATOR.join(str(v) for v in value)
    return {c.name: flat.get(c.name) for c in RUN_COLUMNS}


def person_rows(report: Mapping[str, Any]) -> list[dict[str, Scalar]]:
    """One row (``PERSON_COLUMNS``) per entry of the report's ``people`` (scenario runs)."""
    return [{c.name: person.get(c.name) for c in PERSON_COLUMNS} for person in report["people"]]

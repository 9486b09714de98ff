"""Conditions and between-participant groups: cells of a protocol's factors, pure.

A condition is one cell of the within factors (a participant runs every condition, one per
session); a group is one cell of the between factors (a participant belongs to one). Both are
labelled ``factor=level`` pairs joined by commas in the protocol's factor order, e.g.
``speed=fast,rotation=on``, and carry the robot parameter overrides their levels set.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from study_app.design.protocol import Factor, Scalar


def condition_label(levels: Mapping[str, str] | Sequence[tuple[str, str]]) -> str:
    """``{"speed": "fast", "rotation": "on"}`` -> ``"speed=fast,rotation=on"``.

    Examples
    --------
    >>> condition_label([("speed", "fast"), ("rotation", "on")])
    'speed=fast,rotation=on'
    """
    pairs = levels.items() if isinstance(levels, Mapping) else levels
    return ",".join(f"{factor}={level}" for factor, level in pairs)


@dataclass(frozen=True)
class Cell:
    """One combination of levels: a condition (within factors) or a group (between factors)."""

    label: str
    levels: tuple[tuple[str, str], ...]  # (factor id, level), in the protocol's factor order
    overrides: tuple[tuple[str, Scalar], ...] = ()  # robot parameter (dotted key) -> value

    def level(self, factor_id: str) -> str:
        return dict(self.levels)[factor_id]

    def as_dict(self) -> dict[str, str]:
        return dict(self.levels)

    def overrides_dict(self) -> dict[str, Scalar]:
        return dict(self.overrides)


# A condition and a group are the same kind of thing over different factors.
Condition = Cell
Group = Cell


def cells_of(factors: Sequence[Factor]) -> list[Cell]:
    """The full factorial of ``factors``, in the order of their levels (first factor slowest).

    No factors: one cell without levels (a design without between factors has one group).
    """
    cells = []
    for combination in itertools.product(*(factor.levels for factor in factors)):
        levels = tuple((f.id, lvl) for f, lvl in zip(factors, combination, strict=True))
        overrides: dict[str, Scalar] = {}
        for factor, level in zip(factors, combination, strict=True):
            overrides.update(factor.robot.get(level, {}))
        cells.append(
            Cell(label=condition_label(levels), levels=levels, overrides=tuple(overrides.items()))
        )
    return cells


def conditions_from_factors(factors: Sequence[Factor]) -> list[Condition]:
    """The conditions of the within ``factors`` (every factor given is taken as within)."""
    if not factors:
        raise ValueError("a design needs at least one within factor")
    return cells_of(factors)

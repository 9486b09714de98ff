"""A factor's levels checked against the robot's parameter models, at load.

Each level's overrides must name parameters the robot has, with values its models accept
(``study_app.robot.overrides``); and every cell of the design - one level of every factor over
the protocol's ``[robot]`` values - must still be a valid robot (the models' cross-field rules,
e.g. a slide faster than the robot's top speed). Problems name the TOML line.
"""

from __future__ import annotations

import itertools

from study_app.design.protocol import Protocol, ProtocolError
from study_app.design.toml_lines import factor_line


def _where(text: str, factor_index: int, level: str, key: str) -> str:
    line = factor_line(text, factor_index, level, key)
    return f"line {line}: " if line is not None else ""


def check_robot_levels(protocol: Protocol, text: str) -> None:
    """Raise `ProtocolError` naming the line, factor, level, key and problem of each bad one."""
    from study_app.robot.overrides import OverrideError, apply_overrides, validate_overrides

    problems: list[str] = []
    for index, factor in enumerate(protocol.factors):
        for level, overrides in factor.robot.items():
            try:
                validate_overrides(overrides)
            except OverrideError as exc:
                where = _where(text, index, level, exc.key)
                problems.append(
                    f"  {where}factors[{index}].robot.{level} ({factor.id}={level}): "
                    f"'{exc.key}': {exc.problem}"
                )
    if problems:
        raise ProtocolError("\n".join(problems))
    base = protocol.robot.params()
    mapped = [f for f in protocol.factors if f.robot]
    for cell in itertools.product(*(f.levels for f in mapped)):
        combined: dict[str, object] = {}
        for factor, level in zip(mapped, cell, strict=True):
            combined.update(factor.robot[level])
        try:
            apply_overrides(base, combined)
        except OverrideError as exc:
            named = ",".join(f"{f.id}={lvl}" for f, lvl in zip(mapped, cell, strict=True))
            index = next(
                (i for i, f in enumerate(protocol.factors) if exc.key in f.robot_keys),
                protocol.factors.index(mapped[0]),
            )
            level = cell[mapped.index(protocol.factors[index])]
            where = _where(text, index, level, exc.key)
            raise ProtocolError(
                f"  {where}the condition {named} gives the robot '{exc.key}': {exc.problem}"
            ) from exc

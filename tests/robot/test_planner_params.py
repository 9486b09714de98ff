"""The planner holds no behavioural number of its own: each one is a parameter with a source."""

from __future__ import annotations

import ast
from importlib import resources

import pytest

from study_app.robot.params import PlannerParams

# arithmetic, not behaviour: halves and doubles of a formula, signs, zero, and the numerical
# guard DEGENERATE_SEGMENT_M (a named constant)
ARITHMETIC = {0.0, 1.0, 2.0, 0.5, 1e-6}
MODULES = ("crowd.py", "lanes.py", "phases.py", "state.py", "step_slide_rotate.py")


def _numbers(source: str) -> list[tuple[int, float]]:
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Constant) and isinstance(node.value, int | float):
            if isinstance(node.value, bool):
                continue
            found.append((node.lineno, node.value))
    return found


@pytest.mark.parametrize("module", MODULES)
def test_no_literal_numbers_in_the_planner(module: str) -> None:
    source = resources.files("study_app.robot.planner").joinpath(module).read_text()
    stray = [(line, value) for line, value in _numbers(source) if value not in ARITHMETIC]
    assert stray == [], f"{module}: numbers that belong in PlannerParams: {stray}"


def test_every_planner_number_states_its_source() -> None:
    for name, field in PlannerParams.model_fields.items():
        description = field.description or ""
        assert description.startswith(("paper", "ours")), f"{name}: no source in {description!r}"

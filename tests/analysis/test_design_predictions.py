"""The protocol's predictions read against the ANOVA of any design."""

from __future__ import annotations

import numpy as np
import pandas as pd

from analysis.design_anova import anova_table
from analysis.design_data import design_data
from analysis.design_predictions import read_predictions
from analysis.design_results import DesignResults, MeasureAnalysis
from analysis.design_spec import AnalysisDesign
from analysis.posthoc import posthoc_tables

DESIGN = AnalysisDesign.of(
    {"speed": ["slow", "normal", "fast"]}, {"step": ["far", "near"]}, order=["speed", "step"]
)


def _results(speed_effect: float, step_effect: float, seed: int = 0) -> DesignResults:
    rng = np.random.default_rng(seed)
    rows = []
    for p in range(30):
        step = "far" if p % 2 else "near"
        person = rng.normal(0, 0.5)
        for i, speed in enumerate(["slow", "normal", "fast"]):
            y = 4 + person + speed_effect * i + step_effect * (step == "near") + rng.normal(0, 0.3)
            rows.append({"participant": f"p{p}", "speed": speed, "step": step, "warmth": y})
    prepared = design_data(pd.DataFrame(rows), design=DESIGN, dv="warmth")
    analysis = MeasureAnalysis("warmth", anova_table(prepared, dv="warmth"),
                               posthoc_tables(prepared), prepared)  # fmt: skip
    return DesignResults(DESIGN, [analysis])


PREDICTIONS = [
    {"id": "P1", "dv": "warmth", "effect": "speed", "direction": "fast > slow", "text": ""},
    {"id": "P2", "dv": "warmth", "effect": "step", "direction": "near > far", "text": ""},
    {"id": "P3", "dv": "warmth", "effect": "speed:step", "direction": "fast > slow", "text": ""},
    {"id": "P4", "dv": "comfort", "effect": "speed", "direction": "fast > slow", "text": ""},
    {"id": "P5", "dv": "warmth", "effect": "speed", "direction": "turbo > slow", "text": ""},
]


def test_supported_opposite_and_not_tested() -> None:
    readings = {r["id"]: r for r in read_predictions(_results(0.5, -1.0), PREDICTIONS)}
    assert readings["P1"]["status"] == "supported"
    assert readings["P1"]["difference"] > 0 and readings["P1"]["p_pair"] < 0.05
    assert readings["P2"]["status"] == "opposite"  # near is lower, significantly
    assert readings["P2"]["difference"] < 0 and readings["P2"]["p_pair"] is None
    assert readings["P3"]["status"] == "not tested"
    assert "interaction" in readings["P3"]["evidence"]
    assert readings["P4"]["status"] == "not tested"
    assert readings["P5"]["status"] == "not tested" and "turbo" in readings["P5"]["evidence"]


def test_no_effect_is_not_supported() -> None:
    readings = {r["id"]: r for r in read_predictions(_results(0.0, 0.0, seed=3), PREDICTIONS)}
    assert readings["P1"]["status"] == "not supported"
    assert readings["P2"]["status"] == "not supported"

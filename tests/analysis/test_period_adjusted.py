"""The period (session position) check adjusted for condition: the crossover model
``score ~ participant + condition + position``, against statsmodels' OLS as an independent
implementation, and the reason it exists (unbalanced orders)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import statsmodels.formula.api as smf
from statsmodels.stats.anova import anova_lm

from analysis.dataset import StudyDataset
from analysis.robustness import order_effects, period_adjusted

from .conftest import FIXTURES


def _merged(dataset: StudyDataset, measure: str) -> pd.DataFrame:
    return dataset.scores_of(measure).merge(
        dataset.session_order(), on=["participant", "condition"]
    )


def _statsmodels_position(merged: pd.DataFrame) -> pd.Series:
    fit = smf.ols("score ~ C(participant) + C(condition) + C(session_position)", data=merged).fit()
    return anova_lm(fit, typ=2).loc["C(session_position)"]


@pytest.mark.parametrize("measure", ["warmth", "likeability"])
def test_the_adjusted_period_equals_statsmodels(measure: str) -> None:
    merged = _merged(StudyDataset.from_csv(FIXTURES / "paper_like_ordered.csv"), measure)
    ours = period_adjusted(merged)
    reference = _statsmodels_position(merged)
    assert ours["available"] and ours["df1"] == reference["df"] == 3
    assert ours["F"] == pytest.approx(reference["F"], rel=1e-9)
    assert ours["p"] == pytest.approx(reference["PR(>F)"], rel=1e-8)


def test_unbalanced_orders_do_not_turn_a_condition_effect_into_a_period_effect() -> None:
    # Two orders, 20 participants in one and 4 in the other: a large condition effect and no
    # period effect at all. The one-way ANOVA by position calls the period significant.
    rng = np.random.default_rng(4)
    rows = []
    for person in range(24):
        order = ["A", "B"] if person < 20 else ["B", "A"]
        for position, condition in enumerate(order, start=1):
            score = 4 + (1.5 if condition == "B" else 0) + rng.normal(0, 0.3)
            rows.append(
                {"participant": f"P{person:02d}", "condition": condition,
                 "session_position": position, "score": score}
            )  # fmt: skip
    merged = pd.DataFrame(rows)
    scores = merged.drop(columns="session_position")
    unadjusted = order_effects(scores, merged, measure="m")["period"]
    adjusted = period_adjusted(merged)
    assert unadjusted["p"] < 0.001 < 0.05 < adjusted["p"]
    assert adjusted["F"] == pytest.approx(_statsmodels_position(merged)["F"], rel=1e-9)


def test_one_order_for_everybody_is_said_to_be_confounded() -> None:
    merged = pd.DataFrame(
        {
            "participant": np.repeat(["P1", "P2", "P3"], 2),
            "condition": ["A", "B"] * 3,
            "session_position": [1, 2] * 3,
            "score": [3.0, 5.0, 2.0, 4.5, 4.0, 6.5],
        }
    )
    result = period_adjusted(merged)
    assert not result["available"] and "cannot be told apart from condition" in result["reason"]

"""Cronbach's alpha per subscale: pingouin's, checked against the questionnaire package's."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from analysis.reliability import alpha_by_subscale, cronbach_alpha, keyed_values
from study_app.questionnaires import reliability as questionnaire_reliability


def test_alpha_equals_the_textbook_formula_and_the_questionnaire_package() -> None:
    rng = np.random.default_rng(1)
    latent = rng.normal(size=(40, 1))
    answers = pd.DataFrame(np.clip(np.rint(4 + latent + rng.normal(0, 0.8, (40, 5))), 1, 7))
    k = answers.shape[1]
    by_hand = k / (k - 1) * (1 - answers.var(ddof=1).sum() / answers.sum(axis=1).var(ddof=1))
    alpha, low, high = cronbach_alpha(answers)
    assert alpha == pytest.approx(by_hand, rel=1e-12)
    assert alpha == pytest.approx(questionnaire_reliability.cronbach_alpha(answers), rel=1e-12)
    assert low < alpha < high


def test_degenerate_tables_give_nan() -> None:
    assert np.isnan(cronbach_alpha(pd.DataFrame({"a": [1, 2, 3]}))[0])
    assert np.isnan(cronbach_alpha(pd.DataFrame({"a": [1], "b": [2]}))[0])
    assert np.isnan(cronbach_alpha(pd.DataFrame({"a": [3, 3, 3], "b": [2, 2, 2]}))[0])


def test_reverse_keyed_items_are_reversed_before_alpha() -> None:
    items = pd.DataFrame(
        {"value": [1, 7, 4], "reverse_keyed": [False, True, True]},
    )
    assert list(keyed_values(items, scale_points=7)) == [1.0, 1.0, 4.0]


def test_alpha_by_subscale_on_the_paper_like_items(paper_like_with_items) -> None:  # type: ignore[no-untyped-def]
    table = alpha_by_subscale(paper_like_with_items.items, scale_points=7)
    assert set(table["subscale"]) == {"warmth", "likeability"}
    assert len(table) == 2 * 5  # four conditions and "all" per subscale
    pooled = table[table["condition"] == "all"].set_index("subscale")
    assert pooled.loc["warmth", "n_items"] == 6 and pooled.loc["warmth", "n_rows"] == 92
    assert pooled.loc["likeability", "n_items"] == 5
    assert (pooled["alpha"] > 0.6).all()  # items generated from one latent score each

    # Same numbers as the questionnaire package's subscale_alphas (no reverse-keyed items here).
    theirs = questionnaire_reliability.subscale_alphas(
        paper_like_with_items.items.assign(value=lambda t: t["value"].astype(int)),
        by_condition=False,
    ).set_index("subscale")
    for subscale in ("warmth", "likeability"):
        assert pooled.loc[subscale, "alpha"] == pytest.approx(
            theirs.loc[subscale, "alpha"], rel=1e-9
        )


def test_a_reverse_keyed_item_does_not_lower_alpha() -> None:
    rng = np.random.default_rng(2)
    rows = []
    for p in range(30):
        latent = rng.normal(4, 1)
        for item in range(4):
            value = int(np.clip(round(latent + rng.normal(0, 0.6)), 1, 7))
            reverse = item == 3
            rows.append(
                {
                    "participant": p,
                    "condition": "c",
                    "instrument": "x",
                    "subscale": "s",
                    "item_id": f"i{item}",
                    "value": 8 - value if reverse else value,
                    "reverse_keyed": reverse,
                }
            )
    table = alpha_by_subscale(pd.DataFrame(rows), scale_points=7)
    assert table.loc[table["condition"] == "all", "alpha"].iloc[0] > 0.8
    assert alpha_by_subscale(pd.DataFrame(columns=["value"]), scale_points=7).empty


def test_the_pooled_alpha_interval_resamples_participants() -> None:
    from analysis.reliability import _alpha_of, participant_bootstrap_ci

    # Each participant answers the same in all four sessions: 20 respondents, not 80. Feldt's
    # interval on the 80 rows is far too narrow; the participant bootstrap is not fooled.
    rng = np.random.default_rng(4)
    trait = rng.normal(size=(20, 1))
    once = np.clip(np.round(4 + trait + rng.normal(0, 0.9, size=(20, 5))), 1, 7)
    index = pd.MultiIndex.from_product([range(20), range(4)], names=["participant", "session"])
    four = pd.DataFrame(np.repeat(once, 4, axis=0), index=index)
    alpha, feldt_low, feldt_high = cronbach_alpha(four)
    assert _alpha_of(four.to_numpy()) == pytest.approx(alpha, abs=1e-12)
    low, high = participant_bootstrap_ci(four)
    single_low, single_high = participant_bootstrap_ci(
        pd.DataFrame(once, index=pd.MultiIndex.from_product([range(20), [0]]))
    )
    assert low < alpha < high
    assert high - low > 1.5 * (feldt_high - feldt_low)
    assert high - low == pytest.approx(single_high - single_low, rel=0.25)

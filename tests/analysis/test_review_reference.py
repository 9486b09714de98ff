"""The reviewer's statistics against R (fixtures/reference_review.json, make_reference_review.R).

R 4.2.2 with Debian bookworm's effectsize 0.8.3, afex 1.2.1, emmeans 1.8.4, lme4 1.1-31 and
BayesFactor 0.9.12-4.4 computed every number here; CI does not run R.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from analysis.contrasts import effect_contrasts, simple_effects
from analysis.corrections import adjust_p
from analysis.dataset import StudyDataset
from analysis.effect_sizes import eta_p2_ci, omega_p2
from analysis.reliability import mcdonald_omega
from analysis.robustness import bayes_factors, item_mixed_model, order_effects

from .conftest import FIXTURES

REFERENCE = json.loads((FIXTURES / "reference_review.json").read_text())
THREE_LEVELS = {"speed": ["slow", "medium", "fast"], "rotation": ["off", "on"]}


def _dataset(name: str = "paper_like.csv", **kwargs: object) -> StudyDataset:
    return StudyDataset.from_csv(FIXTURES / name, **kwargs)  # type: ignore[arg-type]


@pytest.mark.parametrize("case", REFERENCE["eta_ci"], ids=lambda c: f"F={c['F']:g}")
def test_eta_p2_ci_and_omega_equal_effectsize(case: dict[str, float]) -> None:
    low, high = eta_p2_ci(case["F"], case["df1"], case["df2"], level=0.90)
    # effectsize finds the noncentrality with optim (abstol 1e-9 on the probability); our roots
    # are exact, so the bounds agree to ~1e-6.
    assert low == pytest.approx(case["ci_low"], abs=2e-5)
    assert high == pytest.approx(case["ci_high"], abs=2e-5)
    assert omega_p2(case["F"], case["df1"], case["df2"]) == pytest.approx(
        case["omega_p2"], abs=1e-12
    )


@pytest.mark.parametrize("case", REFERENCE["p_adjust"], ids=lambda c: str(c["p"]))
def test_holm_and_bonferroni_equal_p_adjust(case: dict[str, list[float]]) -> None:
    np.testing.assert_allclose(adjust_p(case["p"], "holm"), case["holm"], rtol=1e-12)
    np.testing.assert_allclose(adjust_p(case["p"], "bonferroni"), case["bonferroni"], rtol=1e-12)


def test_paired_contrasts_equal_t_test_and_cohens_d() -> None:
    dataset = _dataset()
    for measure in ("warmth", "likeability"):
        table = effect_contrasts(
            dataset.scores_of(measure), dv="score", within=dataset.factor_names,
            subject="participant", levels=dataset.factors,
        ).set_index("effect")  # fmt: skip
        for ref in (r for r in REFERENCE["contrasts"] if r["measure"] == measure):
            row = table.loc[ref["effect"]]
            for key in ("mean_diff", "ci_low", "ci_high", "t", "df", "p", "d_z"):
                assert row[key] == pytest.approx(ref[key], rel=1e-9, abs=1e-12), key
            assert row["d_z_ci_low"] == pytest.approx(ref["d_z_ci_low"], abs=1e-5)
            assert row["d_z_ci_high"] == pytest.approx(ref["d_z_ci_high"], abs=1e-5)


def test_bayes_factors_equal_bayesfactor() -> None:
    dataset = _dataset()
    for measure in ("warmth", "likeability"):
        contrasts = effect_contrasts(
            dataset.scores_of(measure), dv="score", within=dataset.factor_names,
            subject="participant", levels=dataset.factors,
        )  # fmt: skip
        table = bayes_factors(contrasts).set_index("effect")
        for ref in (r for r in REFERENCE["bayes"] if r["measure"] == measure):
            assert table.loc[ref["effect"], "bf10"] == pytest.approx(ref["bf10"], rel=1e-3)


def _simple_reference(measure: str) -> list[dict[str, object]]:
    return [r for r in REFERENCE["simple_effects"] if r["measure"] == measure]


@pytest.mark.parametrize(
    ("name", "measure", "factors"),
    [
        ("paper_like.csv", "warmth", None),
        ("paper_like.csv", "likeability", None),
        ("three_level.csv", "comfort", THREE_LEVELS),
    ],
)
def test_simple_effects_equal_emmeans(
    name: str, measure: str, factors: dict[str, list[str]] | None
) -> None:
    dataset = _dataset(name, factors=factors) if factors else _dataset(name)
    table = simple_effects(
        dataset.scores_of(measure), dv="score", within=dataset.factor_names,
        subject="participant", levels=dataset.factors,
    )  # fmt: skip
    references = _simple_reference(measure)
    assert len(references) == len(table)
    for ref in references:
        match = table[
            (table["effect"] == ref["effect"])
            & (table["contrast"] == ref["contrast"])
            & table["at"].map(lambda at, r=ref: at == {r["at_factor"]: r["at"]})
        ]
        assert len(match) == 1, ref
        row = match.iloc[0]
        assert row["mean_diff"] == pytest.approx(ref["estimate"], rel=1e-9, abs=1e-12)
        assert row["t"] == pytest.approx(ref["t"], rel=1e-9)
        assert row["df"] == ref["df"]
        assert row["p_holm"] == pytest.approx(ref["p_holm"], rel=1e-7)


@pytest.mark.slow
@pytest.mark.parametrize("measure", ["warmth", "likeability"])
def test_item_mixed_model_equals_lme4(measure: str) -> None:
    raw = pd.read_csv(FIXTURES / "paper_like_items.csv")
    items = pd.DataFrame(
        {
            "participant": raw["participant"],
            "session_position": 1,
            "condition": "rotation " + raw["rotation"] + ", slide " + raw["slide"],
            "instrument": "q",
            "subscale": raw["measure"],
            "item_id": raw["item_id"],
            "value": raw["value"],
            "reverse_keyed": False,
            "answered_at": "",
        }
    )
    table = item_mixed_model(
        items, measure=measure, factors={"rotation": ("off", "on"), "slide": ("off", "on")},
        scale_points=7,
    ).set_index("effect")  # fmt: skip
    reference = REFERENCE["mixed"][measure]
    names = {"x0": "rotation", "x1": "slide", "x0:x1": "rotation:slide"}
    for ref in reference["effects"]:
        row = table.loc[names[ref["term"]]]
        # Balanced data: the fixed effects are the cell-mean contrasts exactly; the SEs follow
        # from the REML variance components, which two optimisers find to ~1e-4.
        assert row["estimate"] == pytest.approx(ref["estimate"], rel=1e-6)
        assert row["se"] == pytest.approx(ref["se"], rel=2e-3)
    components = table.attrs["variance_components"]
    variance = reference["variance"]
    assert components["participant"] == pytest.approx(variance["participant"], rel=1e-2)
    assert components["session"] == pytest.approx(variance["session"], rel=1e-2)
    assert components["residual"] == pytest.approx(variance["Residual"], rel=1e-2)


@pytest.mark.parametrize("measure", ["warmth", "likeability"])
def test_mcdonald_omega_equals_factanal(measure: str) -> None:
    raw = pd.read_csv(FIXTURES / "paper_like_items.csv")
    wide = raw[raw["measure"] == measure].pivot_table(
        index=["participant", "rotation", "slide"], columns="item_id", values="value"
    )
    assert mcdonald_omega(wide) == pytest.approx(REFERENCE["omega"][measure], abs=2e-4)


@pytest.mark.parametrize("measure", ["warmth", "likeability"])
def test_period_and_order_equal_afex(measure: str) -> None:
    dataset = _dataset("paper_like_ordered.csv")
    assert "session_position" not in dataset.measures  # read as the sessions table
    result = order_effects(dataset.scores_of(measure), dataset.session_order(), measure=measure)
    reference = REFERENCE["order"][measure]
    assert result["available"] and result["orders"] == 4
    period = result["period"]
    assert period["F"] == pytest.approx(reference["period"]["F"], rel=1e-9)
    if not period["greenhouse_geisser"]:
        assert period["p"] == pytest.approx(reference["period"]["p"], rel=1e-7)
    for key, ref_key in (("order", "order"), ("condition x order", "interaction")):
        ours, ref = result["order"][key], reference[ref_key]
        assert ours["F"] == pytest.approx(ref["F"], rel=1e-9)
        assert (ours["df1"], ours["df2"]) == (ref["df1"], ref["df2"])
        assert ours["p"] == pytest.approx(ref["p"], rel=1e-7)
    assert math.isfinite(result["period"]["eta_p2"])

"""rm_anova against R: afex::aov_ez on the committed CSV fixtures, and statsmodels AnovaRM.

The reference values in fixtures/reference_afex.csv were computed by fixtures/make_reference.R
with R 4.2.2, afex 1.2.1 and car 3.1.1 (Debian bookworm packages r-base-core, r-cran-afex):
F, df, p, partial and generalised eta squared, Greenhouse-Geisser epsilon and corrected p,
Mauchly's W and p. afex drops participants with a missing cell, as we do.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pandas as pd
import pytest

from analysis.anova import IncompleteDataWarning, rm_anova, rm_anova_by_measure
from analysis.dataset import StudyDataset

from .conftest import FIXTURES, random_long

REFERENCE = pd.read_csv(FIXTURES / "reference_afex.csv")
FACTORS = {
    "paper_like.csv": {"rotation": ["off", "on"], "slide": ["off", "on"]},
    "small_random.csv": {"rotation": ["off", "on"], "slide": ["off", "on"]},
    "with_missing.csv": {"rotation": ["off", "on"], "slide": ["off", "on"]},
    "three_level.csv": {"speed": ["slow", "medium", "fast"], "rotation": ["off", "on"]},
}
TOLERANCE = 1e-6  # relative; the values agree to ~1e-12 in practice


def ours(fixture: str) -> pd.DataFrame:
    dataset = StudyDataset.from_csv(FIXTURES / fixture, factors=FACTORS[fixture])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IncompleteDataWarning)
        return rm_anova_by_measure(dataset.scores, within=dataset.factor_names)


def reference_rows() -> list[tuple[str, str, str]]:
    return [(r.fixture, r.measure, r.effect) for r in REFERENCE.itertuples()]


def test_the_reference_covers_every_fixture_and_says_where_it_came_from() -> None:
    assert set(REFERENCE["fixture"]) == set(FACTORS)
    meta = json.loads((FIXTURES / "reference_afex.json").read_text())
    assert meta["versions"]["afex"] == "1.2.1"
    assert len(meta["rows"]) == len(REFERENCE)


@pytest.mark.parametrize(("fixture", "measure", "effect"), reference_rows())
def test_anova_equals_afex(fixture: str, measure: str, effect: str) -> None:
    expected = REFERENCE[
        (REFERENCE["fixture"] == fixture)
        & (REFERENCE["measure"] == measure)
        & (REFERENCE["effect"] == effect)
    ].iloc[0]
    table = ours(fixture)
    row = table[(table["measure"] == measure) & (table["effect"] == effect)].iloc[0]
    assert row["n"] == expected["n"]
    for column, reference_column in [
        ("F", "F"),
        ("df1", "df1"),
        ("df2", "df2"),
        ("p", "p"),
        ("eta_p2", "pes"),
        ("eta_g2", "ges"),
    ]:
        assert row[column] == pytest.approx(expected[reference_column], rel=TOLERANCE), column
    if "eps_gg" in table.columns:
        assert row["eps_gg"] == pytest.approx(expected["eps_gg"], rel=TOLERANCE)
        assert row["df1_gg"] == pytest.approx(expected["df1_gg"], rel=TOLERANCE)
        assert row["df2_gg"] == pytest.approx(expected["df2_gg"], rel=TOLERANCE)
        assert row["p_gg"] == pytest.approx(expected["p_gg"], rel=TOLERANCE)
        if np.isfinite(expected["W_mauchly"]):
            assert row["W_mauchly"] == pytest.approx(expected["W_mauchly"], rel=TOLERANCE)
            assert row["p_mauchly"] == pytest.approx(expected["p_mauchly"], rel=TOLERANCE)
        else:
            assert np.isnan(row["W_mauchly"])


def test_the_three_level_fixture_violates_sphericity_and_gets_corrected() -> None:
    table = ours("three_level.csv").set_index("effect")
    speed = table.loc["speed"]
    assert not speed["sphericity"] and speed["p_mauchly"] < 0.05
    assert 0.5 <= speed["eps_gg"] < 1 and speed["p_gg"] > speed["p"]
    assert table.loc["rotation", "eps_gg"] == 1.0 and table.loc["rotation", "sphericity"]


def test_the_paper_like_fixture_gives_the_paper_numbers() -> None:
    table = ours("paper_like.csv").set_index(["measure", "effect"])
    # Sec. 6.2: F(1,22), p, eta_p^2 (test_paper_figures.py checks the printed text too).
    paper = {
        ("warmth", "rotation"): (32.76, None, 0.598),
        ("warmth", "slide"): (4.46, 0.046, 0.168),
        ("warmth", "rotation:slide"): (0.74, 0.398, 0.033),
        ("likeability", "rotation"): (7.12, 0.014, 0.244),
        ("likeability", "slide"): (0.04, 0.847, 0.002),
        ("likeability", "rotation:slide"): (0.01, 0.938, None),
    }
    for key, (f_value, p, eta) in paper.items():
        row = table.loc[key]
        assert round(row["F"], 2) == f_value and row["df2"] == 22
        assert (row["p"] < 0.001) if p is None else round(row["p"], 3) == p
        assert (row["eta_p2"] < 0.001) if eta is None else round(row["eta_p2"], 3) == eta


def test_listwise_deletion_is_loud_and_recorded() -> None:
    dataset = StudyDataset.from_csv(FIXTURES / "with_missing.csv")
    comfort = dataset.scores_of("comfort")
    with pytest.warns(IncompleteDataWarning, match=r"s4 \(rotation on, slide off\)"):
        table = rm_anova(comfort, dv="score", within=["rotation", "slide"], subject="participant")
    assert table.attrs["dropped_participants"] == {"s4": ["rotation on, slide off"]}
    assert set(table["n"]) == {8}
    with pytest.warns(IncompleteDataWarning):
        stacked = rm_anova_by_measure(dataset.scores, within=["rotation", "slide"])
    assert stacked.attrs["dropped_participants"] == {"comfort": {"s4": ["rotation on, slide off"]}}


def _statsmodels(data: pd.DataFrame, within: list[str]) -> pd.DataFrame:
    from statsmodels.stats.anova import AnovaRM

    fit = AnovaRM(data, depvar="y", subject="participant", within=within).fit()
    table = fit.anova_table.rename(index=lambda name: name.replace(":", ":"))
    return table


@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize(("levels_a", "levels_b"), [(2, 2), (3, 2), (4, 3)])
def test_anova_equals_statsmodels_anovarm(seed: int, levels_a: int, levels_b: int) -> None:
    rng = np.random.default_rng(seed)
    data = random_long(rng, n=10, levels_a=levels_a, levels_b=levels_b)
    table = rm_anova(data, dv="y", within=["a", "b"], subject="participant").set_index("effect")
    reference = _statsmodels(data, ["a", "b"])
    for effect in ("a", "b", "a:b"):
        assert table.loc[effect, "F"] == pytest.approx(reference.loc[effect, "F Value"], rel=1e-9)
        assert table.loc[effect, "df1"] == reference.loc[effect, "Num DF"]
        assert table.loc[effect, "df2"] == reference.loc[effect, "Den DF"]
        assert table.loc[effect, "p"] == pytest.approx(reference.loc[effect, "Pr > F"], rel=1e-9)


def test_one_factor_matches_statsmodels_too() -> None:
    from statsmodels.stats.anova import AnovaRM

    data = random_long(np.random.default_rng(9), n=8, levels_a=3, levels_b=1)
    table = rm_anova(data, dv="y", within="a", subject="participant")
    reference = AnovaRM(data, depvar="y", subject="participant", within=["a"]).fit().anova_table
    assert table.loc[0, "F"] == pytest.approx(reference.loc["a", "F Value"], rel=1e-9)
    assert {"eps_gg", "p_gg", "W_mauchly"} <= set(table.columns)


def test_bad_input_is_refused_with_a_clear_message() -> None:
    data = random_long(np.random.default_rng(0), n=4)
    with pytest.raises(ValueError, match="no column"):
        rm_anova(data, dv="missing", within=["a", "b"], subject="participant")
    with pytest.raises(ValueError, match="must be numeric"):
        rm_anova(
            data.assign(y=data["y"].astype(str)), dv="y", within=["a", "b"], subject="participant"
        )
    with pytest.raises(ValueError, match="one or two within factors"):
        rm_anova(data.assign(c="x"), dv="y", within=["a", "b", "c"], subject="participant")
    with pytest.raises(ValueError, match="more than one"):
        rm_anova(data, dv="y", within=["a"], subject="participant")
    with pytest.raises(ValueError, match="fewer than two participants"):
        rm_anova(
            data[data["participant"] == "p0"], dv="y", within=["a", "b"], subject="participant"
        )

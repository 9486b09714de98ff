"""The general ANOVA against independent implementations, over generated data (Hypothesis).

statsmodels' ``AnovaRM`` (a univariate repeated-measures ANOVA written from the textbook sums of
squares, balanced within-only designs) and pingouin's ``mixed_anova`` (one within x one between
factor, unequal groups, its own Greenhouse-Geisser and Mauchly code) compute the same tests in
other ways; agreement over arbitrary data checks our contrasts, strata and sphericity figures.
Plus invariants that hold for any data: shifting a participant changes no within effect; a
between factor's levels relabelled in another order changes nothing; eps in [1/d, 1].
"""

from __future__ import annotations

import itertools
import warnings

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from analysis.design_anova import design_anova
from analysis.design_spec import AnalysisDesign

SETTINGS = settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@st.composite
def within_data(draw: st.DrawFn) -> tuple[pd.DataFrame, AnalysisDesign]:
    """A balanced within-only data set of one to three factors with 2-4 levels."""
    n_factors = draw(st.integers(1, 3))
    sizes = [draw(st.integers(2, 4 if n_factors < 3 else 2)) for _ in range(n_factors)]
    within = {f"f{i}": [f"l{j}" for j in range(k)] for i, k in enumerate(sizes)}
    cells = list(itertools.product(*within.values()))
    n = draw(st.integers(len(cells) + 2, len(cells) + 12))
    seed = draw(st.integers(0, 2**32 - 1))
    scale = draw(st.sampled_from([0.01, 1.0, 100.0]))
    rng = np.random.default_rng(seed)
    person = rng.normal(0, 1, n)
    values = person[:, None] + rng.normal(0, 1, (n, len(cells))) * rng.uniform(0.2, 3, len(cells))
    rows = [
        {"participant": f"p{p}", **dict(zip(within, cell, strict=True)), "y": values[p, c] * scale}
        for p in range(n)
        for c, cell in enumerate(cells)
    ]
    return pd.DataFrame(rows), AnalysisDesign.of(within)


@pytest.mark.slow
@SETTINGS
@given(within_data())
def test_within_only_equals_statsmodels_anovarm(case: tuple[pd.DataFrame, AnalysisDesign]) -> None:
    from statsmodels.stats.anova import AnovaRM

    data, design = case
    ours = design_anova(data, design=design, dv="y").set_index("effect")
    theirs = AnovaRM(data, "y", "participant", within=list(design.within)).fit().anova_table
    for effect, row in theirs.iterrows():
        name = ":".join(str(effect).split(":"))
        assert ours.loc[name, "F"] == pytest.approx(row["F Value"], rel=1e-8)
        assert ours.loc[name, "df1"] == row["Num DF"]
        assert ours.loc[name, "df2"] == row["Den DF"]
        assert ours.loc[name, "p"] == pytest.approx(row["Pr > F"], rel=1e-6, abs=1e-14)


@st.composite
def mixed_data(draw: st.DrawFn, *, balanced: bool = False) -> pd.DataFrame:
    """One within factor (2-4 levels) x one between factor (2-3 groups, unequal sizes unless
    ``balanced``)."""
    k = draw(st.integers(2, 4))
    groups = draw(st.integers(2, 3))
    sizes = [draw(st.integers(k + 1, k + 8)) for _ in range(1 if balanced else groups)]
    sizes = sizes * groups if balanced else sizes
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    shift = rng.normal(0, 1, (groups, k))
    rows = []
    p = 0
    for g, size in enumerate(sizes):
        for _ in range(size):
            person = rng.normal()
            for level in range(k):
                y = person + shift[g, level] + rng.normal(0, 0.5 + level)
                rows.append({"participant": f"p{p}", "w": f"w{level}", "b": f"g{g}", "y": y})
            p += 1
    return pd.DataFrame(rows)


@pytest.mark.slow
@SETTINGS
@given(mixed_data(balanced=True))
def test_one_within_one_between_equals_pingouin_mixed_anova(data: pd.DataFrame) -> None:
    """Equal groups: pingouin's between sums of squares weight the groups by their sizes (type 2),
    which equals afex's type 3 only when the groups are equal (unequal ones: the R references)."""
    import pingouin as pg

    k = data["w"].nunique()
    design = AnalysisDesign.of(
        {"w": [f"w{i}" for i in range(k)]},
        {"b": [f"g{i}" for i in range(data["b"].nunique())]},
        order=["b", "w"],
    )
    ours = design_anova(data, design=design, dv="y").set_index("effect")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        theirs = pg.mixed_anova(
            data=data, dv="y", within="w", between="b", subject="participant", correction=True
        ).set_index("Source")
    for ours_name, their_name in (("b", "b"), ("w", "w"), ("b:w", "Interaction")):
        assert ours.loc[ours_name, "F"] == pytest.approx(theirs.loc[their_name, "F"], rel=1e-8)
        assert ours.loc[ours_name, "df1"] == theirs.loc[their_name, "DF1"]
        assert ours.loc[ours_name, "df2"] == theirs.loc[their_name, "DF2"]
        assert ours.loc[ours_name, "eta_p2"] == pytest.approx(theirs.loc[their_name, "np2"])
    if k > 2:  # pingouin reports the within effect's sphericity figures
        assert ours.loc["w", "eps_gg"] == pytest.approx(theirs.loc["w", "eps"], rel=1e-8)
        assert ours.loc["w", "p_gg"] == pytest.approx(theirs.loc["w", "p_GG_corr"], rel=1e-6)


@SETTINGS
@given(within_data(), st.integers(0, 2**32 - 1))
def test_shifting_a_participant_changes_no_within_effect(
    case: tuple[pd.DataFrame, AnalysisDesign], seed: int
) -> None:
    data, design = case
    rng = np.random.default_rng(seed)
    shifts = dict(zip(data["participant"].unique(), rng.normal(0, 10, 100), strict=False))
    shifted = data.assign(y=data["y"] + data["participant"].map(shifts))
    before = design_anova(data, design=design, dv="y")
    after = design_anova(shifted, design=design, dv="y")
    for column in ("F", "p", "eta_p2", "eps_gg", "eps_hf", "mauchly_p"):
        np.testing.assert_allclose(after[column], before[column], rtol=1e-6, atol=1e-9)
    eps = before["eps_gg"].dropna()
    d = before.loc[eps.index, "df1"] / 1  # per-effect d (within-only: df1 = d)
    assert ((eps >= 1 / d - 1e-12) & (eps <= 1 + 1e-12)).all()
    assert (before["eps_hf"].dropna() <= 1).all()


@SETTINGS
@given(mixed_data())
def test_level_order_of_a_between_factor_changes_no_test(data: pd.DataFrame) -> None:
    k = data["w"].nunique()
    groups = [f"g{i}" for i in range(data["b"].nunique())]
    within = {"w": [f"w{i}" for i in range(k)]}
    forward = design_anova(data, design=AnalysisDesign.of(within, {"b": groups}), dv="y")
    backward = design_anova(data, design=AnalysisDesign.of(within, {"b": groups[::-1]}), dv="y")
    np.testing.assert_allclose(backward["F"], forward["F"], rtol=1e-9)
    np.testing.assert_allclose(backward["eta_g2"], forward["eta_g2"], rtol=1e-9)

"""120 seeded data sets against R (fixtures/reference_sets.json; CI does not run R).

make_reference_sets.py made the data (N 3-200, effects of either sign and any size, 5- and
7-point scales with ties, constant responders, participants missing a condition);
make_reference_sets.R computed afex's ANOVA, effectsize's eta_p^2 CI and d_z with its CI, and
lmerTest's mixed models of 12 item-level sets. R 4.2.2, afex 1.2.1, effectsize 0.8.3, lme4
1.1-31, lmerTest 3.1-3 (Debian bookworm).
"""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pandas as pd
import pytest
from scipy import special

from analysis.anova import IncompleteDataWarning, complete_cases, rm_anova
from analysis.contrasts import effect_contrasts
from analysis.robustness import item_mixed_model

from .conftest import FIXTURES

REFERENCE = json.loads((FIXTURES / "reference_sets.json").read_text())
SETS = pd.read_csv(FIXTURES / "reference_sets.csv", dtype={"participant": str})
ITEMS = pd.read_csv(FIXTURES / "reference_items.csv", dtype={"participant": str})
LEVELS = {"rotation": ["off", "on"], "slide": ["off", "on"]}
WITHIN = ["rotation", "slide"]
EFFECTS = ("rotation", "slide", "rotation:slide")


def _close(ours: float, theirs: float | None, *, rel: float, abs_: float = 0.0) -> bool:
    if theirs is None:
        return not math.isfinite(ours)
    return bool(ours == pytest.approx(theirs, rel=rel, abs=abs_))


def _bound_is_exact(f_value: float, df1: float, df2: float, eta: float, probability: float) -> bool:
    """Whether an eta_p^2 bound solves P(F' <= F | ncp) = probability (to 1e-6)."""
    ncp = eta * df2 / (1 - eta)
    return bool(abs(special.ncfdtr(df1, df2, ncp, f_value) - probability) < 1e-6)


def _d_z_bound_is_exact(t_value: float, n: int, d_z: float, probability: float) -> bool:
    """Whether a d_z bound solves P(T' <= t | df = n - 1, ncp = d_z sqrt(n)) = probability."""
    value = special.nctdtr(n - 1, d_z * math.sqrt(n), t_value)
    return bool(abs(value - probability) < 1e-6)


def _afex_ges(rows: pd.DataFrame, effect: str) -> tuple[float, float]:
    """eta_G^2 of a 2 x 2 effect as Bakeman defines it, and as afex 1.2.1 computes it: with
    ``sum(unique(SSd))`` over the error SS (subjects and each effect's), so error SS that
    happen to be equal count once there."""
    wide = rows.pivot_table(index="participant", columns=WITHIN, values="score")
    y = wide.to_numpy().reshape(-1, 2, 2)
    n = len(y)
    subject = 4 * float(np.sum((y.mean(axis=(1, 2)) - y.mean()) ** 2))
    contrast = {
        "rotation": (y[:, 1].mean(axis=1) - y[:, 0].mean(axis=1)),
        "slide": (y[:, :, 1].mean(axis=1) - y[:, :, 0].mean(axis=1)),
        "rotation:slide": (y[:, 1, 1] - y[:, 1, 0] - y[:, 0, 1] + y[:, 0, 0]) / 2,
    }
    ss = {
        e: (float(n * c.mean() ** 2), float(np.sum((c - c.mean()) ** 2)))
        for e, c in contrast.items()
    }
    errors = [subject, *(e for _, e in ss.values())]
    effect_ss = ss[effect][0]
    unique = sum(dict.fromkeys(round(e, 10) for e in errors))
    return effect_ss / (effect_ss + sum(errors)), effect_ss / (effect_ss + unique)


def test_the_reference_set_is_what_the_issue_asks() -> None:
    assert len(REFERENCE["sets"]) >= 100 and len(REFERENCE["item_sets"]) >= 10
    assert REFERENCE["versions"]["afex"] == "1.2.1"
    sizes = SETS.groupby("set")["participant"].nunique()
    assert sizes.min() == 3 and sizes.max() >= 150
    constant = SETS.groupby(["set", "participant"])["score"].nunique() == 1
    assert constant.sum() >= 50  # constant responders in many sets


@pytest.mark.parametrize("name", sorted(REFERENCE["sets"]))
def test_anova_effect_sizes_and_contrasts_equal_r(name: str) -> None:
    expected = REFERENCE["sets"][name]
    rows = SETS[SETS["set"] == name]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IncompleteDataWarning)
        table = rm_anova(rows, dv="score", within=WITHIN, subject="participant")
    table = table.set_index("effect")
    complete, _ = complete_cases(rows, dv="score", within=WITHIN, subject="participant")
    contrasts = effect_contrasts(
        complete, dv="score", within=WITHIN, subject="participant", levels=LEVELS
    ).set_index("effect")
    assert int(table["n"].iloc[0]) == expected["n"]
    for effect in EFFECTS:
        ref, row, contrast = expected["effects"][effect], table.loc[effect], contrasts.loc[effect]
        assert (row["df1"], row["df2"]) == (ref["df1"], ref["df2"])
        if bool(row["undefined"]):
            # No error variance: afex prints an F of rounding noise (or NaN); ours is null.
            assert math.isnan(row["F"]) and (
                ref["F"] is None or ref["F"] > 1e12 or ref["F"] < 1e-12
            )
            continue
        # An F or eta_p^2 of 1e-28 is an effect SS of rounding noise: absolute tolerance.
        assert _close(row["F"], ref["F"], rel=1e-8, abs_=1e-12), (effect, row["F"], ref["F"])
        if row["F"] > 1e-12:  # (the p of an F of rounding noise is noise)
            assert _close(row["p"], ref["p"], rel=1e-7, abs_=1e-14), effect
        assert _close(row["eta_p2"], ref["pes"], rel=1e-8, abs_=1e-12), effect
        if not _close(row["eta_g2"], ref["ges"], rel=1e-8, abs_=1e-12):
            # afex sums only the distinct error SS (docs/analysis.md): equal ones (ties in
            # small integer data) count once there, and its eta_G^2 is too large.
            bakeman, afex_unique = _afex_ges(complete, effect)
            assert row["eta_g2"] == pytest.approx(bakeman, rel=1e-9)
            # Which ties R's unique() sees depends on the last bit of each SS: R's value lies
            # between the full denominator's and the one with every tie merged.
            assert bakeman < ref["ges"] <= afex_unique * (1 + 1e-9)
        for ours, theirs, probability in (
            (row["eta_p2_ci_low"], ref["eta_ci_low"], 0.95),
            (row["eta_p2_ci_high"], ref["eta_ci_high"], 0.05),
        ):
            if abs(ours - theirs) > 2e-5:
                # effectsize's optim stops early for some small F (docs/analysis.md): there
                # ours must be the exact bound and R's not.
                assert _bound_is_exact(row["F"], row["df1"], row["df2"], ours, probability)
                assert not _bound_is_exact(row["F"], row["df1"], row["df2"], theirs, probability)
        assert _close(contrast["mean_diff"], ref["mean_diff"], rel=1e-10, abs_=1e-12)
        if ref["t"] is None:
            assert math.isnan(contrast["t"])
            continue
        if abs(ref["t"]) < 1e-6:  # a mean difference of rounding noise: t and p are noise too
            assert abs(contrast["t"]) < 1e-6
            continue
        assert _close(contrast["t"], ref["t"], rel=1e-8), effect
        assert _close(contrast["p"], ref["p_t"], rel=1e-7, abs_=1e-14), effect
        assert _close(contrast["d_z"], ref["d_z"], rel=1e-8), effect
        for ours, theirs, probability in (
            (contrast["d_z_ci_low"], ref["d_z_ci_low"], 0.975),
            (contrast["d_z_ci_high"], ref["d_z_ci_high"], 0.025),
        ):
            if not _close(ours, theirs, rel=1e-5, abs_=1e-6):
                # effectsize 0.8.3's cohens_d interval is not the exact inversion for large |t|
                # (and collapses to 0 at t ~ 0): ours must be exact there and R's not.
                n = expected["n"]
                assert _d_z_bound_is_exact(contrast["t"], n, ours, probability), effect
                assert not _d_z_bound_is_exact(contrast["t"], n, theirs, probability), effect


def _items_of(name: str) -> pd.DataFrame:
    raw = ITEMS[ITEMS["set"] == name]
    return pd.DataFrame(
        {
            "participant": raw["participant"],
            "session_position": 1,
            "condition": "rotation " + raw["rotation"] + ", slide " + raw["slide"],
            "instrument": "q",
            "subscale": "m",
            "item_id": raw["item"],
            "value": raw["value"],
            "reverse_keyed": False,
            "answered_at": "",
        }
    )


# m04 is the set where statsmodels stopped 0.6 log-likelihood units short of lme4's optimum
# and said it had converged.
@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(REFERENCE["item_sets"]))
def test_mixed_model_equals_lmertest_with_satterthwaite_df(name: str) -> None:
    expected = REFERENCE["item_sets"][name]
    table = item_mixed_model(
        _items_of(name), measure="m", factors=LEVELS, scale_points=7
    ).set_index("effect")
    names = {"x0": "rotation", "x1": "slide", "x0:x1": "rotation:slide"}
    for term, ref in expected["effects"].items():
        row = table.loc[names[term]]
        # statsmodels and lme4 stop their REML searches at slightly different points.
        assert row["estimate"] == pytest.approx(ref["estimate"], rel=1e-6, abs=1e-9)
        assert row["se"] == pytest.approx(ref["se"], rel=1e-3)
        assert row["df"] == pytest.approx(ref["df"], rel=2e-3)
        assert row["t"] == pytest.approx(ref["t"], rel=1e-3)
        assert row["p"] == pytest.approx(ref["p"], rel=5e-3, abs=1e-8)
    assert np.isfinite(table["df"]).all()

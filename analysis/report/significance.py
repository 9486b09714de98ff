"""Which p decides "significant": the p corrected for sphericity where the report uses it, and
corrected across the measures (Holm by default) within the family the predictions define."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import pandas as pd

from analysis.corrections import Correction, adjust_p
from analysis.report.model import AnalysisReport, MeasureResult


def add_corrections(
    results: Sequence[MeasureResult], *, predicted: set[tuple[str, str]] | None = None
) -> None:
    """``p_holm`` and ``p_bonferroni`` per effect across the measures (the p used: corrected
    for sphericity where the report uses that one).

    The family of an effect is the measures the protocol's predictions test it on
    (``predicted``: (measure, effect) pairs), so a CSV's extra columns do not dilute the
    confirmatory tests; the other measures of that effect (exploratory) form a family of their
    own. Without predictions for an effect, every measure is in its one family."""
    predicted = predicted or set()
    effects = list(dict.fromkeys(e for r in results for e in r.anova["effect"]))
    for result in results:
        result.anova["p_holm"] = float("nan")
        result.anova["p_bonferroni"] = float("nan")
    for effect in effects:
        families: dict[bool, list[tuple[MeasureResult, Any, float]]] = {True: [], False: []}
        for result in results:
            index = result.anova.index[result.anova["effect"] == effect]
            if len(index):
                confirmatory = (result.measure, effect) in predicted
                families[confirmatory].append(
                    (result, index[0], p_used(result.anova.loc[index[0]]))
                )
        for members in families.values():
            ps = [p for _, _, p in members]
            for name in ("holm", "bonferroni"):
                for (result, index, _), adjusted in zip(members, adjust_p(ps, name), strict=True):
                    result.anova.loc[index, f"p_{name}"] = float(adjusted)


def p_corrected(row: Mapping[str, Any] | pd.Series, correction: str) -> float:
    """The corrected p of an ANOVA row (the uncorrected one for ``"none"``)."""
    if correction == Correction.NONE:
        return p_used(pd.Series(dict(row)))
    return float(row[f"p_{correction}"])


CORRECTION_NAMES = {
    Correction.HOLM: "Holm's correction",
    Correction.BONFERRONI: "Bonferroni's correction",
    Correction.NONE: "no correction",
}


def p_decision(row: pd.Series, correction: str | None) -> float:
    """The p that decides "significant": corrected across the measures where the report
    corrects (``p_holm`` by default), else the one :func:`p_used` gives."""
    if correction not in (None, Correction.NONE) and f"p_{correction}" in row:
        value = float(row[f"p_{correction}"])
        if math.isfinite(value):
            return value
    return p_used(row)


def interaction_significant(
    result: MeasureResult, *, alpha: float, correction: str | None = None
) -> bool:
    interactions = result.anova[result.anova["effect"].str.contains(":")]
    return any(p_decision(r, correction) < alpha for _, r in interactions.iterrows())


def p_used(row: pd.Series) -> float:
    if "eps_gg" in row and row["df1"] > 1 and not bool(row["sphericity"]):
        return float(row["p_gg"])
    return float(row["p"])


def shows_simple_effects(
    result: MeasureResult, report: AnalysisReport, corrected: str | None
) -> bool:
    """Simple effects follow up a significant interaction (after the report's correction);
    a design without an interaction (one factor of three levels) shows its pairs always."""
    if result.simple_effects.empty:
        return False
    if not result.anova["effect"].str.contains(":").any():
        return True
    return interaction_significant(
        result, alpha=report.alpha, correction=report.correction if corrected else None
    )


def correction_column(report: AnalysisReport) -> str | None:
    if report.correction == Correction.NONE or len(report.measures) < 2:
        return None
    return f"p_{report.correction}"

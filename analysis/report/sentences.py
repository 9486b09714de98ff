"""The paper-style sentences: each measure's ANOVA, its contrasts and simple effects, and the
predictions' readings, with APA symbols in the chosen markup."""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from typing import Any

import pandas as pd

from analysis import apa
from analysis.anova import ETA_CI_LEVEL
from analysis.corrections import Correction
from analysis.report.model import AnalysisReport, MeasureResult
from analysis.report.significance import (
    CORRECTION_NAMES,
    interaction_significant,
    p_decision,
)


def rows_of(table: pd.DataFrame) -> Iterator[Any]:
    """``table.itertuples()`` with rows typed Any (their columns are known by name only)."""
    return iter(table.itertuples())


def effect_phrase(effect: str) -> str:
    return " x ".join(effect.split(":"))


def _test_text(
    row: pd.Series, *, markup: apa.Markup, alpha: float, correction: str | None = None
) -> str:
    """The test of one effect, Greenhouse-Geisser corrected when sphericity is violated; with
    the 90% CI of eta_p^2 and, given a ``correction``, the p corrected across the measures."""
    corrected = None
    if correction not in (None, Correction.NONE) and f"p_{correction}" in row:
        corrected = (f"p_{correction}", float(row[f"p_{correction}"]))
    interval = None
    if "eta_p2_ci_low" in row and math.isfinite(row["eta_p2_ci_low"]):
        interval = (float(row["eta_p2_ci_low"]), float(row["eta_p2_ci_high"]))
    common = {
        "eta_p2": row["eta_p2"], "markup": markup, "alpha": alpha, "eta_p2_ci": interval,
        "ci_level": ETA_CI_LEVEL, "p_corrected": corrected,
    }  # fmt: skip
    if "eps_gg" in row and row["df1"] > 1 and not bool(row["sphericity"]):
        text = apa.format_f_test(row["F"], row["df1_gg"], row["df2_gg"], row["p_gg"], **common)
        epsilon = apa.format_number(row["eps_gg"], decimals=3, leading_zero=False)
        return f"{text}, Greenhouse-Geisser corrected, epsilon = {epsilon}"
    return apa.format_f_test(row["F"], row["df1"], row["df2"], row["p"], **common)


def result_sentences(
    result: MeasureResult,
    *,
    markup: apa.Markup = "text",
    alpha: float = 0.05,
    correction: str | None = None,
) -> str:
    """The paper-style paragraph of one measure's ANOVA.

    Example: "Repeated-measures ANOVA of warmth shows a significant effect of rotation
    (F(1,22) = 32.76, p < .001, eta_p^2 = .598, 90% CI [.359, .737]) and of slide (...). The
    interaction rotation x slide is not significant (F(1,22) = 0.74, p = .398, ...)." With a
    ``correction`` ("holm", "bonferroni") each test also gives its p corrected across the
    measures. An effect without error variance is said to have no test.
    """
    significant: list[tuple[str, str, str]] = []
    other: list[tuple[str, str, str]] = []
    undefined: list[str] = []
    for _, row in result.anova.iterrows():
        phrase = effect_phrase(row["effect"])
        if bool(row.get("undefined", False)):
            undefined.append(phrase)
            continue
        entry = (
            row["effect"],
            phrase,
            _test_text(row, markup=markup, alpha=alpha, correction=correction),
        )
        (significant if p_decision(row, correction) < alpha else other).append(entry)
    # "Warmth (RoSAS)" -> "warmth (RoSAS)": lower the sentence's noun, keep the acronym.
    name = result.label[:1].lower() + result.label[1:]
    sentences = []
    main_sig = [e for e in significant if ":" not in e[0]]
    inter_sig = [e for e in significant if ":" in e[0]]
    main_other = [e for e in other if ":" not in e[0]]
    inter_other = [e for e in other if ":" in e[0]]
    if main_sig:
        parts = [f"{phrase} ({test})" for _, phrase, test in main_sig]
        sentences.append(
            f"Repeated-measures ANOVA of {name} shows a significant effect of "
            + join_words([parts[0]] + [f"of {p}" for p in parts[1:]])
            + "."
        )
        if main_other:
            parts = [f"{phrase} ({test})" for _, phrase, test in main_other]
            sentences.append("No significant effect was observed for " + join_words(parts) + ".")
    elif main_other:
        parts = [f"{phrase} ({test})" for _, phrase, test in main_other]
        sentences.append(
            f"Repeated-measures ANOVA of {name} shows no significant effect of "
            + join_words([parts[0]] + [f"of {p}" for p in parts[1:]], last=" or ")
            + "."
        )
    for _, phrase, test in inter_sig:
        sentences.append(f"The interaction {phrase} is significant ({test}).")
    for _, phrase, test in inter_other:
        sentences.append(f"The interaction {phrase} is not significant ({test}).")
    if undefined:
        verb = "has" if len(undefined) == 1 else "have"
        sentences.append(
            f"{join_words(undefined).capitalize()} {verb} no test: the error variance is zero "
            "(every participant shows the same difference), so F, p and eta_p^2 are undefined."
        )
    if result.dropped:
        sentences.append(
            f"{len(result.dropped)} participant(s) with missing cells were left out "
            f"(listwise): {', '.join(result.dropped)}."
        )
    return " ".join(sentences)


def contrast_sentence(
    result: MeasureResult, *, markup: apa.Markup = "text", confidence: float = 0.95
) -> str:
    """The effects as raw mean differences with CIs and d_z: "In scale points (95% CI): rotation
    on - off M_diff = 0.88 [0.56, 1.19], d_z = 1.19 [0.65, 1.72]; ..."."""
    if result.contrasts.empty:
        return ""
    diff, dz = apa.symbol("M_diff", markup), apa.symbol("d_z", markup)
    parts = []
    for row in rows_of(result.contrasts):
        text = (
            f"{effect_phrase(row.effect)} {row.contrast if ':' not in row.effect else ''}".strip()
            + f" {diff} = {apa.format_number(row.mean_diff)} "
            f"[{apa.format_number(row.ci_low)}, {apa.format_number(row.ci_high)}]"
        )
        if math.isfinite(row.d_z):
            text += (
                f", {dz} = {apa.format_number(row.d_z)} "
                f"[{apa.format_number(row.d_z_ci_low)}, {apa.format_number(row.d_z_ci_high)}]"
            )
        parts.append(text)
    level = round(confidence * 100)
    return f"As mean differences in scale points ({level}% CI): " + "; ".join(parts) + "."


def simple_effects_sentence(
    result: MeasureResult,
    *,
    markup: apa.Markup = "text",
    alpha: float = 0.05,
    correction: str | None = None,
) -> str:
    """Simple effects, said when an interaction is significant - after the report's correction
    across the measures, given a ``correction`` - (else empty)."""
    if result.simple_effects.empty:
        return ""
    if not interaction_significant(result, alpha=alpha, correction=correction):
        return ""
    diff = apa.symbol("M_diff", markup)
    parts = []
    for row in rows_of(result.simple_effects):
        at = ", ".join(f"{f} {lv}" for f, lv in row.at.items())
        text = (
            f"{row.effect} {row.contrast}{' with ' + at if at else ''}: "
            f"{diff} = {apa.format_number(row.mean_diff)}, "
            + apa.format_t_test(row.t, row.df, row.p, markup=markup, alpha=alpha)
        )
        if row.p_holm != row.p and math.isfinite(row.p_holm):
            text += (
                f", {apa.symbol('p_holm', markup)} {apa.format_p_value(row.p_holm, markup=markup)}"
            )
        parts.append(text)
    return (
        "The interaction is significant; simple effects (paired t tests): " + "; ".join(parts) + "."
    )


def join_words(parts: Sequence[str], *, last: str = " and ") -> str:
    if len(parts) <= 1:
        return "".join(parts)
    return ", ".join(parts[:-1]) + last + parts[-1]


def predictions_sentence(predictions: pd.DataFrame, *, corrected: bool = False) -> str:
    """E.g. "Predictions P1, P2 and P3 are supported; P4 is not supported."

    ``corrected`` reads ``status_corrected`` (p corrected across the measures) instead.
    """
    column = "status_corrected" if corrected else "status"
    if column not in predictions:
        column = "status"
    supported = list(predictions.loc[predictions[column] == "supported", "id"])
    rejected = list(predictions.loc[predictions[column] == "not supported", "id"])
    untested = list(predictions.loc[predictions[column] == "not tested", "id"])
    undefined = list(predictions.loc[predictions[column] == "undefined", "id"])
    parts = []
    if supported:
        verb = "is" if len(supported) == 1 else "are"
        parts.append(f"{plural('Prediction', supported)} {join_words(supported)} {verb} supported")
    if rejected:
        verb = "is" if len(rejected) == 1 else "are"
        parts.append(f"{join_words(rejected)} {verb} not supported")
    if untested:
        verb = "was" if len(untested) == 1 else "were"
        parts.append(f"{join_words(untested)} {verb} not tested (no data)")
    if undefined:
        verb = "has" if len(undefined) == 1 else "have"
        parts.append(f"{join_words(undefined)} {verb} no test (zero error variance)")
    return ("; ".join(parts) + ".") if parts else "No predictions."


def predictions_readings(report: AnalysisReport) -> list[str]:
    """The uncorrected reading of the predictions (each test alone, as the paper read its own)
    and the corrected one, as sentences, saying which correction the protocol chose."""
    table = report.predictions
    if table.empty:
        return [no_predictions_text(report)]
    n_measures = len(report.measures)
    level = apa.format_number(report.alpha, decimals=2, leading_zero=False)
    lines = [f"Uncorrected (each test on its own at {level}): {predictions_sentence(table)}"]
    if report.correction == Correction.NONE:
        lines.append("No correction across the measures (the protocol's choice).")
    else:
        name = CORRECTION_NAMES[Correction(report.correction)]
        across = (
            f"across the {n_measures} measures, per effect"
            if n_measures != 1
            else "across the measures (only one analysed, so p is unchanged)"
        )
        if n_measures == 0:
            across = "across the measures (none analysed)"
        lines.append(
            f"With {name} {across} (the protocol's choice): "
            f"{predictions_sentence(table, corrected=True)}"
        )
    return lines


NO_SCORES = "These data hold no scores, so no measure could be analysed."


def no_predictions_text(report: AnalysisReport) -> str:
    """Why no prediction is tested: only a protocol registers predictions, and without them
    no test of the report is confirmatory."""
    where = (
        "the data came without a protocol"
        if report.dataset.predictions is None
        else "the protocol has no [[predictions]]"
    )
    return (
        f"No predictions were registered ({where}), so none is tested here: every test in this "
        "report is exploratory."
    )


def plural(word: str, items: Sequence[str]) -> str:
    return word + ("s" if len(items) > 1 else "")


def no_simple_effects_text(report: AnalysisReport, corrected: str | None) -> str:
    after = f" after {CORRECTION_NAMES[Correction(report.correction)]}" if corrected else ""
    return (
        f"Simple effects are not examined: the interaction is not significant{after} (they "
        "are in results.json for readers who want them)."
    )

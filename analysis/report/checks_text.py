"""Sentences about the checks around the ANOVA: outliers, the item-level mixed model, order
and period, floor and ceiling, constant responders."""

from __future__ import annotations

import html
from collections.abc import Sequence

from analysis import apa
from analysis.dataset import condition_label
from analysis.report.model import AnalysisReport, MeasureResult, constant_responders
from analysis.report.sentences import effect_phrase, join_words, rows_of
from analysis.report.significance import p_used
from analysis.robustness import FLOOR_CEILING_SHARE

# A section or table heading never stands alone: where it would have nothing under it, one of
# these says why.
NOTHING_ANALYSED = "No measure has an ANOVA (see Results), so there is nothing to check here."
RESIDUALS_NOTE = (
    "Residuals: score minus participant mean minus condition mean plus grand mean. For a "
    "one-df within effect the F test assumes the per-participant contrast to be normal."
)


def not_computed_text(what: str) -> str:
    """Said in place of a table whose quantity failed (its reason is in the provenance list)."""
    return f'Not computed: {what} (the reason is under "Not computed" at the top).'


def reliability_absent_text(report: AnalysisReport) -> str:
    if report.dataset.items.empty:
        return "No item-level answers in this dataset (scores only), so no alpha."
    return not_computed_text("the reliability of the subscales")


def outlier_text(result: MeasureResult, factors: Sequence[str]) -> str:
    if result.outliers.empty:
        return "No score outside 1.5 IQR of its condition's quartiles."
    parts = []
    for _, row in result.outliers.iterrows():
        where = condition_label({f: str(row[f]) for f in factors})
        kind = "extreme" if row["is_extreme"] else "outlier"
        parts.append(f"{row['participant']} ({where}: {apa.format_number(row['value'])}, {kind})")
    return "Boxplot-rule outliers: " + "; ".join(parts) + "."


def mixed_text(result: MeasureResult, *, alpha: float) -> str:
    if result.mixed.empty:
        if result.mixed.attrs.get("reason"):
            return f"No mixed model: {result.mixed.attrs['reason']}."
        return "No mixed model."
    answers = int(result.mixed["n_answers"].iloc[0])
    people = int(result.mixed["n"].iloc[0])
    anova = result.anova.set_index("effect")
    differs = []
    for row in rows_of(result.mixed):
        if row.effect not in anova.index or bool(anova.loc[row.effect].get("undefined", False)):
            continue
        if (row.p < alpha) != (p_used(anova.loc[row.effect]) < alpha):
            differs.append(effect_phrase(row.effect))
    if not result.mixed.attrs.get("converged", True):
        # A fit that stopped before its optimum says nothing about the ANOVA either way.
        verdict = (
            "The fit did not converge, so its estimates are not a check of the ANOVA: they are "
            "shown for completeness only."
        )
    elif not differs:
        verdict = "It agrees with the ANOVA on the significance of every effect."
    else:
        verdict = f"It differs from the ANOVA on the significance of {join_words(differs)}."
    method = result.mixed.attrs.get("df_method", "Satterthwaite")
    tests = (
        "t tests with Satterthwaite df, as lmerTest"
        if method == "Satterthwaite"
        else f"tests: {method}"
    )
    converged = "" if result.mixed.attrs.get("converged", True) else " - did not converge"
    return (
        f"Linear mixed model of the {answers} item answers of {people} participants (REML; "
        "random intercepts for participant, participant x session and item; effects coded "
        f"-1/2, +1/2; {tests}){converged}. Nobody is dropped listwise. {verdict}"
    )


def order_text(result: MeasureResult, *, alpha: float, markup: apa.Markup = "text") -> str:
    """Period and order checks: the period effect adjusted for condition (the crossover model;
    the one-way ANOVA by position would count a condition effect of unbalanced orders as a
    period effect), then the order groups' mixed ANOVA."""
    order = result.order
    if not order:
        return ""
    escape = html.escape if markup == "html" else str
    if not order.get("available"):
        reason = escape(str(order.get("reason", "no session positions")))
        return f"Order and period: not checked ({reason})."
    means = ", ".join(f"{k}: {apa.format_number(v)}" for k, v in order["period"]["means"].items())
    adjusted = order.get("period_adjusted", {})
    if adjusted.get("available"):
        test = apa.format_f_test(
            adjusted["F"], adjusted["df1"], adjusted["df2"], adjusted["p"],
            eta_p2=adjusted["eta_p2"], alpha=alpha, markup=markup,
        )  # fmt: skip
        # A non-significant test is no evidence of absence: say what was (not) detected.
        verdict = (
            "has a significant effect on the scores"
            if adjusted["p"] < alpha
            else "shows no significant effect on the scores (which does not show there is none)"
        )
        text = (
            f"Session position (period), adjusted for condition (participant + condition + "
            f"position), {verdict} ({test}; mean by position {means})."
        )
    else:
        reason = escape(str(adjusted.get("reason", "not computed")))
        text = f"Session position (period): not checked, {reason} (mean by position {means})."
    groups = order.get("order", {})
    if "reason" in groups:
        text += f" Order groups not compared: {escape(str(groups['reason']))}."
    else:
        for key in ("order", "condition x order"):
            if key in groups:
                g = groups[key]
                part = apa.format_f_test(
                    g["F"], g["df1"], g["df2"], g["p"], eta_p2=g["eta_p2"], alpha=alpha,
                    markup=markup,
                )  # fmt: skip
                label = (
                    "Order group (between)" if key == "order" else "Condition x order (carry-over)"
                )
                text += f" {label}: {part}."
    return text


def _constant_text(result: MeasureResult) -> str:
    same = constant_responders(result)
    if not same:
        return ""
    return (
        f" {len(same)} participant(s) gave the same score in every condition ({', '.join(same)}):"
        " constant responders, worth checking for inattentive answering."
    )


def floor_text(result: MeasureResult) -> str:
    return _floor_ceiling_text(result) + _constant_text(result)


def _floor_ceiling_text(result: MeasureResult) -> str:
    if result.floor_ceiling.empty:
        return "The floor and ceiling check was not computed."
    flagged = result.floor_ceiling[result.floor_ceiling["flag"] != ""]
    share = round(FLOOR_CEILING_SHARE * 100)
    if flagged.empty:
        return f"No condition has more than {share}% of its scores at an end of the scale."
    return (
        f"{len(flagged)} condition(s) have more than {share}% of scores at an end of the scale "
        "(floor or ceiling): effects there are compressed."
    )

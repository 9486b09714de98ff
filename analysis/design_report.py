"""The report of any design: a section per measure with every effect, its sphericity corrections,
the post-hoc pairs, the cell means and an interaction plot.

Used by ``study-app analyze --protocol`` for designs the paper-style report does not cover
(three or more within factors, between factors). Effects whose within part has more than one
degree of freedom are read, as afex reports them by default, with the Greenhouse-Geisser
correction (df multiplied by eps_GG); the table shows the uncorrected, GG and HF p and Mauchly's
test beside it.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pandas as pd
from scipy import special

from analysis.apa import Markup, format_effect_size, format_f_test, format_number, format_p_value
from analysis.dataset import StudyDataset
from analysis.design_data import between_groups, within_cells
from analysis.design_predictions import read_predictions
from analysis.design_results import DesignResults, MeasureAnalysis

if TYPE_CHECKING:
    from matplotlib.figure import Figure

CONFIDENCE = 0.95


def cell_descriptives(analysis: MeasureAnalysis, *, confidence: float = CONFIDENCE) -> pd.DataFrame:
    """Mean, SD, n and the ordinary ``confidence`` CI of the mean per cell of the design (every
    within cell x between group), factor columns in protocol order."""
    prepared = analysis.data
    design = prepared.design
    within, between = list(design.within), list(design.between)
    rows = []
    for g, group in enumerate(between_groups(design)):
        values = prepared.y[prepared.group == g]
        for c, cell in enumerate(within_cells(design)):
            column = values[:, c]
            n = column.size
            mean = float(column.mean())
            sd = float(column.std(ddof=1)) if n > 1 else math.nan
            half = (
                float(special.stdtrit(n - 1, 0.5 + confidence / 2)) * sd / math.sqrt(n)
                if n > 1
                else math.nan
            )
            levels = {
                **dict(zip(between, group, strict=True)),
                **dict(zip(within, cell, strict=True)),
            }
            rows.append(
                {
                    **{f: levels[f] for f in design.names},
                    "mean": mean,
                    "sd": sd,
                    "n": n,
                    "ci_low": mean - half,
                    "ci_high": mean + half,
                    "ci": "ordinary",
                }
            )
    return pd.DataFrame(rows)


def effect_sentence(
    row: Mapping[Any, Any], *, markup: Markup = "markdown", alpha: float = 0.05
) -> str:
    """One effect in APA style; a multi-df within effect with its GG-corrected df and p."""
    f_value, df1, df2 = float(row["F"]), float(row["df1"]), float(row["df2"])
    p = float(row["p"])
    eps = float(row["eps_gg"])
    corrected = math.isfinite(eps)
    text = format_f_test(
        f_value,
        df1 * eps if corrected else df1,
        df2 * eps if corrected else df2,
        float(row["p_gg"]) if corrected else p,
        eta_p2=float(row["eta_p2"]),
        eta_g2=float(row["eta_g2"]),
        markup=markup,
        alpha=alpha,
    )
    if corrected:
        text += f" (Greenhouse-Geisser, eps = {format_number(eps, decimals=3)})"
    return text


def _p(value: Any) -> str:
    number = float(value)
    return "" if not math.isfinite(number) else format_p_value(number).removeprefix("= ")


def _effects_table(anova: pd.DataFrame) -> list[str]:
    lines = [
        "| Effect | F | df1 | df2 | p | eta_p^2 | eta_G^2 | eps_GG | p_GG | eps_HF | p_HF "
        "| Mauchly p |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in anova.to_dict(orient="records"):
        name = " x ".join(str(row["effect"]).split(":"))
        eps_gg = float(row["eps_gg"])
        lines.append(
            f"| {name} | {format_number(float(row['F']))} "
            f"| {format_number(row['df1'], decimals=0)} "
            f"| {format_number(row['df2'], decimals=0)} | {_p(row['p'])} "
            f"| {format_effect_size(float(row['eta_p2'])).removeprefix('= ')} "
            f"| {format_effect_size(float(row['eta_g2'])).removeprefix('= ')} "
            f"| {format_number(eps_gg, decimals=3) if math.isfinite(eps_gg) else ''} "
            f"| {_p(row['p_gg'])} "
            f"| {format_number(float(row['eps_hf']), decimals=3) if math.isfinite(eps_gg) else ''} "
            f"| {_p(row['p_hf'])} | {_p(row['mauchly_p'])} |"
        )
    return lines


def posthoc_table(posthoc: pd.DataFrame) -> list[str]:
    lines = [
        "| Factor | Contrast | Difference | SE | t | df | p | p_Holm |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in posthoc.to_dict(orient="records"):
        lines.append(
            f"| {row['factor']} | {row['contrast']} | {format_number(row['estimate'])} "
            f"| {format_number(row['se'])} | {format_number(row['t'])} "
            f"| {format_number(row['df'], decimals=0)} | {_p(row['p'])} | {_p(row['p_holm'])} |"
        )
    return lines


def _descriptives_table(descriptives: pd.DataFrame, names: list[str]) -> list[str]:
    lines = [
        "| " + " | ".join(names) + " | M | SD | n | 95% CI |",
        "|" + "---|" * (len(names) + 4),
    ]
    for row in descriptives.to_dict(orient="records"):
        lines.append(
            "| "
            + " | ".join(str(row[f]) for f in names)
            + f" | {format_number(row['mean'])} | {format_number(row['sd'])} | {row['n']} "
            f"| [{format_number(row['ci_low'])}, {format_number(row['ci_high'])}] |"
        )
    return lines


def render_design_markdown(
    results: DesignResults,
    dataset: StudyDataset,
    *,
    alpha: float = 0.05,
    figure_dir: str | None = None,
    predictions: Sequence[Any] = (),
) -> str:
    """The whole report as Markdown (``figure_dir``: where the figures are, to link them;
    ``predictions``: the protocol's, read by :mod:`analysis.design_predictions`)."""
    design = results.design
    described = "; ".join(f"{f.id} ({f.kind}: {', '.join(f.levels)})" for f in design.factors)
    lines = [
        f"# Analysis: {dataset.protocol_name}",
        "",
        f"Design: {described}. Source: {dataset.source or 'database'} "
        f"(protocol {dataset.protocol_hash}).",
        "",
        "Repeated-measures / mixed ANOVA with type 3 sums of squares (effect coding), as afex; "
        "within effects with more than two levels are read with the Greenhouse-Geisser "
        "correction, Huynh-Feldt and Mauchly's test beside it; post-hoc pairs of every factor "
        "with more than two levels, Holm-corrected, as emmeans.",
        "",
    ]
    for analysis in results.measures:
        label = dataset.measure_label(analysis.measure)
        groups = analysis.anova.attrs.get("group_sizes", {})
        sizes = (
            " (" + ", ".join(f"{g}: {n}" for g, n in groups.items()) + ")" if design.between else ""
        )
        lines += [f"## {label}", "", f"N = {analysis.data.n}{sizes}."]
        if analysis.data.dropped:
            lines.append(
                "Left out (missing cells): "
                + "; ".join(f"{p} ({', '.join(c)})" for p, c in analysis.data.dropped.items())
                + "."
            )
        lines.append("")
        for row in analysis.anova.to_dict(orient="records"):
            name = " x ".join(str(row["effect"]).split(":"))
            lines.append(f"- {name}: {effect_sentence(row, alpha=alpha)}")
        lines += ["", *_effects_table(analysis.anova), ""]
        if not analysis.posthoc.empty:
            lines += ["Post-hoc pairs (Holm):", "", *posthoc_table(analysis.posthoc), ""]
        lines += [
            "Cell means:",
            "",
            *_descriptives_table(cell_descriptives(analysis), design.names),
            "",
        ]
        if figure_dir is not None:
            lines += [f"![{label}]({figure_dir}/{analysis.measure}.png)", ""]
    for measure, reason in results.not_analysed.items():
        lines += [f"## {dataset.measure_label(measure)}", "", f"Not analysed: {reason}", ""]
    if predictions:
        lines += [
            "## Predictions",
            "",
            "| id | prediction | measure | effect | direction | reading | evidence |",
            "|---|---|---|---|---|---|---|",
        ]
        for r in read_predictions(results, predictions, alpha=alpha):
            lines.append(
                f"| {r['id']} | {r['text']} | {r['dv']} | {r['effect']} | {r['direction']} "
                f"| {r['status']} | {r['evidence']} |"
            )
        lines.append("")
    return "\n".join(lines)


def plot_factors(analysis: MeasureAnalysis) -> dict[str, tuple[str, ...]]:
    """Factors in plot order: the x axis is the first factor with the most levels (a k-level
    factor's trend reads along the axis), the others are the lines."""
    factors = {f.id: f.levels for f in analysis.data.design.factors}
    x = max(factors, key=lambda f: len(factors[f]))
    return {x: factors[x], **{f: lv for f, lv in factors.items() if f != x}}


def design_figure(analysis: MeasureAnalysis, dataset: StudyDataset) -> Figure:
    """Interaction plot of one measure: cell means with 95% CIs, a line per combination of the
    other factors."""
    from analysis.plots import plot_condition_means

    return plot_condition_means(
        cell_descriptives(analysis),
        factors=plot_factors(analysis),
        title=dataset.measure_label(analysis.measure),
        y_range=(1, dataset.scale_points),
        kind="point",
    )


def save_design_report(
    results: DesignResults,
    dataset: StudyDataset,
    *,
    out_dir: Path,
    payload: Mapping[str, Any],
    alpha: float = 0.05,
    predictions: Sequence[Any] = (),
) -> list[Path]:
    """Write report.md, results.json (``payload``) and figures/<measure>.png|svg."""
    from analysis.plots import save_figure

    out_dir.mkdir(parents=True, exist_ok=True)
    figures = out_dir / "figures"
    figures.mkdir(exist_ok=True)
    paths = []
    for analysis in results.measures:
        paths += save_figure(design_figure(analysis, dataset), figures / analysis.measure)
    report = out_dir / "report.md"
    report.write_text(
        render_design_markdown(
            results, dataset, alpha=alpha, figure_dir="figures", predictions=predictions
        )
    )
    data = out_dir / "results.json"
    data.write_text(json.dumps(payload, indent=1, allow_nan=False) + "\n")
    return [report, data, *paths]

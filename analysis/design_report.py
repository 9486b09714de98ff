"""The report of any design: a section per measure with every effect, its sphericity corrections,
the post-hoc pairs, the cell means and an interaction plot.

Used by ``study-app analyze --protocol`` for designs the paper-style report does not cover
(three or more within factors, between factors). Effects whose within part has more than one
degree of freedom are read, as afex reports them by default, with the Greenhouse-Geisser
correction (df multiplied by eps_GG); the table shows the uncorrected, GG and HF p and Mauchly's
test beside it.
"""

from __future__ import annotations

import html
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
from analysis.design_results import DesignResults, MeasureAnalysis, analyse_design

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


# A report is a list of blocks, rendered as Markdown or HTML:
# ("h1" | "h2" | "p", text), ("ul", [items]), ("table", header, rows), ("img", path, alt).
Block = tuple[Any, ...]


def _effects_rows(anova: pd.DataFrame) -> list[list[str]]:
    rows = []
    for row in anova.to_dict(orient="records"):
        eps_gg = float(row["eps_gg"])
        multi = math.isfinite(eps_gg)
        rows.append(
            [
                " x ".join(str(row["effect"]).split(":")),
                format_number(float(row["F"])),
                format_number(row["df1"], decimals=0),
                format_number(row["df2"], decimals=0),
                _p(row["p"]),
                format_effect_size(float(row["eta_p2"])).removeprefix("= "),
                format_effect_size(float(row["eta_g2"])).removeprefix("= "),
                format_number(eps_gg, decimals=3) if multi else "",
                _p(row["p_gg"]),
                format_number(float(row["eps_hf"]), decimals=3) if multi else "",
                _p(row["p_hf"]),
                _p(row["mauchly_p"]),
            ]
        )
    return rows


EFFECTS_HEADER = [
    "Effect", "F", "df1", "df2", "p", "eta_p^2", "eta_G^2", "eps_GG", "p_GG", "eps_HF", "p_HF",
    "Mauchly p",
]  # fmt: skip
POSTHOC_HEADER = ["Factor", "Contrast", "Difference", "SE", "t", "df", "p", "p_Holm"]


def posthoc_rows(posthoc: pd.DataFrame) -> list[list[str]]:
    return [
        [
            str(row["factor"]),
            str(row["contrast"]),
            format_number(row["estimate"]),
            format_number(row["se"]),
            format_number(row["t"]),
            format_number(row["df"], decimals=0),
            _p(row["p"]),
            _p(row["p_holm"]),
        ]
        for row in posthoc.to_dict(orient="records")
    ]


def _descriptives_rows(descriptives: pd.DataFrame, names: list[str]) -> list[list[str]]:
    return [
        [
            *(str(row[f]) for f in names),
            format_number(row["mean"]),
            format_number(row["sd"]),
            str(row["n"]),
            f"[{format_number(row['ci_low'])}, {format_number(row['ci_high'])}]",
        ]
        for row in descriptives.to_dict(orient="records")
    ]


def report_blocks(
    results: DesignResults,
    dataset: StudyDataset,
    *,
    alpha: float = 0.05,
    figure_dir: str | None = None,
    predictions: Sequence[Any] = (),
    markup: Markup = "markdown",
    inline_figures: Mapping[str, str] | None = None,
) -> list[Block]:
    """The report's content, in order (see :data:`Block`); sentences in ``markup``;
    ``inline_figures``: measure -> SVG text drawn in place (the dashboard's page)."""
    design = results.design
    described = "; ".join(f"{f.id} ({f.kind}: {', '.join(f.levels)})" for f in design.factors)
    blocks: list[Block] = [
        ("h1", f"Analysis: {dataset.protocol_name}"),
        (
            "p",
            f"Design: {described}. Source: {dataset.source or 'database'} "
            f"(protocol {dataset.protocol_hash}).",
        ),
        (
            "p",
            "Repeated-measures / mixed ANOVA with type 3 sums of squares (effect coding), as "
            "afex; within effects with more than two levels are read with the "
            "Greenhouse-Geisser correction, Huynh-Feldt and Mauchly's test beside it; post-hoc "
            "pairs of every factor with more than two levels, Holm-corrected, as emmeans.",
        ),
    ]
    for analysis in results.measures:
        label = dataset.measure_label(analysis.measure)
        groups = analysis.anova.attrs.get("group_sizes", {})
        sizes = (
            " (" + ", ".join(f"{g}: {n}" for g, n in groups.items()) + ")" if design.between else ""
        )
        count = f"N = {analysis.data.n}{sizes}."
        if analysis.data.dropped:
            count += (
                " Left out (missing cells): "
                + "; ".join(f"{p} ({', '.join(c)})" for p, c in analysis.data.dropped.items())
                + "."
            )
        blocks += [("h2", label), ("p", count)]
        blocks.append(
            (
                "ul",
                [
                    f"{' x '.join(str(row['effect']).split(':'))}: "
                    f"{effect_sentence(row, alpha=alpha, markup=markup)}"
                    for row in analysis.anova.to_dict(orient="records")
                ],
            )
        )
        blocks.append(("table", EFFECTS_HEADER, _effects_rows(analysis.anova)))
        if not analysis.posthoc.empty:
            blocks += [
                ("p", "Post-hoc pairs (Holm):"),
                ("table", POSTHOC_HEADER, posthoc_rows(analysis.posthoc)),
            ]
        blocks += [
            ("p", "Cell means:"),
            (
                "table",
                [*design.names, "M", "SD", "n", "95% CI"],
                _descriptives_rows(cell_descriptives(analysis), design.names),
            ),
        ]
        if figure_dir is not None:
            blocks.append(("img", f"{figure_dir}/{analysis.measure}.png", label))
        if inline_figures and analysis.measure in inline_figures:
            blocks.append(("svg", inline_figures[analysis.measure]))
    for measure, reason in results.not_analysed.items():
        blocks += [("h2", dataset.measure_label(measure)), ("p", f"Not analysed: {reason}")]
    if predictions:
        blocks += [
            ("h2", "Predictions"),
            (
                "table",
                ["id", "prediction", "measure", "effect", "direction", "reading", "evidence"],
                [
                    [
                        str(r[k])
                        for k in ("id", "text", "dv", "effect", "direction", "status", "evidence")
                    ]  # fmt: skip
                    for r in read_predictions(results, predictions, alpha=alpha)
                ],
            ),
        ]
    return blocks


def _markdown(blocks: Sequence[Block]) -> str:
    lines: list[str] = []
    for block in blocks:
        kind = block[0]
        if kind == "h1":
            lines += [f"# {block[1]}", ""]
        elif kind == "h2":
            lines += [f"## {block[1]}", ""]
        elif kind == "p":
            lines += [block[1], ""]
        elif kind == "ul":
            lines += [*(f"- {item}" for item in block[1]), ""]
        elif kind == "table":
            header, rows = block[1], block[2]
            lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
            lines += ["| " + " | ".join(row) + " |" for row in rows]
            lines.append("")
        elif kind == "img":
            lines += [f"![{block[2]}]({block[1]})", ""]
    return "\n".join(lines)


def _html(blocks: Sequence[Block], *, title: str, standalone: bool = True) -> str:
    """A standalone page, or the body alone to embed. Sentences were built with HTML markup and
    SVG comes from matplotlib; every other text is escaped."""
    parts = (
        [
            "<!DOCTYPE html>",
            '<html lang="en"><head><meta charset="utf-8">',
            f"<title>{html.escape(title)}</title>",
            "<style>body{font-family:system-ui,sans-serif;max-width:64rem;margin:2rem auto;"
            "padding:0 1rem;line-height:1.45}table{border-collapse:collapse;margin:.75rem 0}"
            "th,td{border:1px solid #ccc;padding:.2rem .5rem;text-align:left}"
            "img{max-width:100%}</style></head><body>",
        ]
        if standalone
        else ['<div class="design-report">']
    )
    for block in blocks:
        kind = block[0]
        if kind in ("h1", "h2", "p"):
            parts.append(f"<{kind}>{html.escape(block[1])}</{kind}>")
        elif kind == "ul":
            items = "".join(f"<li>{item}</li>" for item in block[1])  # HTML-marked sentences
            parts.append(f"<ul>{items}</ul>")
        elif kind == "table":
            head = "".join(f"<th>{html.escape(h)}</th>" for h in block[1])
            body = "".join(
                "<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>"
                for row in block[2]
            )
            parts.append(f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>")
        elif kind == "img":
            parts.append(f'<img src="{html.escape(block[1])}" alt="{html.escape(block[2])}">')
        elif kind == "svg":
            parts.append(f'<figure class="figure">{block[1]}</figure>')
    parts.append("</body></html>" if standalone else "</div>")
    return "\n".join(parts) + "\n"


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
    return _markdown(
        report_blocks(results, dataset, alpha=alpha, figure_dir=figure_dir, predictions=predictions)
    )


def render_design_html(
    results: DesignResults,
    dataset: StudyDataset,
    *,
    alpha: float = 0.05,
    figure_dir: str | None = None,
    predictions: Sequence[Any] = (),
) -> str:
    """The whole report as a standalone HTML page."""
    blocks = report_blocks(
        results,
        dataset,
        alpha=alpha,
        figure_dir=figure_dir,
        predictions=predictions,
        markup="html",
    )
    return _html(blocks, title=f"Analysis: {dataset.protocol_name}")


def design_html_fragment(dataset: StudyDataset) -> str:
    """The report of ``dataset`` under its own design (:func:`design_of_dataset`) as an HTML
    fragment with inline SVG figures, for the dashboard: what a study with between factors or
    three or more within factors shows instead of the paper-style report."""
    from analysis.design_results import design_of_dataset
    from analysis.fail_soft import attempt
    from analysis.report.figures import svg_text

    results = analyse_design(dataset, design_of_dataset(dataset))
    figures = {}
    for analysis in results.measures:

        def draw(a: MeasureAnalysis = analysis) -> str | None:
            return str(svg_text(design_figure(a, dataset)))

        svg = attempt(f"the figure of {analysis.measure}", draw, None)
        if svg is not None:
            figures[analysis.measure] = svg
    blocks = report_blocks(
        results,
        dataset,
        predictions=dataset.predictions or (),
        markup="html",
        inline_figures=figures,
    )
    return _html(blocks, title=f"Analysis: {dataset.protocol_name}", standalone=False)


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
    """Write report.html, report.md, results.json (``payload``) and figures/<measure>.png|svg."""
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
    page = out_dir / "report.html"
    page.write_text(
        render_design_html(
            results, dataset, alpha=alpha, figure_dir="figures", predictions=predictions
        )
    )
    data = out_dir / "results.json"
    data.write_text(json.dumps(payload, indent=1, allow_nan=False) + "\n")
    return [page, report, data, *paths]

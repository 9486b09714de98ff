"""The report as Markdown (``report.md`` and what ``study-app analyze`` prints)."""

from __future__ import annotations

from collections.abc import Collection, Sequence

from analysis.report.checks_text import (
    NOTHING_ANALYSED,
    RESIDUALS_NOTE,
    floor_text,
    mixed_text,
    not_computed_text,
    order_text,
    outlier_text,
    reliability_absent_text,
)
from analysis.report.figures import figure_stem
from analysis.report.model import AnalysisReport
from analysis.report.provenance import provenance
from analysis.report.sentences import (
    NO_SCORES,
    contrast_sentence,
    no_simple_effects_text,
    predictions_readings,
    result_sentences,
    rows_of,
    simple_effects_sentence,
)
from analysis.report.significance import correction_column, shows_simple_effects
from analysis.report.tables import (
    BAYES_HEADER,
    CONTRAST_HEADER,
    FLOOR_HEADER,
    MIXED_HEADER,
    NORMALITY_HEADER,
    POSTHOC_HEADER,
    POSTHOC_TEXT,
    RELIABILITY_HEADER,
    SIMPLE_HEADER,
    anova_header,
    anova_rows,
    bayes_rows,
    contrast_rows,
    descriptive_header,
    descriptive_rows,
    floor_rows,
    header_cell,
    mixed_rows,
    normality_rows,
    posthoc_rows,
    reliability_rows,
    simple_rows,
)


def md_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    head = [header_cell(h, "markdown") for h in header]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(c.replace("|", "\\|") for c in row) + " |" for row in rows]
    return lines


def render_markdown(
    report: AnalysisReport,
    *,
    figure_dir: str | None = "figures",
    written: Collection[str] | None = None,
) -> str:
    """The report as Markdown; figures referenced as ``<figure_dir>/<measure>.png``.

    ``written``: the files :func:`~analysis.report.save_report` wrote (``figures/warmth.png``);
    given, a figure that could not be drawn is not linked (no broken image in report.md)."""

    def linked(image: str) -> bool:
        return figure_dir is not None and (written is None or image in written)

    ds = report.dataset
    factors = list(report.display_factors)
    corrected = correction_column(report)
    lines = [f"# Analysis report: {ds.protocol_name}", "", *provenance(report), ""]
    lines += ["## Results", ""]
    if not report.measures and not report.not_analysed:
        lines += [NO_SCORES, ""]
    for measure, reason in report.not_analysed.items():
        lines += [f"### {ds.measure_label(measure)}", "", f"No ANOVA: {reason}.", ""]
    for result in report.measures:
        # APA symbols as docs/analysis.md promises: italics and Greek letters (*F*, *η*²p).
        paragraph = result_sentences(
            result, markup="markdown", alpha=report.alpha,
            correction=report.correction if corrected else None,
        )  # fmt: skip
        extra = " ".join(
            t for t in (
                contrast_sentence(result, markup="markdown", confidence=report.confidence),
                simple_effects_sentence(
                    result, markup="markdown", alpha=report.alpha,
                    correction=report.correction if corrected else None,
                ),
            ) if t
        )  # fmt: skip
        lines += [f"### {result.label}", "", paragraph, ""]
        if extra:
            lines += [extra, ""]
        image = f"{figure_dir}/{figure_stem(result.measure)}.png"
        if linked(image):
            lines += [f"![{result.label}: means per condition]({image})", ""]
        lines += md_table(
            anova_header(result, corrected),
            anova_rows(result, alpha=report.alpha, corrected=corrected),
        )
        lines += [""]
        if not result.contrasts.empty:
            lines += md_table(CONTRAST_HEADER, contrast_rows(result, alpha=report.alpha))
            lines += [""]
        if not result.posthoc.empty:
            lines += [POSTHOC_TEXT, ""]
            lines += md_table(POSTHOC_HEADER, posthoc_rows(result, alpha=report.alpha))
            lines += [""]
        if shows_simple_effects(result, report, corrected):
            lines += ["Simple effects (paired t tests; Holm within each factor at each level):", ""]
            lines += md_table(SIMPLE_HEADER, simple_rows(result, alpha=report.alpha))
            lines += [""]
        elif not result.simple_effects.empty:
            lines += [no_simple_effects_text(report, corrected), ""]
        if result.descriptives.empty:
            lines += [not_computed_text("the descriptives"), ""]
        else:
            lines += md_table(
                descriptive_header(report.confidence, report.ci),
                descriptive_rows(result, factors, report.confidence),
            )
            lines += [""]
    lines += ["## Predictions", ""]
    for sentence in predictions_readings(report):
        lines += [sentence, ""]
    if not report.predictions.empty:
        lines += md_table(
            ["id", "prediction", "measure", "effect", "direction", "uncorrected", "corrected",
             "evidence"],
            [
                [str(v) for v in (r.id, r.text, r.dv, r.effect, r.direction, r.status,
                                  r.status_corrected, r.evidence)]
                for r in rows_of(report.predictions)
            ],
        )  # fmt: skip
        lines += [""]
    lines += ["## Robustness", ""]
    if not report.measures:
        lines += [NOTHING_ANALYSED, ""]
    for result in report.measures:
        lines += [f"### {result.label}", ""]
        if report.robustness:
            lines += [mixed_text(result, alpha=report.alpha), ""]
            if not result.mixed.empty:
                lines += md_table(MIXED_HEADER, mixed_rows(result, alpha=report.alpha)) + [""]
            if not result.bayes.empty:
                lines += [
                    "JZS Bayes factors of the paired contrasts (Cauchy prior, r = .707):",
                    "",
                ]
                lines += md_table(BAYES_HEADER, bayes_rows(result)) + [""]
            order = order_text(result, alpha=report.alpha, markup="markdown")
            if order:
                lines += [order, ""]
        lines += [floor_text(result), ""]
        if not result.floor_ceiling.empty:
            lines += md_table(FLOOR_HEADER, floor_rows(result, factors)) + [""]
        image = f"{figure_dir}/{figure_stem(result.measure)}_qq.png"
        if linked(image):
            lines += [f"![{result.label}: normal Q-Q plot of the residuals]({image})", ""]
    lines += ["## Reliability (Cronbach's alpha, McDonald's omega)", ""]
    if report.reliability.empty:
        lines.append(reliability_absent_text(report))
    else:
        lines += md_table(RELIABILITY_HEADER, reliability_rows(report.reliability))
    lines += ["", "## Assumption checks", ""]
    if not report.measures:
        lines += [NOTHING_ANALYSED, ""]
    for result in report.measures:
        lines += [f"### {result.label}", ""]
        if result.normality.empty:
            lines += [not_computed_text("the normality checks")]
        else:
            lines += md_table(NORMALITY_HEADER, normality_rows(result))
        lines += ["", outlier_text(result, factors), ""]
    if report.measures:
        lines += [RESIDUALS_NOTE, ""]
    return "\n".join(lines)

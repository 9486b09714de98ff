"""The report as HTML: a whole page (``report.html``) or the body fragment for the dashboard."""

from __future__ import annotations

import base64
import html
import re
from collections.abc import Mapping, Sequence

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
from analysis.report.model import AnalysisReport
from analysis.report.provenance import provenance
from analysis.report.sentences import (
    NO_SCORES,
    contrast_sentence,
    no_simple_effects_text,
    predictions_readings,
    result_sentences,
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

_CSS = """
body { font-family: system-ui, sans-serif; max-width: 60rem; margin: 2rem auto; padding: 0 1rem;
       color: #222; line-height: 1.45; }
table { border-collapse: collapse; margin: 0.75rem 0; font-size: 0.92rem; }
th, td { border-bottom: 1px solid #ccc; padding: 0.25rem 0.6rem; text-align: left; }
th { border-bottom: 2px solid #444; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
.supported { color: #0a6b2d; font-weight: 600; }
.not-supported { color: #a33; font-weight: 600; }
figure { margin: 1rem 0; max-width: 32rem; }
figure.qq { max-width: 22rem; }
figure img, figure svg { width: 100%; height: auto; }
.provenance { color: #444; font-size: 0.92rem; }
code { font-size: 0.85rem; }
"""


def _html_table(
    header: Sequence[str], rows: Sequence[Sequence[str]], *, numeric_from: int = 1
) -> str:
    head = "".join(f"<th>{header_cell(h, 'html')}</th>" for h in header)
    body = []
    for row in rows:
        cells = []
        for index, cell in enumerate(row):
            css = ' class="num"' if index >= numeric_from else ""
            cells.append(f"<td{css}>{html.escape(cell)}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _md_inline_to_html(line: str) -> str:
    text = html.escape(line.removeprefix("- "))
    return re.sub(r"`([^`]+)`", r"<code>\1</code>", text)


def _html_figure(content: str | None, *, alt: str, caption: str, css: str = "") -> str:
    if not content:
        return ""
    if content.lstrip().startswith("<svg"):
        # As a data URI, not inline markup: matplotlib's SVG carries <style> and style="..."
        # that the dashboard's Content-Security-Policy (style-src 'self') would refuse.
        source = "data:image/svg+xml;base64," + base64.b64encode(content.encode()).decode()
    else:
        source = content
    body = f'<img src="{html.escape(source)}" alt="{html.escape(alt)}">'
    klass = f' class="{css}"' if css else ""
    return f"<figure{klass}>{body}<figcaption>{html.escape(caption)}</figcaption></figure>"


def _status_cell(status: str) -> str:
    css = "supported" if status == "supported" else "not-supported"
    return f'<td class="{css}">{html.escape(status)}</td>'


def render_html(
    report: AnalysisReport,
    *,
    figures: Mapping[str, str] | None = None,
    qq_figures: Mapping[str, str] | None = None,
    standalone: bool = True,
) -> str:
    """The report as HTML.

    Parameters
    ----------
    report : AnalysisReport
    figures, qq_figures : mapping, optional
        Measure -> either a relative image path (``"figures/warmth.svg"``) or inline SVG text
        (starting with ``<svg``): the means figure and the residuals' Q-Q plot. None: no figures.
    standalone : bool
        A whole document with its stylesheet (True) or the body fragment only (for the dashboard).
    """
    factors = list(report.display_factors)
    corrected = correction_column(report)
    parts = [f"<h1>Analysis report: {html.escape(report.dataset.protocol_name)}</h1>"]
    parts.append(
        '<ul class="provenance">'
        + "".join(f"<li>{_md_inline_to_html(line)}</li>" for line in provenance(report))
        + "</ul>"
    )
    parts.append("<h2>Results</h2>")
    if not report.measures and not report.not_analysed:
        parts.append(f"<p>{html.escape(NO_SCORES)}</p>")
    for measure, reason in report.not_analysed.items():
        parts.append(f"<h3>{html.escape(report.dataset.measure_label(measure))}</h3>")
        parts.append(f"<p>No ANOVA: {html.escape(reason)}.</p>")
    for result in report.measures:
        parts.append(f"<h3>{html.escape(result.label)}</h3>")
        parts.append(
            "<p>"
            + result_sentences(
                result,
                markup="html",
                alpha=report.alpha,
                correction=report.correction if corrected else None,
            )  # fmt: skip
            + "</p>"
        )
        for text in (
            contrast_sentence(result, markup="html", confidence=report.confidence),
            simple_effects_sentence(
                result,
                markup="html",
                alpha=report.alpha,
                correction=report.correction if corrected else None,
            ),
        ):
            if text:
                parts.append(f"<p>{text}</p>")
        parts.append(
            _html_figure(
                (figures or {}).get(result.measure),
                alt=result.label,
                caption=f"{result.label}: means per condition; bars are "
                + ("within-subject (Cousineau-Morey) " if report.ci == "within" else "")
                + f"{round(report.confidence * 100)}% confidence intervals of the mean "
                f"(N = {result.n}); grey points and lines: each participant's conditions.",
            )
        )
        parts.append(
            _html_table(
                anova_header(result, corrected),
                anova_rows(result, alpha=report.alpha, corrected=corrected),
            )
        )
        if not result.contrasts.empty:
            parts.append(
                _html_table(
                    CONTRAST_HEADER, contrast_rows(result, alpha=report.alpha), numeric_from=2
                )
            )
        if not result.posthoc.empty:
            parts.append(f"<p>{html.escape(POSTHOC_TEXT)}</p>")
            parts.append(
                _html_table(
                    POSTHOC_HEADER, posthoc_rows(result, alpha=report.alpha), numeric_from=2
                )
            )
        if not shows_simple_effects(result, report, corrected):
            if not result.simple_effects.empty:
                parts.append(f"<p>{html.escape(no_simple_effects_text(report, corrected))}</p>")
        else:
            parts.append(
                "<p>Simple effects (paired <i>t</i> tests; Holm within each factor at each "
                "level):</p>"
            )
            parts.append(
                _html_table(SIMPLE_HEADER, simple_rows(result, alpha=report.alpha), numeric_from=3)
            )
        if result.descriptives.empty:
            parts.append(f"<p>{html.escape(not_computed_text('the descriptives'))}</p>")
        else:
            parts.append(
                _html_table(
                    descriptive_header(report.confidence, report.ci),
                    descriptive_rows(result, factors, report.confidence),
                )
            )
    parts.append("<h2>Predictions</h2>")
    parts += [f"<p>{html.escape(line)}</p>" for line in predictions_readings(report)]
    rows = []
    for record in report.predictions.to_dict("records"):
        r = {key: html.escape(str(value)) for key, value in record.items()}
        rows.append(
            "<tr>"
            f"<td>{r['id']}</td><td>{r['text']}</td><td>{r['dv']}</td><td>{r['effect']}</td>"
            f"<td>{r['direction']}</td>{_status_cell(str(record['status']))}"
            f"{_status_cell(str(record['status_corrected']))}<td>{r['evidence']}</td></tr>"
        )
    header = "".join(
        f"<th>{h}</th>"
        for h in (
            "id", "prediction", "measure", "effect", "direction", "uncorrected", "corrected",
            "evidence",
        )
    )  # fmt: skip
    if rows:
        parts.append(
            f"<table><thead><tr>{header}</tr></thead><tbody>{''.join(rows)}</tbody></table>"
        )
    parts.append("<h2>Robustness</h2>")
    if not report.measures:
        parts.append(f"<p>{html.escape(NOTHING_ANALYSED)}</p>")
    for result in report.measures:
        parts.append(f"<h3>{html.escape(result.label)}</h3>")
        if report.robustness:
            parts.append(f"<p>{html.escape(mixed_text(result, alpha=report.alpha))}</p>")
            if not result.mixed.empty:
                parts.append(_html_table(MIXED_HEADER, mixed_rows(result, alpha=report.alpha)))
            if not result.bayes.empty:
                parts.append(
                    "<p>JZS Bayes factors of the paired contrasts (Cauchy prior, "
                    "<i>r</i> = .707):</p>"
                )
                parts.append(_html_table(BAYES_HEADER, bayes_rows(result)))
            order = order_text(result, alpha=report.alpha, markup="html")
            if order:
                parts.append(f"<p>{order}</p>")  # already HTML (escaped where text)
        parts.append(f"<p>{html.escape(floor_text(result))}</p>")
        if not result.floor_ceiling.empty:
            parts.append(_html_table(FLOOR_HEADER, floor_rows(result, factors)))
        parts.append(
            _html_figure(
                (qq_figures or {}).get(result.measure),
                alt=f"{result.label}: Q-Q plot",
                caption=f"{result.label}: normal Q-Q plot of the ANOVA residuals.",
                css="qq",
            )
        )
    parts.append("<h2>Reliability (Cronbach's alpha, McDonald's omega)</h2>")
    if report.reliability.empty:
        parts.append(f"<p>{html.escape(reliability_absent_text(report))}</p>")
    else:
        parts.append(
            _html_table(RELIABILITY_HEADER, reliability_rows(report.reliability), numeric_from=3)
        )
    parts.append("<h2>Assumption checks</h2>")
    if not report.measures:
        parts.append(f"<p>{html.escape(NOTHING_ANALYSED)}</p>")
    for result in report.measures:
        parts.append(f"<h3>{html.escape(result.label)}</h3>")
        if result.normality.empty:
            parts.append(f"<p>{html.escape(not_computed_text('the normality checks'))}</p>")
        else:
            parts.append(_html_table(NORMALITY_HEADER, normality_rows(result)))
        parts.append(f"<p>{html.escape(outlier_text(result, factors))}</p>")
    if report.measures:
        parts.append(f"<p>{html.escape(RESIDUALS_NOTE)}</p>")
    body = "\n".join(part for part in parts if part)
    if not standalone:
        return f'<section class="analysis-report">\n{body}\n</section>'
    title = html.escape(f"Analysis report: {report.dataset.protocol_name}")
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        f"<title>{title}</title>\n<style>{_CSS}</style>\n</head>\n<body>\n{body}\n</body>\n</html>\n"
    )

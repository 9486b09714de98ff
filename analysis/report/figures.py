"""The report's figures: condition means and residuals' Q-Q plots per measure, their file
names, and SVG text for inline use; a figure that fails is left out, said as an omission."""

from __future__ import annotations

import contextlib
import functools
import hashlib
import io
import re
from collections.abc import Iterator
from typing import Any

import pandas as pd

from analysis.fail_soft import attempt, collecting, for_measure
from analysis.report.model import AnalysisReport, MeasureResult


def make_figures(report: AnalysisReport) -> dict[str, Any]:
    """One condition-means figure per measure (matplotlib Figures), with each participant's
    scores drawn under the means; a figure that cannot be drawn is left out with an omission
    (:mod:`analysis.fail_soft`)."""
    from analysis.plots import plot_condition_means

    figures = {}
    points = report.dataset.scale_points
    factors = dict(report.display_factors)
    # A factor with more than two levels: an interaction plot (lines across its levels, on the
    # x axis), where a trend over the levels reads; the paper's 2 x 2 keeps its bars.
    k_level = any(len(levels) > 2 for levels in factors.values())
    if k_level:
        x = max(factors, key=lambda f: len(factors[f]))
        factors = {x: factors[x], **{f: v for f, v in factors.items() if f != x}}
    for result in report.measures:
        table = result.descriptives

        def draw(table: pd.DataFrame = table, result: MeasureResult = result) -> Any:
            on_scale = bool(table["ci_low"].min() >= 1 and table["ci_high"].max() <= points)
            return plot_condition_means(
                table,
                factors=factors,
                title=result.label,
                kind="point" if k_level else "bar",
                # The answer scale when the scores are on it, else let matplotlib choose.
                y_label=f"Mean rating (1-{points})" if on_scale else "Mean",
                y_range=(1, points) if on_scale else None,
                points=result.complete if not result.complete.empty else None,
            )

        with for_measure(result.label):
            figure = attempt("the figure of the condition means", draw, None)
        if figure is not None:
            figures[result.measure] = figure
    return figures


def make_qq_figures(report: AnalysisReport) -> dict[str, Any]:
    """A normal Q-Q plot of each measure's ANOVA residuals (left out, with an omission, where
    it cannot be drawn)."""
    from analysis.plots import plot_qq

    figures = {}
    for result in report.measures:
        if result.residuals.empty:
            continue
        with for_measure(result.label):
            figure = attempt(
                "the Q-Q plot of the residuals",
                functools.partial(
                    plot_qq, result.residuals.to_numpy(), title=f"{result.label}: residuals"
                ),
                None,
            )
        if figure is not None:
            figures[result.measure] = figure
    return figures


@contextlib.contextmanager
def omissions_into(report: AnalysisReport) -> Iterator[None]:
    """Omissions of the block (figures drawn after :func:`build_report`) join the report's."""
    with collecting() as omitted:
        yield
    report.omitted.extend(o for o in omitted if o not in report.omitted)


def figure_stem(measure: str) -> str:
    """File name (without suffix) of a measure's figure: ASCII letters, digits, ``_`` and ``-``;
    a name that needed changing (Japanese, spaces, punctuation) gets a short hash of itself, so
    two measures never share a file ("温かさ" and "好感度" were both "_").

    Examples
    --------
    >>> figure_stem("warmth"), figure_stem("my score (1-7)")
    ('warmth', 'my_score_1-7-574993')
    """
    slug = re.sub(r"[^A-Za-z0-9_-]+", "_", measure).strip("_")
    if slug == measure:
        return measure
    digest = hashlib.sha256(measure.encode()).hexdigest()[:6]
    return f"{slug or 'measure'}-{digest}"


def svg_text(figure: Any) -> str:
    buffer = io.StringIO()
    figure.savefig(buffer, format="svg")
    text = buffer.getvalue()
    return text[text.index("<svg") :]

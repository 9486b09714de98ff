"""The analysis report: paper-style sentences, tables, figures, predictions, checks.

:func:`build_report` computes everything from a :class:`~analysis.dataset.StudyDataset`;
:func:`render_markdown` and :func:`render_html` write it out; :func:`write_report` puts
``report.md``, ``report.html``, ``results.json`` and ``figures/<measure>.png|svg`` in a folder.
:func:`report_html_fragment` gives the HTML body with inline SVG figures, for the dashboard.

One module per job: :mod:`.compute` (the numbers), :mod:`.model` (what they are kept in),
:mod:`.predictions` (the protocol's predictions and their readings), :mod:`.significance`
(which p decides), :mod:`.sentences` and :mod:`.checks_text` (prose), :mod:`.tables` (cells),
:mod:`.provenance`, :mod:`.markdown_page`, :mod:`.html_page`, :mod:`.figures`, :mod:`.files`.
"""

from __future__ import annotations

from analysis.descriptives import CiKind
from analysis.report.compute import build_report
from analysis.report.figures import figure_stem, make_figures, make_qq_figures
from analysis.report.files import report_html_fragment, save_report, write_report
from analysis.report.html_page import render_html
from analysis.report.markdown_page import render_markdown
from analysis.report.model import AnalysisReport, MeasureResult, constant_responders, display_levels
from analysis.report.predictions import PREDICTION_COLUMNS, Prediction
from analysis.report.sentences import (
    contrast_sentence,
    predictions_readings,
    predictions_sentence,
    result_sentences,
    simple_effects_sentence,
)
from analysis.report.significance import p_corrected

__all__ = [
    "PREDICTION_COLUMNS",
    "AnalysisReport",
    "CiKind",
    "MeasureResult",
    "Prediction",
    "build_report",
    "constant_responders",
    "contrast_sentence",
    "display_levels",
    "figure_stem",
    "make_figures",
    "make_qq_figures",
    "p_corrected",
    "predictions_readings",
    "predictions_sentence",
    "render_html",
    "render_markdown",
    "report_html_fragment",
    "result_sentences",
    "save_report",
    "simple_effects_sentence",
    "write_report",
]

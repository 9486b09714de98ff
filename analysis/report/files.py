"""The report's outputs: the files of a report folder and the dashboard's HTML fragment."""

from __future__ import annotations

import functools
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from analysis.dataset import StudyDataset
from analysis.descriptives import CiKind
from analysis.fail_soft import attempt, for_measure
from analysis.report.compute import build_report
from analysis.report.figures import (
    figure_stem,
    make_figures,
    make_qq_figures,
    omissions_into,
    svg_text,
)
from analysis.report.html_page import render_html
from analysis.report.markdown_page import render_markdown
from analysis.report.model import AnalysisReport


def report_html_fragment(
    dataset: StudyDataset,
    *,
    ci: CiKind = "ordinary",
    predictions: Sequence[Any] | None = None,
    robustness: bool = True,
) -> str:
    """The report body with inline SVG figures, ready to embed in a dashboard page. A design the
    paper-style report does not cover (between factors, three or more within factors) gets the
    general report of :mod:`analysis.design_report` instead."""
    if dataset.between or len(dataset.factors) > 2:
        from analysis.design_report import design_html_fragment

        return design_html_fragment(dataset)
    report = build_report(dataset, ci=ci, predictions=predictions, robustness=robustness)
    with omissions_into(report):
        figures = {name: svg_text(figure) for name, figure in make_figures(report).items()}
        qq = {name: svg_text(figure) for name, figure in make_qq_figures(report).items()}
    return render_html(report, figures=figures, qq_figures=qq, standalone=False)


def write_report(
    dataset: StudyDataset,
    *,
    out_dir: str | Path,
    ci: CiKind = "ordinary",
    predictions: Sequence[Any] | None = None,
    alpha: float = 0.05,
) -> dict[str, Path]:
    """Build the report of ``dataset`` and write it into ``out_dir`` (see :func:`save_report`)."""
    report = build_report(dataset, ci=ci, predictions=predictions, alpha=alpha)
    return save_report(report, out_dir=out_dir)


def save_report(report: AnalysisReport, *, out_dir: str | Path) -> dict[str, Path]:
    """Write ``report.md``, ``report.html``, ``results.json`` and the figures into ``out_dir``.

    Returns
    -------
    dict
        Name -> path of every file written (``report.md``, ``report.html``, ``results.json``,
        ``figures/<measure>.png|svg``, ``figures/<measure>_qq.png|svg``).
    """
    from analysis.plots import save_figure

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: dict[str, Path] = {}
    refs: dict[str, dict[str, str]] = {"means": {}, "qq": {}}
    with omissions_into(report):
        for kind, made in (("means", make_figures(report)), ("qq", make_qq_figures(report))):
            for measure, figure in made.items():
                stem = figure_stem(measure) + ("_qq" if kind == "qq" else "")
                label = report.dataset.measure_label(measure)
                with for_measure(label):
                    no_paths: list[Path] = []
                    paths = attempt(
                        f"the figure file {stem}.png/.svg",
                        functools.partial(save_figure, figure, out / "figures" / stem),
                        no_paths,
                    )
                for path in paths:
                    written[f"figures/{path.name}"] = path
                if paths:
                    refs[kind][measure] = f"figures/{stem}.svg"
    (out / "report.md").write_text(render_markdown(report, written=set(written)))
    written["report.md"] = out / "report.md"
    (out / "report.html").write_text(
        render_html(report, figures=refs["means"], qq_figures=refs["qq"])
    )
    written["report.html"] = out / "report.html"
    (out / "results.json").write_text(
        json.dumps(report.to_json_dict(), indent=2, allow_nan=False) + "\n"
    )
    written["results.json"] = out / "results.json"
    return written

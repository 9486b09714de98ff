"""The report of a design the paper-style report does not cover (between factors, k levels)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pandas as pd
import pytest

from analysis.dataset import StudyDataset
from analysis.design_report import cell_descriptives, render_design_markdown, save_design_report
from analysis.design_results import analyse_design
from analysis.design_spec import AnalysisDesign
from study_app.cli._analyze_design import design_json

FIXTURES = Path(__file__).parent / "fixtures"


def _dataset(tmp_path: Path) -> tuple[StudyDataset, AnalysisDesign]:
    sets = pd.read_csv(FIXTURES / "design_reference_sets.csv", dtype=str, keep_default_na=False)
    data = sets[sets["set"] == "w3_b3_1"]
    path = tmp_path / "lab.csv"
    data[["participant", "speed", "step"]].assign(warmth=data["score"]).to_csv(path, index=False)
    design = AnalysisDesign.of(
        {"speed": ["slow", "normal", "fast"]}, {"step": ["short", "medium", "long"]}
    )
    dataset = StudyDataset.from_csv(path, factors=design.within, between=design.between)
    return dataset, design


def test_markdown_lists_every_effect_with_corrections_pairs_and_cell_means(
    tmp_path: Path,
) -> None:
    dataset, design = _dataset(tmp_path)
    results = analyse_design(dataset, design)
    text = render_design_markdown(results, dataset)
    assert "## Warmth" in text
    assert "N = 31 (short: 10, medium: 8, long: 13)." in text
    for effect in ("- speed:", "- step:", "- speed x step:"):
        assert effect in text
    # Multi-df within effects are read with their Greenhouse-Geisser correction.
    assert text.count("(Greenhouse-Geisser, eps = ") == 2
    assert "| speed | slow - normal |" in text and "| step | short - medium |" in text
    descriptives = cell_descriptives(results.measures[0])
    assert len(descriptives) == 9
    assert descriptives["n"].tolist() == [10] * 3 + [8] * 3 + [13] * 3


@pytest.mark.slow
def test_report_files_with_an_interaction_plot(tmp_path: Path) -> None:
    dataset, design = _dataset(tmp_path)
    results = analyse_design(dataset, design)
    payload = design_json(results)
    paths = save_design_report(results, dataset, out_dir=tmp_path / "out", payload=payload)
    names = sorted(p.relative_to(tmp_path / "out").as_posix() for p in paths)
    assert names == [
        "figures/warmth.png", "figures/warmth.svg", "report.html", "report.md", "results.json",
    ]  # fmt: skip
    assert json.loads((tmp_path / "out/results.json").read_text()) == json.loads(
        json.dumps(payload)
    )
    assert "![Warmth](figures/warmth.png)" in (tmp_path / "out/report.md").read_text()
    assert (tmp_path / "out/figures/warmth.png").stat().st_size > 10_000


def test_the_paper_style_report_of_a_k_level_design_has_huynh_feldt_and_post_hoc_pairs() -> None:
    from analysis.report import build_report, render_markdown

    dataset = StudyDataset.from_csv(
        FIXTURES / "three_level.csv",
        factors={"speed": ["slow", "medium", "fast"], "rotation": ["off", "on"]},
        scale_points=None,
    )
    report = build_report(dataset, robustness=False)
    result = report.measures[0]
    general = analyse_design(
        dataset, AnalysisDesign.of({"speed": ["slow", "medium", "fast"], "rotation": ["off", "on"]})
    ).measures[0]
    anova = result.anova.set_index("effect")
    expected = general.anova.set_index("effect")
    # The report's F and GG (pingouin) and the general ANOVA's agree; HF comes from the latter.
    assert anova.loc["speed", "F"] == pytest.approx(expected.loc["speed", "F"], rel=1e-10)
    assert anova.loc["speed", "p_gg"] == pytest.approx(expected.loc["speed", "p_gg"], rel=1e-8)
    assert anova.loc["speed", "eps_hf"] == expected.loc["speed", "eps_hf"]
    assert anova.loc["rotation", "eps_hf"] == 1.0  # one df: nothing to correct
    pd.testing.assert_frame_equal(result.posthoc, general.posthoc)
    text = render_markdown(report, figure_dir=None)
    assert "| HF epsilon | p (HF) |" in text
    assert "| speed | slow - medium |" in text


@pytest.mark.slow
def test_the_paper_style_figure_of_a_k_level_factor_is_an_interaction_plot_along_it() -> None:
    from analysis.report import build_report
    from analysis.report.figures import make_figures

    dataset = StudyDataset.from_csv(
        FIXTURES / "three_level.csv",
        factors={"rotation": ["off", "on"], "speed": ["slow", "medium", "fast"]},
        scale_points=None,
    )
    figure = make_figures(build_report(dataset, robustness=False))["comfort"]
    ax = figure.axes[0]
    assert [t.get_text() for t in ax.get_xticklabels()] == [
        "speed slow", "speed medium", "speed fast",
    ]  # fmt: skip
    # Lines joining the three speeds, one per rotation level (bars would be patches).
    assert not ax.patches
    assert sorted(t.get_text() for t in ax.get_legend().get_texts()) == [
        "rotation off", "rotation on",
    ]  # fmt: skip


def test_html_page_escapes_text_and_keeps_the_apa_markup(tmp_path: Path) -> None:
    from analysis.design_report import render_design_html

    dataset, design = _dataset(tmp_path)
    dataset = dataclasses.replace(dataset, protocol_name="<script>x</script> study")
    page = render_design_html(analyse_design(dataset, design), dataset)
    assert "<script>x" not in page and "&lt;script&gt;x&lt;/script&gt; study" in page
    assert "<i>F</i>(" in page  # the effect sentences' HTML italics
    assert page.count("<table>") == 3  # effects, post-hoc pairs, cell means


def test_the_dashboard_fragment_of_a_between_study_is_the_design_report(tmp_path: Path) -> None:
    from analysis.report import build_report, report_html_fragment

    dataset, _ = _dataset(tmp_path)
    fragment = report_html_fragment(dataset)
    assert fragment.startswith('<div class="design-report">')
    assert "speed x step" in fragment and "<svg" in fragment
    # The paper-style report would leave the between factor out of its ANOVA: refused, said why.
    with pytest.raises(ValueError, match="between factor\\(s\\) step"):
        build_report(dataset, robustness=False)

"""The report of a design the paper-style report does not cover (between factors, k levels)."""

from __future__ import annotations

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
    assert names == ["figures/warmth.png", "figures/warmth.svg", "report.md", "results.json"]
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

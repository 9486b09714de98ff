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

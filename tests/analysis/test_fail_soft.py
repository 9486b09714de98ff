"""No optional quantity can take the analysis down (issue 19, item 1).

Each optional computation is made to fail in turn (an adversarial fault, since real data that
breaks each one is found only by luck); the report, results.json and ``analyze`` must still come
out with the full ANOVA table, the quantity null, a sentence in the report and a warning on stderr.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
from typer.testing import CliRunner

from analysis import anova, effect_sizes, plots, report
from analysis.dataset import StudyDataset
from analysis.fail_soft import OmittedQuantityWarning, attempt, collecting, for_measure
from analysis.report import build_report, compute, render_html, render_markdown, save_report
from study_app.cli.main import app

from .conftest import FIXTURES, assert_every_section_has_content

PAPER_CSV = FIXTURES / "paper_like.csv"


def _boom(*_: Any, **__: Any) -> Any:
    raise RuntimeError("injected fault")


# module, attribute, the words of its sentence in the report
OPTIONAL = [
    (effect_sizes, "ncf_ncp_bound", "CI of eta_p^2 of rotation"),
    (effect_sizes, "nct_ncp_bound", "CI of d_z"),
    (effect_sizes, "omega_p2", "omega_p^2 of slide"),
    (compute, "effect_contrasts", "the effects as mean differences"),
    (compute, "simple_effects", "the simple effects"),
    (compute, "describe_conditions", "the descriptives"),
    (compute, "normality_checks", "the normality checks"),
    (compute, "outliers", "the outlier check"),
    (compute, "floor_ceiling", "the floor and ceiling check"),
    (compute, "residuals", "the ANOVA residuals"),
    (compute, "bayes_factors", "the Bayes factors"),
    (compute, "item_mixed_model", "the item-level mixed model"),
    (compute, "order_effects", "the order check"),
    (compute, "alpha_by_subscale", "the reliability"),
    (plots, "plot_condition_means", "the figure of the condition means"),
    (plots, "plot_qq", "the Q-Q plot"),
]


ROBUSTNESS = {"bayes_factors", "item_mixed_model", "order_effects"}
FIGURES = {"plot_condition_means", "plot_qq"}


def _anova_numbers(built: report.AnalysisReport) -> list[pd.DataFrame]:
    return [m.anova[["effect", "F", "df1", "df2", "p", "eta_p2", "p_holm"]] for m in built.measures]


def test_every_optional_quantity_failing_at_once_leaves_the_anova(
    monkeypatch: pytest.MonkeyPatch, paper_like_with_items: StudyDataset, tmp_path: Path
) -> None:
    expected = _anova_numbers(build_report(paper_like_with_items, robustness=False))
    for module, name, _ in OPTIONAL:
        monkeypatch.setattr(module, name, _boom)
    built = build_report(paper_like_with_items)
    written = save_report(built, out_dir=tmp_path)
    for got, want in zip(_anova_numbers(built), expected, strict=True):
        pd.testing.assert_frame_equal(got, want)
    markdown = (tmp_path / "report.md").read_text()
    page = (tmp_path / "report.html").read_text()
    results = json.loads((tmp_path / "results.json").read_text())
    for _, name, words in OPTIONAL:
        if name in ("nct_ncp_bound", "plot_qq"):  # never reached: the contrasts and the
            continue  # residuals they need failed first
        assert words in markdown and words in page, words
        assert any(words in o["sentence"] for o in results["omitted"]), words
    assert "Not computed" in markdown and "RuntimeError: injected fault" in markdown
    assert not any(key.startswith("figures/") for key in written)  # none drawn, none claimed


@pytest.mark.parametrize(
    ("module", "name", "words"),
    [o for o in OPTIONAL if o[1] not in ROBUSTNESS],
    ids=[o[1] for o in OPTIONAL if o[1] not in ROBUSTNESS],
)
def test_each_failing_quantity_alone_is_null_and_said(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, module: Any, name: str, words: str
) -> None:
    dataset = StudyDataset.from_csv(PAPER_CSV)
    expected = _anova_numbers(build_report(dataset, robustness=False))
    monkeypatch.setattr(module, name, _boom)
    built = build_report(dataset, robustness=False)
    if name in FIGURES:  # drawn when the report is saved
        save_report(built, out_dir=tmp_path)
        # report.md links only the figures that were written: no broken image.
        links = re.findall(r"!\[[^]]*\]\(([^)]+)\)", (tmp_path / "report.md").read_text())
        assert links and all((tmp_path / link).is_file() for link in links), links
    for got, want in zip(_anova_numbers(built), expected, strict=True):
        pd.testing.assert_frame_equal(got, want)
    sentences = [o.sentence() for o in built.omitted]
    assert any(words in s and "RuntimeError: injected fault" in s for s in sentences), sentences
    assert words in render_markdown(built) and words in render_html(built)
    assert_every_section_has_content(render_markdown(built))


def test_a_nan_interval_is_null_in_the_tables(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(effect_sizes, "ncf_ncp_bound", _boom)
    built = build_report(StudyDataset.from_csv(PAPER_CSV), robustness=False)
    table = built.measures[0].anova
    assert table["eta_p2_ci_low"].isna().all() and table["F"].notna().all()
    assert built.to_json_dict()["measures"]["warmth"]["anova"][0]["eta_p2_ci_low"] is None
    for text in (render_markdown(built), render_html(built)):
        assert not re.search(r"\bnan\b", text, flags=re.IGNORECASE)


def test_analyze_cli_warns_on_stderr_and_exits_0(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(effect_sizes, "nct_ncp_bound", _boom)
    monkeypatch.setattr(compute, "bayes_factors", _boom)
    result = CliRunner().invoke(app, ["analyze", "--input", str(PAPER_CSV), "--json"])
    assert result.exit_code == 0, result.output
    assert "study-app: warning: Warmth" in result.stderr and "CI of d_z" in result.stderr
    payload = json.loads(result.stdout)
    assert payload["warmth"]["rotation"]["d_z_ci95"] == [None, None]
    assert math.isfinite(payload["warmth"]["rotation"]["F"])
    # Each omission is said once, not once per computation of the same quantity.
    lines = [line for line in result.stderr.splitlines() if "warning" in line]
    assert len(lines) == len(set(lines))


def test_outside_a_collector_an_omission_is_a_warning() -> None:
    warned = pytest.warns(OmittedQuantityWarning, match="Warmth: the ratio could not be computed")
    with warned, for_measure("Warmth"):
        assert math.isnan(attempt("the ratio", lambda: 1 / 0, math.nan))
    with collecting() as left_out:
        assert attempt("the sum", lambda: 1 + 1, 0) == 2
    assert left_out == []


def test_anova_of_rm_anova_keeps_its_table_when_an_interval_fails(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(effect_sizes, "ncf_ncp_bound", _boom)
    scores = StudyDataset.from_csv(PAPER_CSV).scores_of("warmth")
    with pytest.warns(OmittedQuantityWarning, match="CI of eta_p"):
        table = anova.rm_anova(
            scores, dv="score", within=["rotation", "slide"], subject="participant"
        )
    assert table["F"].notna().all() and table["eta_p2_ci_low"].isna().all()

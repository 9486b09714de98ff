"""The errors a statistician found (issue 15), each pinned by a test that failed before the fix."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis.anova import rm_anova
from analysis.dataset import StudyDataset
from analysis.exports import export_dataset, factor_level_codes, scores_by_condition
from analysis.fast_anova import rm_anova_2x2
from analysis.power import (
    MeasureSpec,
    PowerSettings,
    analytic_n_for_power,
    power_analysis,
)
from analysis.report import build_report, render_markdown, result_sentences

ROOT = Path(__file__).resolve().parents[2]


# ----------------------------------------------------------------------------- power


def test_simulated_n_is_not_the_upper_end_of_a_bracket() -> None:
    # Continuous scores: the true N is the analytic one. The old search returned the upper end
    # of a 2% bracket (+4.7% here); now the N is the calibrated answer, within its own MC SE.
    effects = {"rotation": 0.1, "slide": 0.2, "rotation:slide": 0.3}
    settings = PowerSettings(
        n_participants=20, n_sims=4_000, search_sims=4_000, likert=False, n_max=400
    )
    table = power_analysis(
        [MeasureSpec(name="dv", effects=effects)], settings=settings, seed=7
    ).set_index("effect")
    errors = []
    for effect in effects:
        for target in (0.8, 0.9):
            analytic = table.loc[effect, f"n_for_{target:g}_analytic"]
            simulated = table.loc[effect, f"n_for_{target:g}"]
            se = table.loc[effect, f"n_for_{target:g}_mc_se"]
            assert se > 0
            assert abs(simulated - analytic) <= 3 * se + 1, (effect, target, simulated, analytic)
            errors.append((simulated - analytic) / analytic)
    assert abs(float(np.mean(errors))) < 0.02  # no systematic overshoot


def test_the_search_skips_designs_beyond_max_n_and_simulates_near_the_answer() -> None:
    spec = MeasureSpec(name="dv", effects={"rotation": 0.3, "slide": 0.01})
    settings = PowerSettings(n_participants=20, n_sims=1_000, search_sims=1_000, n_max=100)
    table = power_analysis([spec], settings=settings, seed=3)
    slide = table.set_index("effect").loc["slide"]
    assert analytic_n_for_power(eta_p2=0.01, target=0.8) > 100
    assert slide["n_for_0.8"] is None or math.isnan(slide["n_for_0.8"])
    assert "not simulated" in slide["n_for_0.8_note"]
    simulator = table.attrs["simulators"]["dv"]
    sizes = sorted(n for n, _ in simulator._cache)
    assert max(sizes) <= 100
    # rotation: analytic N 21/27/33 for 80/90/95%; one or two designs per target, all near it.
    assert table.attrs["designs_simulated"] <= 1 + 2 * 3
    assert all(15 <= n <= 40 for n in sizes)


def test_importing_the_power_module_stays_light() -> None:
    code = (
        "import sys, analysis.power; heavy = [m for m in ('pandas', 'matplotlib', 'pingouin', "
        "'statsmodels', 'scipy.stats') if m in sys.modules]; print(','.join(heavy))"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True
    )
    assert result.stdout.strip() == ""


# ----------------------------------------------------------------------------- report


def _with_missing_warmth(paper_like: StudyDataset, participant: str) -> StudyDataset:
    scores = paper_like.scores.copy()
    cell = (
        (scores["participant"] == participant)
        & (scores["measure"] == "warmth")
        & (scores["rotation"] == "on")
        & (scores["slide"] == "off")
    )
    scores.loc[cell, "score"] = np.nan
    return StudyDataset(
        scores=scores, factors=paper_like.factors, protocol_hash="x", protocol_name="t"
    )


def test_participants_analysed_is_given_per_measure(paper_like: StudyDataset) -> None:
    dataset = _with_missing_warmth(paper_like, "P05")
    markdown = render_markdown(build_report(dataset, robustness=False), figure_dir=None)
    # Before: "Participants analysed: 23" although warmth's ANOVA used 22.
    assert "Participants analysed: Warmth 22, Likeability 23 (of 23 with any score" in markdown
    whole = render_markdown(build_report(paper_like, robustness=False), figure_dir=None)
    assert "Participants analysed: 23 (every measure)" in whole


# ----------------------------------------------------------------------------- exports


def test_scores_by_condition_keeps_a_row_without_any_score(paper_like: StudyDataset) -> None:
    scores = paper_like.scores.copy()
    cell = (
        (scores["participant"] == "P07") & (scores["rotation"] == "on") & (scores["slide"] == "on")
    )
    scores.loc[cell, "score"] = np.nan  # both measures missing in this condition
    dataset = StudyDataset(
        scores=scores, factors=paper_like.factors, protocol_hash="x", protocol_name="t"
    )
    table = scores_by_condition(dataset)
    assert len(table) == 23 * 4  # was 91: pivot_table dropped the all-missing row
    row = table[(table["participant"] == "P07") & (table["rotation"] == "on")]
    assert row[row["slide"] == "on"][["warmth", "likeability"]].isna().all(axis=None)
    assert len(dataset.scores) == 2 * len(table)


@pytest.mark.parametrize("levels", [("off", "on"), ("on", "off")])
def test_sav_codes_are_1_on_whatever_the_source_order(
    levels: tuple[str, str], paper_like: StudyDataset, tmp_path: Path
) -> None:
    import pyreadstat

    assert factor_level_codes(list(levels)) == {"on": 1, "off": 2}
    assert factor_level_codes(["slow", "medium", "fast"]) == {"slow": 1, "medium": 2, "fast": 3}
    dataset = StudyDataset(
        scores=paper_like.scores,
        factors={"rotation": levels, "slide": levels},  # database: on, off; CSV: off, on
        protocol_hash="x",
        protocol_name="t",
    )
    written = export_dataset(dataset, tmp_path)
    data, meta = pyreadstat.read_sav(str(written["scores_by_condition.sav"]))
    assert meta.variable_value_labels["rotation"] == {1.0: "on", 2.0: "off"}
    csv = pd.read_csv(written["scores_by_condition.csv"])
    assert (data["rotation"].map({1.0: "on", 2.0: "off"}) == csv["rotation"]).all()


# ----------------------------------------------------------------------------- zero variance


def _constant_difference(noise: float) -> pd.DataFrame:
    rng = np.random.default_rng(0)
    rows = []
    for i in range(8):
        person = rng.normal(4, 1)
        for a in ("off", "on"):
            for b in ("off", "on"):
                # Every participant: on - off = 0.5 for a exactly, b varies.
                value = (
                    person + (0.5 if a == "on" else 0.0) + (rng.normal(0, 0.3) if b == "on" else 0)
                )
                rows.append({"participant": f"p{i}", "a": a, "b": b, "y": value})
    data = pd.DataFrame(rows)
    # a: every participant's a-contrast is exactly 0.5 when b's noise is symmetric in a.
    on_b = data["b"] == "on"
    data.loc[on_b & (data["a"] == "on"), "y"] = (
        data.loc[on_b & (data["a"] == "off"), "y"].to_numpy() + 0.5
    )
    data["y"] += noise * rng.standard_normal(len(data))
    return data


@pytest.mark.parametrize("noise", [0.0, 1e-15])
def test_zero_error_variance_gives_no_test(noise: float) -> None:
    data = _constant_difference(noise)
    table = rm_anova(data, dv="y", within=["a", "b"], subject="participant").set_index("effect")
    # Before: F = inf or 3.4e16, "p < .001", "eta_p^2 > .999", significant.
    assert bool(table.loc["a", "undefined"])
    assert math.isnan(table.loc["a", "F"]) and math.isnan(table.loc["a", "p"])
    assert not bool(table.loc["b", "undefined"]) and math.isfinite(table.loc["b", "F"])
    y = (
        data.pivot_table(index="participant", columns=["a", "b"], values="y")
        .to_numpy()
        .reshape(-1, 2, 2)
    )
    fast = rm_anova_2x2(y)
    assert math.isnan(fast.F[0, 0]) and not fast.significant()[0, 0]


def test_the_report_says_an_undefined_test_has_no_test() -> None:
    data = _constant_difference(1e-15).rename(columns={"a": "rotation", "b": "slide"})
    data = data.assign(condition="c", measure="m", score=data["y"], participant=data["participant"])
    dataset = StudyDataset(
        scores=data[["participant", "rotation", "slide", "condition", "measure", "score"]],
        factors={"rotation": ("off", "on"), "slide": ("off", "on")},
        protocol_hash="x",
    )
    report = build_report(
        dataset,
        predictions=[{"id": "X", "dv": "m", "effect": "rotation", "direction": "on > off"}],
        robustness=False,
    )
    text = result_sentences(report.measures[0])
    # The a-contrast is 0.5 for everyone, so the interaction contrast is 0 for everyone too.
    assert "Rotation and rotation x slide have no test: the error variance is zero" in text
    assert "shows no significant effect of slide" in text and "p < .001" not in text
    assert report.predictions.iloc[0]["status"] == "undefined"
    markdown = render_markdown(report, figure_dir=None)
    assert "| rotation | 1, 7 | undefined | n/a |" in markdown

"""A study with almost no data yet: the report and ``analyze --json`` never fail, they say why.

The dashboard shows the report from the first participant on, and the order / carry-over check
once raised inside the ANOVA with three participants. Each case here is a dataset of the first
few participants of the ordered paper-like fixture (or of the items, or of the 3 x 2 fixture),
with the reason every check that cannot run must give.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from analysis.dataset import StudyDataset
from analysis.report import build_report, render_html, render_markdown
from study_app.cli.main import app

from .conftest import FIXTURES, assert_every_section_has_content, paper_predictions

# Under the paper's protocol, so its predictions are read (or say why they cannot be).
ORDERED = dataclasses.replace(
    StudyDataset.from_csv(FIXTURES / "paper_like_ordered.csv"), predictions=paper_predictions()
)
PARTICIPANTS = sorted(ORDERED.scores["participant"].unique())
# Participant i has Williams order i mod 4 (make_fixtures.py): P01, P05, P09 share one.
SAME_ORDER = PARTICIPANTS[0::4]


def keep(
    dataset: StudyDataset, participants: list[str], *, drop: str | None = None
) -> StudyDataset:
    """The dataset of ``participants`` only; ``drop``: P01's scores of that condition removed."""

    def only(table: pd.DataFrame) -> pd.DataFrame:
        if table.empty:
            return table
        kept = table[table["participant"].isin(participants)]
        if drop is not None:
            kept = kept[~((kept["participant"] == participants[0]) & (kept["condition"] == drop))]
        return kept.reset_index(drop=True)

    return dataclasses.replace(
        dataset,
        scores=only(dataset.scores),
        items=only(dataset.items),
        sessions=only(dataset.sessions),
    )


def with_items(paper_like_with_items: StudyDataset, n: int) -> StudyDataset:
    return keep(paper_like_with_items, PARTICIPANTS[:n])


MISSING = "rotation on, slide off"
CASES = {
    "no participant": (lambda _: keep(ORDERED, []), ["Participants analysed: 0"]),
    "one participant": (
        lambda _: keep(ORDERED, PARTICIPANTS[:1]),
        [
            "Participants analysed: none (1 with any score)",
            "Not analysed (no ANOVA): Warmth: fewer than two participants with every condition (1)",
            "warmth not analysed: fewer than two participants with every condition (1)",
            "No ANOVA: fewer than two participants with every condition (1).",
        ],
    ),
    "two participants": (
        lambda _: keep(ORDERED, PARTICIPANTS[:2]),
        [
            "Participants analysed: 2",
            "fewer than three participants with every session's position (2)",
        ],
    ),
    "three participants, three orders": (
        lambda _: keep(ORDERED, PARTICIPANTS[:3]),
        [
            "Participants analysed: 3",
            "an order group has fewer than two participants (3 orders with 1, 1, 1",
        ],
    ),
    "three participants, one order": (
        lambda _: keep(ORDERED, SAME_ORDER),
        ["Session position (period)", "every participant had the same order"],
    ),
    "three participants, one missing a condition": (
        lambda _: keep(ORDERED, PARTICIPANTS[:3], drop=MISSING),
        [
            "Participants analysed: Warmth 2, Likeability 2 (of 3 with any score",
            "fewer than three participants with every session's position (2)",
        ],
    ),
    "two participants missing... one left": (
        lambda _: keep(ORDERED, PARTICIPANTS[:2], drop=MISSING),
        ["Not analysed (no ANOVA): Warmth: fewer than two participants with every condition (1)"],
    ),
    "items, one participant": (
        lambda items: with_items(items, 1),
        ["fewer than two participants with every condition (1)"],
    ),
    "items, two participants": (
        lambda items: with_items(items, 2),
        ["Linear mixed model of the 48 item answers of 2 participants"],
    ),
    "items, three participants": (
        lambda items: with_items(items, 3),
        ["Linear mixed model of the"],
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_the_report_of_a_tiny_dataset_says_what_it_could_not_do(
    case: str, paper_like_with_items: StudyDataset
) -> None:
    make, expected = CASES[case]
    dataset = make(paper_like_with_items)
    report = build_report(dataset)
    text = render_markdown(report, figure_dir=None)
    html = render_html(report, standalone=False)
    assert "Predictions" in text and "<h2" in html
    for phrase in expected:
        assert phrase in text, f"{phrase!r} not in the report:\n{text}"
    assert_every_section_has_content(text)
    # Every prediction is read or says why not.
    assert set(report.predictions["status"]) <= {"supported", "not supported", "not tested"}
    json.dumps(report.to_json_dict(), allow_nan=False)  # valid JSON: NaN are null


THREE_LEVEL = StudyDataset.from_csv(
    FIXTURES / "three_level.csv",
    factors={"speed": ["slow", "medium", "fast"], "rotation": ["off", "on"]},
)


def test_a_three_level_factor_needs_three_participants_for_sphericity() -> None:
    names = sorted(THREE_LEVEL.scores["participant"].unique())
    two = build_report(keep(THREE_LEVEL, names[:2]), predictions=[])
    assert two.not_analysed == {
        "comfort": "2 participants are too few for the sphericity test of these within factors"
    }
    assert "No ANOVA: 2 participants are too few" in render_markdown(two, figure_dir=None)
    three = build_report(keep(THREE_LEVEL, names[:3]), predictions=[])
    assert not three.not_analysed and three.measures[0].n == 3
    assert three.measures[0].anova["eps_gg"].between(0.5, 1.0).all()


def test_a_singular_contrast_covariance_is_not_taken_for_sphericity() -> None:
    # The period check of three participants has 3 degrees of freedom: the contrasts'
    # covariance is singular, Mauchly's W is 0 by construction and means nothing, so the
    # Greenhouse-Geisser corrected test is used and Mauchly is left out (pingouin's p was 1).
    from analysis.anova import rm_anova

    rows = keep(ORDERED, PARTICIPANTS[:2]).scores_of("warmth")
    sessions = keep(ORDERED, PARTICIPANTS[:2]).sessions
    data = rows.merge(sessions, on=["participant", "condition"])
    table = rm_anova(
        data.assign(position=data["session_position"].astype(str)),
        dv="score", within="position", subject="participant",
    )  # fmt: skip
    row = table.iloc[0]
    assert row["df1"] == 3 and not row["sphericity"]
    assert math.isnan(row["W_mauchly"]) and math.isnan(row["p_mauchly"])
    assert 1 / 3 <= row["eps_gg"] <= 1 and row["p_gg"] >= row["p"]


runner = CliRunner()


@pytest.mark.parametrize("n", [1, 2, 3])
def test_analyze_json_never_fails_on_a_tiny_csv(n: int, tmp_path: Path) -> None:
    table = pd.read_csv(FIXTURES / "paper_like_ordered.csv")
    path = tmp_path / "tiny.csv"
    table[table["participant"].isin(PARTICIPANTS[:n])].to_csv(path, index=False)
    result = runner.invoke(app, ["analyze", "--input", str(path), "--json"])
    assert result.exit_code == 0, result.output
    payload = json.loads(result.stdout)
    assert list(payload) == ["warmth", "likeability"]
    if n == 1:
        assert payload["warmth"] == {
            "not_analysed": "fewer than two participants with every condition (1)",
            "simple_effects": [],
        }
    else:
        assert payload["warmth"]["rotation"]["df2"] == n - 1
    markdown = runner.invoke(app, ["analyze", "--input", str(path)])
    assert markdown.exit_code == 0, markdown.output
    assert "Predictions" in markdown.stdout

"""Every figure the paper prints in Sec. 6.2, against the paper-like fixture's analysis.

The figures are read from the results table of docs/paper.md (§9), not copied here, so the doc,
the fixture and the report cannot drift apart: F to two decimals, p and eta_p^2 to three, as the
paper prints them, and the report's sentence for each effect starts with exactly that text.
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest

from analysis import apa
from analysis.dataset import StudyDataset
from analysis.report import build_report, predictions_sentence, result_sentences

from .conftest import FIXTURES, paper_predictions

PAPER_MD = Path(__file__).resolve().parents[2] / "docs" / "paper.md"
EFFECTS = {"rotation": "rotation", "slide": "slide", "rotation x slide": "rotation:slide"}
# The generalised eta squared the paper's source has commented out (Sec. 6.2), which the
# fixture was fitted to as well: warmth .149, .025, .003; likeability rotation .045.
PAPER_ETA_G2 = {
    ("warmth", "rotation"): 0.149,
    ("warmth", "slide"): 0.025,
    ("warmth", "rotation:slide"): 0.003,
    ("likeability", "rotation"): 0.045,
}


def paper_table() -> dict[tuple[str, str], tuple[str, str, str]]:
    """(measure, effect) -> (F, p, eta_p^2) as printed, from docs/paper.md §9."""
    text = PAPER_MD.read_text(encoding="utf-8")
    section = text.split("## §9 Results", 1)[1].split("\n## ", 1)[0]
    rows = {}
    pattern = r"^\| (warmth|likeability) \| ([a-z x]+) \| ([\d.]+) \| ([<\d. ]+) \| ([<\d. ]+) \|$"
    for match in re.finditer(pattern, section, flags=re.MULTILINE):
        measure, effect, f_value, p, eta = match.groups()
        rows[(measure, EFFECTS[effect])] = (f_value, p.strip(), eta.strip())
    return rows


PAPER = paper_table()


def printed(f_value: str, p: str, eta: str) -> str:
    """The paper's figures in our APA style: "F(1,22) = 4.46, p = .046, eta_p^2 = .168"."""

    def relation(value: str) -> str:
        return value if value.startswith("<") else f"= {value}"

    return f"F(1,22) = {f_value}, p {relation(p)}, eta_p^2 {relation(eta)}"


def test_the_paper_table_is_read_whole() -> None:
    assert len(PAPER) == 6
    assert PAPER[("warmth", "slide")] == ("4.46", ".046", ".168")
    assert PAPER[("likeability", "rotation:slide")] == ("0.01", ".938", "< .001")


@pytest.fixture(scope="module")
def report():  # type: ignore[no-untyped-def]
    dataset = StudyDataset.from_csv(FIXTURES / "paper_like.csv")
    # The paper's predictions come from its protocol, as the database loader attaches them.
    return build_report(dataclasses.replace(dataset, predictions=paper_predictions()))


@pytest.mark.parametrize("key", sorted(PAPER), ids=lambda key: f"{key[0]}-{key[1]}")
def test_each_printed_figure_comes_out_as_printed(report, key: tuple[str, str]) -> None:  # type: ignore[no-untyped-def]
    measure, effect = key
    result = next(m for m in report.measures if m.measure == measure)
    row = result.anova.set_index("effect").loc[effect]
    assert row["df1"] == 1 and row["df2"] == 22 and result.n == 23
    ours = apa.format_f_test(row["F"], row["df1"], row["df2"], row["p"], eta_p2=row["eta_p2"])
    assert ours == printed(*PAPER[key])
    # The report's sentence gives the same figures, followed by the eta_p^2 CI.
    assert f"({printed(*PAPER[key])}, 90% CI [" in result_sentences(result)


@pytest.mark.parametrize("key", sorted(PAPER_ETA_G2), ids=lambda key: f"{key[0]}-{key[1]}")
def test_the_commented_out_generalised_eta_squared_too(report, key: tuple[str, str]) -> None:  # type: ignore[no-untyped-def]
    measure, effect = key
    result = next(m for m in report.measures if m.measure == measure)
    eta_g2 = result.anova.set_index("effect").loc[effect, "eta_g2"]
    assert round(float(eta_g2), 3) == PAPER_ETA_G2[key]


def test_the_predictions_read_as_in_the_paper_and_holm_says_otherwise(report) -> None:  # type: ignore[no-untyped-def]
    table = report.predictions.set_index("id")
    # Uncorrected, each test on its own as the paper reads them: P1-P3 supported, P4 not.
    assert predictions_sentence(report.predictions) == (
        "Predictions P1, P2 and P3 are supported; P4 is not supported."
    )
    # Holm across the two measures: slide's p on warmth doubles to .093 (the exact p behind
    # F = 4.46 with eta_p^2 = .168 is .0463-.0464) and P3 is no longer supported.
    assert report.correction == "holm"
    assert table.loc["P3", "p_corrected"] == pytest.approx(2 * table.loc["P3", "p"])
    assert 0.0926 <= table.loc["P3", "p_corrected"] < 0.0929
    assert dict(table["status_corrected"]) == {
        "P1": "supported",
        "P2": "supported",
        "P3": "not supported",
        "P4": "not supported",
    }

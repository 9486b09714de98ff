"""StudyDataset: the CSV edge refuses bad files with messages naming the problem."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis.anova import IncompleteDataWarning, rm_anova_by_measure
from analysis.dataset import (
    RenamedFactorWarning,
    StudyDataset,
    condition_grid,
    condition_label,
)
from analysis.report import build_report

HEADER = "participant,rotation,slide,warmth,likeability\n"
GOOD_ROWS = [
    "P1,off,off,3,4",
    "P1,off,on,3.5,4",
    "P1,on,off,5,5",
    "P1,on,on,5.5,6",
    "P2,off,off,2,3",
    "P2,off,on,2.5,3.5",
    "P2,on,off,4,4",
    "P2,on,on,4.5,5",
]


def write(tmp_path: Path, rows: list[str], header: str = HEADER) -> Path:
    path = tmp_path / "scores.csv"
    path.write_text(header + "\n".join(rows) + "\n")
    return path


def test_a_good_file_becomes_a_long_table_with_the_file_hash(tmp_path: Path) -> None:
    dataset = StudyDataset.from_csv(write(tmp_path, GOOD_ROWS))
    assert dataset.measures == ["warmth", "likeability"]
    assert dataset.participants == ["P1", "P2"]
    assert len(dataset.scores) == 2 * 4 * 2
    assert dataset.factors == {"rotation": ("off", "on"), "slide": ("off", "on")}
    assert dataset.protocol_hash.startswith("sha256:") and len(dataset.protocol_hash) == 71
    row = dataset.scores.query("participant == 'P1' and measure == 'warmth'").iloc[2]
    assert (row["rotation"], row["slide"], row["score"]) == ("on", "off", 5.0)
    assert row["condition"] == "rotation on, slide off"
    wide = dataset.wide_by_measure()
    assert list(wide.columns) == ["participant", "rotation", "slide", "warmth", "likeability"]
    assert wide["likeability"].sum() == pytest.approx(34.5)


def test_levels_are_case_and_space_insensitive(tmp_path: Path) -> None:
    rows = [r.replace("on,", " ON,", 1) for r in GOOD_ROWS]
    dataset = StudyDataset.from_csv(write(tmp_path, rows))
    assert set(dataset.scores["rotation"]) == {"on", "off"}


@pytest.mark.parametrize(
    ("header", "message"),
    [
        ("participant,rotation,warmth\n", "missing column(s) 'slide'"),
        ("participant,rotation,slide\n", "no dependent-variable column"),
        ("subject,rotation,slide,warmth\n", "missing column(s) 'participant'"),
    ],
)
def test_a_missing_column_is_named(tmp_path: Path, header: str, message: str) -> None:
    columns = header.strip().split(",")
    rows = [",".join(["P1"] + ["on"] * (len(columns) - 1))]
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        StudyDataset.from_csv(write(tmp_path, rows, header=header))


def test_a_non_numeric_score_names_participant_column_and_condition(tmp_path: Path) -> None:
    rows = list(GOOD_ROWS)
    rows[6] = "P2,on,off,four,4"
    with pytest.raises(ValueError) as error:
        StudyDataset.from_csv(write(tmp_path, rows))
    text = str(error.value)
    assert "'four'" in text and "'warmth'" in text and "P2" in text
    assert "rotation on, slide off" in text


def test_strict_refuses_a_participant_missing_a_condition(tmp_path: Path) -> None:
    with pytest.raises(
        ValueError, match=r"participant P2 is missing condition\(s\): rotation on, slide on"
    ):
        StudyDataset.from_csv(write(tmp_path, GOOD_ROWS[:-1]), strict=True)


def test_a_participant_missing_a_condition_is_excluded_with_a_warning(tmp_path: Path) -> None:
    rows = [*GOOD_ROWS[:-1], *(r.replace("P2", "P3") for r in GOOD_ROWS[4:])]
    rows = [r for r in rows if r != "P3,off,on,2.5,3.5"]
    rows += [r.replace("P2", "P4") for r in GOOD_ROWS[4:]]
    with pytest.warns(IncompleteDataWarning) as caught:
        dataset = StudyDataset.from_csv(write(tmp_path, rows))
    message = str(caught[0].message)
    assert "2 participant(s) without a row for every condition" in message
    assert "P2 (rotation on, slide on); P3 (rotation off, slide on)" in message
    # Left out of every measure's ANOVA, as afex's aov_ez does (listwise); P1 and P4 remain.
    with pytest.warns(IncompleteDataWarning):
        table = rm_anova_by_measure(dataset.scores, within=["rotation", "slide"])
    assert set(table["n"]) == {2}
    report = build_report(dataset, robustness=False)
    assert all(r.n == 2 and set(r.dropped) == {"P2", "P3"} for r in report.measures)


def test_a_score_outside_the_scale_is_refused_naming_the_line(tmp_path: Path) -> None:
    for bad, line in (("8.5", 4), ("-1", 4), ("0", 4)):
        rows = list(GOOD_ROWS)
        rows[2] = f"P1,on,off,{bad},5"
        with pytest.raises(
            ValueError,
            match=rf"line {line}: score {bad} in column 'warmth' .*"
            r"participant P1 \(rotation on, slide off\) is outside the 1-7",
        ):
            StudyDataset.from_csv(write(tmp_path, rows), scale_points=7)
    rows = list(GOOD_ROWS)
    rows[2] = "P1,on,off,9,5"
    assert StudyDataset.from_csv(write(tmp_path, rows), scale_points=9).scores["score"].max() == 9


def test_excel_sep_line_bom_and_semicolon_decimal_commas_are_read(tmp_path: Path) -> None:
    semicolon = [r.replace(",", ";").replace(".", ",") for r in GOOD_ROWS]
    path = tmp_path / "excel.csv"
    path.write_bytes(
        b"\xef\xbb\xbfsep=;\r\n"
        + (HEADER.replace(",", ";") + "\r\n".join(semicolon) + "\r\n").encode()
    )
    dataset = StudyDataset.from_csv(path)
    expected = StudyDataset.from_csv(write(tmp_path, GOOD_ROWS))
    pd.testing.assert_frame_equal(dataset.scores, expected.scores)
    path.write_bytes(b"sep=,\n" + (HEADER + "\n".join(GOOD_ROWS) + "\n").encode())
    pd.testing.assert_frame_equal(StudyDataset.from_csv(path).scores, expected.scores)


@pytest.mark.parametrize("row", ["P1,on,off,5,5,5", 'P1,on,off,"5,5",5'])
def test_a_decimal_comma_in_a_comma_separated_file_gets_a_hint(tmp_path: Path, row: str) -> None:
    rows = list(GOOD_ROWS)
    rows[2] = row
    with pytest.raises(ValueError, match=r"line 4.*decimal comma"):
        StudyDataset.from_csv(write(tmp_path, rows))


def test_a_line_with_a_field_too_many_is_refused_not_shifted(tmp_path: Path) -> None:
    rows = list(GOOD_ROWS)
    rows[5] = "P2,off,on,2.5,3.5,extra"
    with pytest.raises(ValueError, match="line 7 has 6 fields but the header has 5"):
        StudyDataset.from_csv(write(tmp_path, rows))
    rows[5] = "P2,off,on,2.5,3.5,"  # a trailing empty field is harmless
    assert len(StudyDataset.from_csv(write(tmp_path, rows)).scores) == 16


def test_a_repeated_column_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="column\\(s\\) 'warmth' appear twice"):
        StudyDataset.from_csv(
            write(tmp_path, GOOD_ROWS, header=HEADER.replace("likeability", "warmth"))
        )


def test_a_duplicated_condition_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="P1 has more than one row for rotation off, slide off"):
        StudyDataset.from_csv(write(tmp_path, [*GOOD_ROWS, "P1,off,off,1,1"]))


def test_an_unknown_level_is_refused(tmp_path: Path) -> None:
    rows = list(GOOD_ROWS)
    rows[0] = "P1,yes,off,3,4"
    with pytest.raises(ValueError, match="column 'rotation' has value 'yes' for participant P1"):
        StudyDataset.from_csv(write(tmp_path, rows))


@pytest.mark.parametrize("token", ["", "NA", "NaN", "."])
def test_an_empty_cell_is_a_missing_score_not_an_error(tmp_path: Path, token: str) -> None:
    rows = list(GOOD_ROWS)
    rows[3] = f"P1,on,on,{token},6"
    dataset = StudyDataset.from_csv(write(tmp_path, rows))
    cell = dataset.scores.query("participant == 'P1' and measure == 'warmth' and rotation == 'on'")
    assert math.isnan(cell["score"].iloc[1])


def test_infinite_scores_are_refused(tmp_path: Path) -> None:
    rows = list(GOOD_ROWS)
    rows[3] = "P1,on,on,inf,6"
    with pytest.raises(ValueError, match="non-numeric score 'inf'"):
        StudyDataset.from_csv(write(tmp_path, rows))


def test_other_factors_can_be_given(tmp_path: Path) -> None:
    path = Path(__file__).parent / "fixtures" / "three_level.csv"
    dataset = StudyDataset.from_csv(
        path, factors={"speed": ["slow", "medium", "fast"], "rotation": ["off", "on"]}
    )
    assert len(dataset.conditions) == 6
    assert dataset.participants[:2] == ["q01", "q02"]


def test_the_dataclass_checks_its_tables() -> None:
    with pytest.raises(ValueError, match="scores table is missing column"):
        StudyDataset(
            scores=pd.DataFrame({"participant": []}), factors={"a": ["x", "y"]}, protocol_hash="h"
        )
    with pytest.raises(ValueError, match="two or more distinct levels"):
        StudyDataset(
            scores=pd.DataFrame(columns=["participant", "a", "condition", "measure", "score"]),
            factors={"a": ["x"]},
            protocol_hash="h",
        )


def test_condition_helpers() -> None:
    grid = condition_grid({"rotation": ["off", "on"], "slide": ["off", "on"]})
    assert [condition_label(c) for c in grid] == [
        "rotation off, slide off",
        "rotation off, slide on",
        "rotation on, slide off",
        "rotation on, slide on",
    ]


@pytest.mark.parametrize("name", ["condition", "measure", "score"])
def test_a_factor_named_like_a_tidy_column_is_read_not_a_traceback(
    tmp_path: Path, name: str
) -> None:
    # A lab's CSV often has one factor called "condition": the long table's own column name.
    rng = np.random.default_rng(7)
    levels = ["A", "B", "C"]
    scores = rng.normal(4, 1, (10, 3)) + np.array([0, 0.8, 1.5]) + rng.normal(0, 1, (10, 1))
    scores = scores.round(6)  # as written to the file
    lines = [f"participant,{name},warmth"] + [
        f"P{i:02d},{level},{scores[i, j]:.6f}" for i in range(10) for j, level in enumerate(levels)
    ]
    path = tmp_path / "one_factor.csv"
    path.write_text("\n".join(lines) + "\n")
    said = f"factor '{name}' is read as '{name.capitalize()}'"
    with pytest.warns(RenamedFactorWarning, match=said):
        dataset = StudyDataset.from_csv(path, factors={name: levels})
    assert dataset.factor_names == [name.capitalize()]
    row = build_report(dataset, robustness=False).measures[0].anova.iloc[0]
    # Oracle: the one-way repeated-measures ANOVA from its sums of squares.
    grand = scores.mean()
    ss_condition = 10 * ((scores.mean(axis=0) - grand) ** 2).sum()
    ss_subject = 3 * ((scores.mean(axis=1) - grand) ** 2).sum()
    ss_error = ((scores - grand) ** 2).sum() - ss_condition - ss_subject
    expected_f = (ss_condition / 2) / (ss_error / 18)
    assert row["effect"] == name.capitalize() and row["F"] == pytest.approx(expected_f, rel=1e-9)

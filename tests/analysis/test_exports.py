"""Exports: CSV and SPSS files read back give the same numbers, labels and codebook."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pyreadstat
import pytest

from analysis.dataset import StudyDataset
from analysis.exports import export_dataset, spss_name, wide_column


@pytest.fixture
def exported(paper_like_with_items: StudyDataset, tmp_path: Path) -> dict[str, Path]:
    return export_dataset(paper_like_with_items, tmp_path / "export")


def test_every_file_is_written(exported: dict[str, Path]) -> None:
    assert set(exported) == {
        "scores_long.csv", "scores_wide.csv", "scores_wide.sav", "scores_by_condition.csv",
        "scores_by_condition.sav", "items.csv", "items_wide.sav", "crossings.csv", "notes.csv",
        "excluded.csv", "codebook.json", "codebook.md",
    }  # fmt: skip
    assert all(path.stat().st_size > 0 for path in exported.values())


def test_wide_csv_and_sav_round_trip(
    paper_like_with_items: StudyDataset, exported: dict[str, Path]
) -> None:
    wide = pd.read_csv(exported["scores_wide.csv"])
    sav, meta = pyreadstat.read_sav(str(exported["scores_wide.sav"]))
    assert len(wide) == len(sav) == 23
    scores = paper_like_with_items.scores
    for levels in paper_like_with_items.conditions:
        for measure in ("warmth", "likeability"):
            column = wide_column(measure, levels)
            expected = scores[
                (scores["measure"] == measure)
                & (scores["rotation"] == levels["rotation"])
                & (scores["slide"] == levels["slide"])
            ].set_index("participant")["score"]
            np.testing.assert_allclose(
                wide.set_index("participant")[column], expected.loc[wide["participant"]]
            )
            np.testing.assert_allclose(
                sav.set_index("participant")[column], expected.loc[sav["participant"]]
            )
    label = meta.column_names_to_labels["warmth_rotation_on_slide_off"]
    assert label == "Warmth (RoSAS): rotation on, slide off"
    # Each condition's session position (here from the item answers), for an order check.
    items = paper_like_with_items.items.drop_duplicates(["participant", "condition"])
    for row in items.itertuples():
        levels = dict(part.split(" ") for part in row.condition.split(", "))
        column = f"session_rotation_{levels['rotation']}_slide_{levels['slide']}"
        assert sav.set_index("participant").loc[row.participant, column] == row.session_position
    assert meta.variable_measure["session_rotation_on_slide_off"] == "ordinal"


def test_the_wide_export_gives_the_same_anova(
    paper_like_with_items: StudyDataset, exported: dict[str, Path]
) -> None:
    from analysis.fast_anova import rm_anova_2x2

    wide = pd.read_csv(exported["scores_wide.csv"])
    cells = [
        wide_column("warmth", {"rotation": r, "slide": s})
        for r in ("off", "on")
        for s in ("off", "on")
    ]
    f_values = rm_anova_2x2(wide[cells].to_numpy().reshape(-1, 2, 2)).F[0]
    assert f_values[0] == pytest.approx(32.76, abs=0.005)


def test_by_condition_sav_has_value_labels(
    paper_like_with_items: StudyDataset, exported: dict[str, Path]
) -> None:
    sav, meta = pyreadstat.read_sav(str(exported["scores_by_condition.sav"]))
    # 1 = on whatever the source lists first (the CSV's levels are off, on; the protocol's on, off)
    assert meta.variable_value_labels["rotation"] == {1.0: "on", 2.0: "off"}
    assert meta.column_names_to_labels["likeability"] == "Likeability (Godspeed)"
    long_back = sav.melt(
        id_vars=["participant", "rotation", "slide"], value_vars=["warmth", "likeability"],
        var_name="measure", value_name="score",
    )  # fmt: skip
    long_back["rotation"] = long_back["rotation"].map({1.0: "on", 2.0: "off"})
    long_back["slide"] = long_back["slide"].map({1.0: "on", 2.0: "off"})
    merged = long_back.merge(
        paper_like_with_items.scores, on=["participant", "rotation", "slide", "measure"]
    )
    assert len(merged) == 23 * 4 * 2
    np.testing.assert_allclose(merged["score_x"], merged["score_y"])


def test_items_sav_and_csv(paper_like_with_items: StudyDataset, exported: dict[str, Path]) -> None:
    items, meta = pyreadstat.read_sav(str(exported["items_wide.sav"]))
    assert len(items) == 23 * 4
    assert "rosas_feeling" in items.columns and "godspeed_nice" in items.columns
    assert meta.column_names_to_labels["rosas_feeling"] == "rosas warmth: item feeling"
    assert meta.variable_value_labels["rosas_feeling"][7.0] == "7 (highest)"
    back = pd.read_csv(exported["items.csv"])
    assert len(back) == len(paper_like_with_items.items)
    assert back["value"].sum() == paper_like_with_items.items["value"].sum()


def test_codebook_names_every_variable_and_the_protocol(
    paper_like_with_items: StudyDataset, exported: dict[str, Path]
) -> None:
    codebook = json.loads(exported["codebook.json"].read_text())
    assert codebook["protocol_hash"] == paper_like_with_items.protocol_hash
    assert codebook["scale_points"] == 7
    assert [c["label"] for c in codebook["conditions"]][0] == "rotation off, slide off"
    wide_names = [v["name"] for v in codebook["files"]["scores_wide.csv"]["variables"]]
    assert wide_names == list(pd.read_csv(exported["scores_wide.csv"]).columns)
    assert len(codebook["items"]) == 11 and codebook["items"][0]["text"].startswith("item ")
    assert codebook["participants"]["excluded"][0] == {
        "participant": "P24",
        "reason": "sensor issue",
    }
    markdown = exported["codebook.md"].read_text()
    assert paper_like_with_items.protocol_hash in markdown
    assert (
        "| `warmth_rotation_off_slide_off` | number | Warmth (RoSAS): rotation off, slide off |"
        in markdown
    )
    assert "`rotation` in the .sav: 1 = on, 2 = off" in markdown


def test_spss_names() -> None:
    assert spss_name("a b-c") == "a_b_c"
    assert spss_name("9lives") == "v_9lives"
    assert len(spss_name("x" * 100)) == 64
    assert (
        wide_column("warmth", {"rotation": "on", "slide": "off"}) == "warmth_rotation_on_slide_off"
    )


def test_scores_only_export_has_no_items_sav(paper_like: StudyDataset, tmp_path: Path) -> None:
    written = export_dataset(paper_like, tmp_path)
    assert "items_wide.sav" not in written
    assert "No item texts" in written["codebook.md"].read_text()


def test_a_between_factor_is_in_both_wide_files(paper_like: StudyDataset, tmp_path: Path) -> None:
    # A between-participants study's wide file without its group column could not be analysed.
    path = tmp_path / "between.csv"
    table = paper_like.wide_by_measure()
    table["group"] = ["young" if int(p[1:]) % 2 else "old" for p in table["participant"]]
    table.to_csv(path, index=False)
    dataset = StudyDataset.from_csv(path, between={"group": ["young", "old"]})
    exported = export_dataset(dataset, tmp_path / "export")
    wide, meta = pyreadstat.read_sav(str(exported["scores_wide.sav"]))
    expected = {p: "young" if int(p[1:]) % 2 else "old" for p in wide["participant"]}
    assert wide.columns[1] == "group"
    assert dict(zip(wide["participant"], wide["group"], strict=True)) == expected
    assert meta.variable_measure["group"] == "nominal"
    coded, coded_meta = pyreadstat.read_sav(str(exported["scores_by_condition.sav"]))
    assert coded_meta.variable_value_labels["group"] == {1.0: "young", 2.0: "old"}
    back = coded["group"].map({1.0: "young", 2.0: "old"})
    assert (back == coded["participant"].map(expected)).all() and len(coded) == 23 * 4
    codebook = json.loads(exported["codebook.json"].read_text())
    by_condition = codebook["files"]["scores_by_condition.csv"]["variables"]
    group = next(v for v in by_condition if v["name"] == "group")
    assert str(group["label"]).startswith("between-participants factor, levels young, old")


def test_a_csvs_demographic_columns_are_kept_when_the_measures_are_named(
    paper_like: StudyDataset, tmp_path: Path
) -> None:
    path = tmp_path / "with_demographics.csv"
    table = paper_like.wide_by_measure()
    table["age"] = [20 + int(p[1:]) for p in table["participant"]]
    table["gender"] = ["female" if int(p[1:]) % 2 else "male" for p in table["participant"]]
    table.to_csv(path, index=False)
    # Taken for a measure by default, "age" is refused with the way out.
    with pytest.raises(ValueError, match="if 'age' is not a measure, name the measures"):
        StudyDataset.from_csv(path, scale_points=7)
    dataset = StudyDataset.from_csv(path, measures=["warmth", "likeability"], scale_points=7)
    assert dataset.measures == ["warmth", "likeability"]
    exported = export_dataset(dataset, tmp_path / "export")
    wide, meta = pyreadstat.read_sav(str(exported["scores_wide.sav"]))
    assert list(wide.columns[:3]) == ["participant", "age", "gender"]
    assert wide.set_index("participant").loc["P07", "age"] == 27
    assert wide.set_index("participant").loc["P07", "gender"] == "female"
    assert meta.variable_measure["age"] == "scale" and meta.variable_measure["gender"] == "nominal"

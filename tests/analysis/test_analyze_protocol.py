"""``study-app analyze --protocol``: the paper's protocol keeps its output; any design's JSON
carries the general ANOVA (checked against the afex references) and its post-hoc pairs."""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from analysis.anova import IncompleteDataWarning
from analysis.dataset import StudyDataset
from analysis.design_results import analyse_design
from analysis.design_spec import AnalysisDesign
from study_app.cli._analyze_design import design_json
from study_app.cli.main import app

ROOT = Path(__file__).resolve().parents[2]
FIXTURES = Path(__file__).parent / "fixtures"
PAPER_CSV = FIXTURES / "paper_like.csv"
REFERENCES = json.loads((FIXTURES / "design_references.json").read_text())
DESIGNS = json.loads((FIXTURES / "design_reference_designs.json").read_text())


def _run(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(app, list(args))
    return result.exit_code, result.stdout, result.stderr


def _close(a: object, b: object, path: str = "") -> None:
    """Same structure and numbers (to 1e-12: the protocol's level order can change the last
    bits of a sum)."""
    if isinstance(a, dict):
        assert isinstance(b, dict), path
        for key in a:
            assert key in b, f"{path}/{key} missing"
            _close(a[key], b[key], f"{path}/{key}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _close(x, y, f"{path}[{i}]")
    elif isinstance(a, float):
        assert b == pytest.approx(a, rel=1e-12, abs=1e-15), path
    else:
        assert a == b, path


@pytest.mark.slow
def test_the_papers_protocol_keeps_every_field_of_the_paper_output_and_adds() -> None:
    code, before, _ = _run("analyze", "--input", str(PAPER_CSV), "--json")
    assert code == 0
    code, after, _ = _run(
        "analyze", "--protocol", str(ROOT / "protocols/senft2020.toml"),
        "--input", str(PAPER_CSV), "--json",
    )  # fmt: skip
    assert code == 0
    old, new = json.loads(before), json.loads(after)
    for measure, entries in old.items():
        # The simple effects come in the protocol's level order (on before off): match by key.
        simple = entries.pop("simple_effects")
        by_key = {(s["effect"], json.dumps(s["at"])): s for s in new[measure]["simple_effects"]}
        for row in simple:
            _close(row, by_key[(row["effect"], json.dumps(row["at"]))], f"{measure} simple")
        _close(entries, new[measure], measure)
        assert new[measure]["posthoc"] == []  # two-level factors: no pairs to add
        assert new[measure]["rotation"]["kind"] == "within"


def _reference_csv(tmp_path: Path, name: str) -> tuple[Path, AnalysisDesign]:
    """A reference set as the CSV a lab would export: factor columns and a measure column."""
    spec = DESIGNS[name]
    sets = pd.read_csv(FIXTURES / "design_reference_sets.csv", dtype=str, keep_default_na=False)
    data = sets[sets["set"] == name]
    columns = ["participant", *spec["order"]]
    table = data[columns].assign(warmth=data["score"])
    path = tmp_path / f"{name}.csv"
    table.to_csv(path, index=False)
    return path, AnalysisDesign.of(spec["within"], spec["between"], order=spec["order"])


@pytest.mark.parametrize("name", ["w3_b3_2", "w3_b2x2_1", "w2x2x2_1", "w3x2_b2_missing_1"])
def test_design_json_of_a_lab_csv_equals_afex(tmp_path: Path, name: str) -> None:
    path, design = _reference_csv(tmp_path, name)
    with warnings.catch_warnings():
        # A participant without every cell is named (and left out); no other warning is due.
        warnings.simplefilter("error")
        warnings.simplefilter("ignore", IncompleteDataWarning)
        dataset = StudyDataset.from_csv(
            path,
            factors=design.within,
            between=design.between,
            scale_points=None,
        )
    payload = design_json(analyse_design(dataset, design))
    warmth = payload["warmth"]
    reference = REFERENCES[name]
    assert warmth["n"] == reference["n"]
    for effect in design.effects():
        ours = warmth[effect.name]
        theirs = next(
            e
            for e in reference["effects"].values()
            if set([e["factors"]] if isinstance(e["factors"], str) else e["factors"])
            == set(effect.factors)
        )
        for key in ("F", "df1", "df2", "p", "eta_p2", "eta_g2"):
            assert ours[key] == pytest.approx(theirs[key], rel=1e-8), (effect.name, key)
        multi_df = math.prod(len(design.within[f]) - 1 for f in effect.within) > 1
        assert ("eps_gg" in ours) == multi_df, effect.name
        if multi_df:
            assert ours["p_gg"] == pytest.approx(theirs["p_gg"], rel=1e-8)
            assert ours["eps_hf"] == pytest.approx(min(1, theirs["eps_hf_raw"]), rel=1e-8)
            assert ours["p_hf"] == pytest.approx(theirs["p_hf"], rel=1e-8)
            assert ours["mauchly_p"] == pytest.approx(theirs["mauchly_p"], rel=1e-8)
    pairs = warmth["posthoc"]
    expected = [
        (factor, contrast, p_holm)
        for factor, table in (reference["pairs"] or {}).items()
        for contrast, p_holm in zip(table["contrast"], table["p_holm"], strict=True)
    ]
    assert [(p["factor"], p["contrast"]) for p in pairs] == [(f, c) for f, c, _ in expected]
    for pair, (_, _, p_holm) in zip(pairs, expected, strict=True):
        assert pair["p_holm"] == pytest.approx(p_holm, rel=1e-8)


def test_a_between_factor_changing_within_a_participant_is_refused_naming_them(
    tmp_path: Path,
) -> None:
    path, design = _reference_csv(tmp_path, "w2_b2_1")
    table = pd.read_csv(path, dtype=str)
    table.loc[(table["participant"] == "p004") & (table["rotation"] == "on"), "group"] = "b"
    table.to_csv(path, index=False)
    with pytest.raises(ValueError, match=r"'group' must be constant .* participant p004 has a, b"):
        StudyDataset.from_csv(path, factors=design.within, between=design.between)


def test_protocol_needs_input(tmp_path: Path) -> None:
    code, _, err = _run("analyze", "--protocol", str(ROOT / "protocols/senft2020.toml"))
    assert code == 2
    assert "--protocol needs --input" in err


def test_three_within_factors_from_factor_options_get_the_general_analysis(tmp_path: Path) -> None:
    """``--factor`` x 3 (no protocol): the paper-style report stops at two factors, the general
    ANOVA does not; its JSON equals afex."""
    path, design = _reference_csv(tmp_path, "w2x2x2_2")
    code, out, err = _run(
        "analyze", "--input", str(path), "--json", "--scale-points", "0",
        "--factor", "rotation=off,on", "--factor", "slide=off,on", "--factor", "pause=off,on",
    )  # fmt: skip
    assert code == 0, err
    warmth = json.loads(out)["warmth"]
    reference = REFERENCES["w2x2x2_2"]["effects"]
    assert warmth["rotation:slide:pause"]["F"] == pytest.approx(
        reference["rotation:slide:pause"]["F"], rel=1e-8
    )
    assert warmth["n"] == REFERENCES["w2x2x2_2"]["n"]


def test_an_unreadable_protocol_exits_2_naming_it(tmp_path: Path) -> None:
    code, _, err = _run(
        "analyze", "--protocol", str(tmp_path / "nope.toml"), "--input", str(PAPER_CSV)
    )
    assert code == 2
    assert "nope.toml" in err
    code, _, err = _run(
        "analyze", "--protocol", str(ROOT / "protocols/senft2020.toml"),
        "--input", str(PAPER_CSV), "--factor", "speed=a,b",
    )  # fmt: skip
    assert code == 2 and "exclude each other" in err

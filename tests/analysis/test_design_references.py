"""The general ANOVA and its post-hoc pairs against afex / emmeans, from committed references.

design_references.json was written by tests/analysis/fixtures/make_design_references.R (afex
1.2-1, emmeans 1.8.4-1, Debian's r-cran-* packages) from the seeded data sets of
make_design_references.py: 22 sets over 3 within; 3 x 2 within; 2 x 2 x 2 within; 2 within x
2 between; 3 within x 3 between unbalanced; 4 within with a strong sphericity violation;
3 within x (2 x 2) between unbalanced; 3 x 2 within x 2 between with a participant missing a
cell. No R runs here.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import pandas as pd
import pytest

from analysis.anova import IncompleteDataWarning
from analysis.design_anova import design_anova
from analysis.design_data import design_data
from analysis.design_spec import AnalysisDesign
from analysis.posthoc import pairwise_comparisons

FIXTURES = Path(__file__).parent / "fixtures"
SETS = pd.read_csv(FIXTURES / "design_reference_sets.csv", dtype=str, keep_default_na=False)
DESIGNS = json.loads((FIXTURES / "design_reference_designs.json").read_text())
REFERENCES = json.loads((FIXTURES / "design_references.json").read_text())
TOLERANCE = {"rel": 1e-8, "abs": 1e-12}


def _design(name: str) -> AnalysisDesign:
    spec = DESIGNS[name]
    return AnalysisDesign.of(spec["within"], spec["between"], order=spec["order"])


def _data(name: str) -> pd.DataFrame:
    data = SETS[SETS["set"] == name].copy()
    data["score"] = data["score"].astype(float)
    return data


def _factors(entry: dict) -> frozenset[str]:
    factors = entry["factors"]
    return frozenset([factors] if isinstance(factors, str) else factors)


def _approx(value: float | None) -> object:
    return pytest.approx(float("nan") if value is None else value, nan_ok=True, **TOLERANCE)


def test_the_references_cover_every_design_the_issue_lists() -> None:
    assert len(REFERENCES) >= 20
    kinds = {name.rsplit("_", 1)[0] for name in REFERENCES}
    assert {"w3", "w3x2", "w2x2x2", "w2_b2", "w3_b3", "w4_nonspherical"} <= kinds
    # The sphericity-violation sets do violate it (else they would test nothing).
    for name in ("w4_nonspherical_0", "w4_nonspherical_1"):
        assert REFERENCES[name]["effects"]["distance"]["mauchly_p"] < 0.01
        assert REFERENCES[name]["effects"]["distance"]["eps_gg"] < 0.7


@pytest.mark.parametrize("name", sorted(REFERENCES))
def test_anova_equals_afex(name: str) -> None:
    reference = REFERENCES[name]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IncompleteDataWarning)
        table = design_anova(_data(name), design=_design(name), dv="score")
    assert int(table["n"].iloc[0]) == reference["n"]
    expected = {_factors(e): e for e in reference["effects"].values()}
    assert len(table) == len(expected)
    for row in table.to_dict(orient="records"):
        entry = expected[frozenset(row["effect"].split(":"))]
        for key in ("ss", "ss_error", "F", "df1", "df2", "p", "eta_p2", "eta_g2"):
            assert row[key] == _approx(entry[key]), (row["effect"], key)
        if "eps_gg" in entry:
            assert row["eps_gg"] == _approx(entry["eps_gg"]), row["effect"]
            assert row["p_gg"] == _approx(entry["p_gg"]), row["effect"]
            assert row["eps_hf"] == _approx(min(1.0, entry["eps_hf_raw"])), row["effect"]
            assert row["p_hf"] == _approx(entry["p_hf"]), row["effect"]
            assert row["mauchly_w"] == _approx(entry["mauchly_w"]), row["effect"]
            assert row["mauchly_p"] == _approx(entry["mauchly_p"]), row["effect"]
        else:  # one-df within part, or a between effect: no sphericity figures
            assert pd.isna(row["eps_gg"]) and pd.isna(row["mauchly_p"]), row["effect"]


@pytest.mark.parametrize("name", sorted(n for n in REFERENCES if REFERENCES[n]["pairs"]))
def test_posthoc_pairs_equal_emmeans_holm(name: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IncompleteDataWarning)
        prepared = design_data(_data(name), design=_design(name), dv="score")
    for factor, expected in REFERENCES[name]["pairs"].items():
        table = pairwise_comparisons(prepared, factor)
        assert table["contrast"].tolist() == expected["contrast"]
        for ours, theirs in (
            ("estimate", "estimate"), ("se", "se"), ("df", "df"), ("t", "t"), ("p", "p"),
            ("p_holm", "p_holm"),
        ):  # fmt: skip
            assert table[ours].tolist() == [_approx(v) for v in expected[theirs]], (factor, ours)

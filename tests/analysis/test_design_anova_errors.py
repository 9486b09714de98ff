"""Bad input to the general ANOVA: a clear error naming the problem, and listwise dropping."""

from __future__ import annotations

import pandas as pd
import pytest

from analysis.anova import IncompleteDataWarning
from analysis.design_anova import design_anova
from analysis.design_spec import AnalysisDesign

DESIGN = AnalysisDesign.of({"speed": ["slow", "normal", "fast"]}, {"step": ["short", "long"]})


def _data() -> pd.DataFrame:
    rows = []
    for p in range(8):
        for i, speed in enumerate(["slow", "normal", "fast"]):
            step = "short" if p < 4 else "long"
            rows.append({"participant": f"p{p}", "speed": speed, "step": step, "y": p % 3 + i * p})
    return pd.DataFrame(rows)


def test_a_between_factor_changing_within_a_participant_is_refused_naming_them() -> None:
    data = _data()
    data.loc[(data["participant"] == "p2") & (data["speed"] == "fast"), "step"] = "long"
    with pytest.raises(
        ValueError, match=r"'step' must be constant .* participant p2 has long, short"
    ):
        design_anova(data, design=DESIGN, dv="y")


def test_a_level_the_protocol_lacks_is_refused() -> None:
    data = _data()
    data.loc[0, "speed"] = "turbo"
    with pytest.raises(ValueError, match=r"'speed' has value 'turbo' for participant p0"):
        design_anova(data, design=DESIGN, dv="y")


def test_an_empty_between_group_is_refused() -> None:
    data = _data()
    data["step"] = "short"
    with pytest.raises(ValueError, match="no complete participant in between group step long"):
        design_anova(data, design=DESIGN, dv="y")


def test_a_participant_missing_a_cell_is_dropped_listwise_and_named() -> None:
    data = _data().drop(index=5)  # p1, fast
    with pytest.warns(IncompleteDataWarning, match=r"p1 \(speed fast\)"):
        table = design_anova(data, design=DESIGN, dv="y")
    assert table["n"].iloc[0] == 7
    assert table.attrs["dropped_participants"] == {"p1": ["speed fast"]}
    assert table.attrs["group_sizes"] == {"short": 3, "long": 4}


def test_effects_are_named_in_protocol_order() -> None:
    design = AnalysisDesign.of(
        {"speed": ["slow", "normal", "fast"]}, {"step": ["short", "long"]}, order=["step", "speed"]
    )
    table = design_anova(_data(), design=design, dv="y")
    assert table["effect"].tolist() == ["step", "speed", "step:speed"]
    assert table["kind"].tolist() == ["between", "within", "mixed"]

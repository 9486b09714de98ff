"""Power by simulation for any design, against the noncentral F (exact under compound symmetry)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats
from typer.testing import CliRunner

from analysis.anova import _orthonormal_contrasts
from analysis.design_power import (
    DesignPowerModel,
    cell_means_from_mapping,
    cell_means_from_table,
    design_power,
)
from analysis.design_spec import AnalysisDesign
from study_app.cli.main import app

SPEED = ["slow", "normal", "fast"]


def _noncentral_power(df1: float, df2: float, lam: float, alpha: float = 0.05) -> float:
    critical = stats.f.ppf(1 - alpha, df1, df2)
    if lam == 0:  # scipy's noncentral F is NaN at zero noncentrality
        return float(stats.f.sf(critical, df1, df2))
    return float(stats.ncf.sf(critical, df1, df2, lam))


def test_within_and_between_power_match_the_noncentral_f() -> None:
    """speed (within, 3) x step (between, 2): with compound symmetry the F tests are exact, their
    noncentrality known in closed form; the simulation must agree within 4 Monte Carlo SEs."""
    design = AnalysisDesign.of({"speed": SPEED}, {"step": ["far", "near"]})
    means = np.array([[4.0, 4.25, 4.5], [4.4, 4.65, 4.9]])
    sd, rho, n_group, sims = 1.0, 0.5, 10, 1500
    model = DesignPowerModel(design, means, sd=sd, correlation=rho)
    table = design_power(model, n_per_group=n_group, n_sims=sims, seed=3).set_index("effect")
    n = 2 * n_group
    # Within: the speed contrasts of the (unweighted) marginal means; error variance of a
    # contrast sd^2 (1 - rho).
    contrasts = _orthonormal_contrasts(3)
    marginal = means.mean(axis=0)
    lam_speed = n * float(np.sum((contrasts @ marginal) ** 2)) / (sd**2 * (1 - rho))
    # Between: participants' means differ by 0.4; their variance sd^2 (rho + (1 - rho) / 3).
    person_var = sd**2 * (rho + (1 - rho) / 3)
    lam_step = n_group * 2 * 0.2**2 / person_var
    for effect, df1, df2, lam in (
        ("speed", 2, 2 * (n - 2), lam_speed),
        ("step", 1, n - 2, lam_step),
        ("speed:step", 2, 2 * (n - 2), 0.0),
    ):
        expected = _noncentral_power(df1, df2, lam)
        se = np.sqrt(expected * (1 - expected) / sims)
        assert table.loc[effect, "power"] == pytest.approx(expected, abs=4 * se), effect
        assert table.loc[effect, "df1"] == df1 and table.loc[effect, "df2"] == df2
    # GG-corrected power is never above the uncorrected (the correction only lowers df).
    assert table.loc["speed", "power_gg"] <= table.loc["speed", "power"]
    assert np.isnan(table.loc["step", "power_gg"])


def test_seeded_reproducible_with_progress_and_unequal_groups() -> None:
    design = AnalysisDesign.of({"speed": SPEED}, {"step": ["far", "near"]})
    model = DesignPowerModel(
        design, np.array([[4.0, 4.5, 5.0], [4.0, 4.5, 5.0]]), sd=1.2, correlation=0.4,
        items=5, scale_points=7,
    )  # fmt: skip
    calls: list[tuple[int, int]] = []
    first = design_power(
        model, n_per_group=[6, 9], n_sims=120, seed=7, progress=lambda d, t: calls.append((d, t))
    )
    again = design_power(model, n_per_group=[6, 9], n_sims=120, seed=7)
    pd.testing.assert_frame_equal(first, again)
    assert calls[-1] == (120, 120) and len(calls) >= 2
    assert first["n"].iloc[0] == 15
    assert first.attrs["n_per_group"] == {"far": 6, "near": 9}


def test_cell_means_by_label_and_table_refuse_a_missing_cell() -> None:
    design = AnalysisDesign.of({"speed": SPEED}, {"step": ["far", "near"]}, order=["step", "speed"])
    labels = {f"step={g},speed={s}": 4.0 + i for i, (g, s) in enumerate(
        (g, s) for g in ["far", "near"] for s in SPEED
    )}  # fmt: skip
    assert cell_means_from_mapping(labels, design).tolist() == [[4, 5, 6], [7, 8, 9]]
    del labels["step=near,speed=fast"]
    with pytest.raises(ValueError, match="no row for step=near, speed=fast"):
        cell_means_from_mapping(labels, design)
    with pytest.raises(ValueError, match="no column"):
        cell_means_from_table(pd.DataFrame({"speed": SPEED, "mean": [1, 2, 3]}), design)


def test_bad_assumptions_are_refused() -> None:
    design = AnalysisDesign.of({"speed": SPEED})
    with pytest.raises(ValueError, match="shape"):
        DesignPowerModel(design, np.zeros((1, 2)), sd=1, correlation=0.5)
    with pytest.raises(ValueError, match="correlation"):
        DesignPowerModel(design, np.zeros((1, 3)), sd=1, correlation=1.0)
    with pytest.raises(ValueError, match="items' noise"):
        DesignPowerModel(design, np.zeros((1, 3)), sd=0.3, correlation=0.5, items=1)
    model = DesignPowerModel(design, np.zeros((1, 3)), sd=1, correlation=0.5)
    with pytest.raises(ValueError, match="too few participants"):
        design_power(model, n_per_group=1, n_sims=10)


def test_power_cli_with_a_protocol(tmp_path: Path) -> None:
    protocol = Path(__file__).resolve().parents[2] / "protocols/senft2020.toml"
    means = tmp_path / "means.csv"
    means.write_text("rotation,slide,mean\non,on,4.8\non,off,4.6\noff,on,4.1\noff,off,4.0\n")
    args = ["power", "--protocol", str(protocol), "--cell-means", str(means), "--n", "23",
            "--sims", "300", "--seed", "5", "--json", "--no-progress"]  # fmt: skip
    first = CliRunner().invoke(app, args)
    assert first.exit_code == 0, first.stderr
    payload = json.loads(first.stdout)
    assert list(payload["effects"]) == ["rotation", "slide", "rotation:slide"]
    assert payload["n"] == 23 and payload["sims"] == 300
    assert payload["effects"]["rotation"]["power"] > 0.8  # a 0.65-point effect at N = 23
    assert payload["effects"]["rotation"]["power_gg"] is None  # two levels: nothing to correct
    again = json.loads(CliRunner().invoke(app, args).stdout)
    assert again["effects"] == payload["effects"]  # seeded

    means.write_text("rotation,slide,mean\non,on,4.8\n")
    refused = CliRunner().invoke(app, args)
    assert refused.exit_code == 2
    assert "no row for rotation=on, slide=off" in refused.stderr
    assert "columns rotation, slide, mean; one row per cell (4 rows)" in refused.stderr

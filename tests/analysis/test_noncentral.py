"""Noncentral t / F bounds for every t, F and df (Hypothesis), against an independent oracle.

The oracle is the integral representation, not scipy's ``nctdtr``/``ncfdtr`` that the code
inverts: ``P(T' <= t | ncp) = E[Phi(t sqrt(V/df) - ncp)]`` and
``P(F' <= f | ncp) = E[P(chi2'(df1, ncp) <= f df1 W / df2)]`` over ``V, W ~ chi2``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate, special, stats
from typer.testing import CliRunner

from analysis.effect_sizes import eta_p2_ci, paired_difference
from analysis.noncentral import ncf_ncp_bound, nct_ncp_bound
from study_app.cli.main import app


def _oracle_nct_cdf(t_value: float, df: float, ncp: float) -> float:
    # Over S = sqrt(V / df) ~ chi(df) / sqrt(df); Phi(t s - ncp) turns from 0 to 1 within a few
    # 1/|t| of s0 = ncp / t, so that stretch is integrated on its own (quad would step over it).
    scale = 1 / math.sqrt(df)
    high = float(stats.chi.isf(1e-16, df)) * scale

    def integrand(s: float) -> float:
        return float(special.ndtr(t_value * s - ncp) * stats.chi.pdf(s, df, scale=scale))

    edges = [0.0, high]
    if abs(t_value) > 1e-3:  # (below, Phi(t s - ncp) is flat in s)
        s0, width = ncp / t_value, 10 / abs(t_value)
        edges += [min(max(x, 0.0), high) for x in (s0 - width, s0, s0 + width)]
    edges = sorted(set(edges))
    return sum(
        float(integrate.quad(integrand, a, b, epsabs=1e-13, limit=400)[0])
        for a, b in zip(edges, edges[1:], strict=False)
    )


def _oracle_ncf_cdf(f_value: float, df1: float, df2: float, ncp: float) -> float:
    low, high = stats.chi2.ppf([1e-14, 1 - 1e-14], df2)

    def integrand(w: float) -> float:
        return float(stats.ncx2.cdf(f_value * df1 * w / df2, df1, ncp) * stats.chi2.pdf(w, df2))

    return float(integrate.quad(integrand, low, high, epsabs=1e-12, limit=400)[0])


def test_the_issue_case_where_scipy_gives_nan() -> None:
    assert math.isnan(special.nctdtr(22, 7.0, -3.0))  # why the old t +/- 10 bracket failed
    low, high = nct_ncp_bound(-3.0, 22, 0.975), nct_ncp_bound(-3.0, 22, 0.025)
    assert _oracle_nct_cdf(-3.0, 22, low) == pytest.approx(0.975, abs=1e-7)
    assert _oracle_nct_cdf(-3.0, 22, high) == pytest.approx(0.025, abs=1e-7)


@settings(max_examples=60, deadline=None)
@given(
    t_value=st.one_of(st.floats(-60, 60), st.floats(-1000, 1000)),
    df=st.one_of(st.integers(1, 300), st.floats(1, 5000)),
    probability=st.sampled_from([0.025, 0.05, 0.5, 0.95, 0.975]),
)
def test_nct_bound_solves_the_oracle_equation(t_value: float, df: int, probability: float) -> None:
    ncp = nct_ncp_bound(t_value, df, probability)
    assert math.isfinite(ncp)
    assert _oracle_nct_cdf(t_value, df, ncp) == pytest.approx(probability, abs=1e-6)


@settings(max_examples=200, deadline=None)
@given(
    t_value=st.floats(-1e9, 1e9, allow_nan=False),
    df=st.floats(1, 5000, allow_nan=False),
)
def test_nct_interval_is_finite_and_ordered_for_any_t(t_value: float, df: float) -> None:
    low, high = nct_ncp_bound(t_value, df, 0.975), nct_ncp_bound(t_value, df, 0.025)
    assert math.isfinite(low) and math.isfinite(high)
    assert low <= t_value * (1 + 1e-9) + 1e-9 and high >= t_value * (1 - 1e-9) - 1e-9
    assert low < high


@pytest.mark.parametrize("t_value", [2e5, 1e6, -1e7])
def test_nct_bound_beyond_scipy_is_the_large_ncp_limit(t_value: float) -> None:
    assert math.isnan(special.nctdtr(22, t_value, t_value))
    low = nct_ncp_bound(t_value, 22, 0.975)
    # T' ~ ncp / sqrt(V / df): at ncp = low, P(T' <= t) = P(V >= 22 (low / t)^2) = .975 (t > 0).
    tail = stats.chi2.sf(22 * (low / t_value) ** 2, 22)
    assert (tail if t_value > 0 else 1 - tail) == pytest.approx(0.975, abs=1e-9)


@pytest.mark.parametrize("df", [1, 22, 4000])
def test_nct_limit_continues_the_exact_search(df: int) -> None:
    for probability in (0.025, 0.975):
        exact = nct_ncp_bound(1000.0, df, probability)
        limit = nct_ncp_bound(1000.0 * (1 + 1e-12), df, probability)
        assert limit == pytest.approx(exact, rel=1e-4)


def test_ncf_bound_beyond_1e6_is_the_large_ncp_limit() -> None:
    for df2 in (1, 22, 2000):
        ncp = ncf_ncp_bound(1e9, 1, df2, 0.05)
        # F' ~ (ncp / df1) / (V / df2): P(F' <= F) = P(V >= df2 ncp / (df1 F)) = .05.
        assert stats.chi2.sf(df2 * ncp / 1e9, df2) == pytest.approx(0.05, abs=1e-12)
        # Continuous with the exact search just below the switch (F = 1e6).
        exact, limit = (
            ncf_ncp_bound(1e6, 1, df2, 0.05),
            ncf_ncp_bound(1e6 * (1 + 1e-12), 1, df2, 0.05),
        )
        assert limit == pytest.approx(exact, rel=2e-4)


@settings(max_examples=40, deadline=None)
@given(
    f_value=st.one_of(st.floats(0.0, 50.0), st.floats(0.0, 1e6)),
    df1=st.integers(1, 3),
    df2=st.integers(1, 200),
    probability=st.sampled_from([0.05, 0.95]),
)
def test_ncf_bound_solves_the_oracle_equation(
    f_value: float, df1: int, df2: int, probability: float
) -> None:
    ncp = ncf_ncp_bound(f_value, df1, df2, probability)
    assert math.isfinite(ncp) and ncp >= 0
    if ncp == 0:  # the central F is already at or below the probability
        assert stats.f.cdf(f_value, df1, df2) <= probability + 1e-12
    else:
        assert _oracle_ncf_cdf(f_value, df1, df2, ncp) == pytest.approx(probability, abs=1e-6)


@settings(max_examples=200, deadline=None)
@given(
    f_value=st.floats(0.0, 1e12, allow_nan=False),
    df1=st.floats(0.5, 10, allow_nan=False),
    df2=st.floats(0.5, 5000, allow_nan=False),
)
def test_eta_interval_is_within_0_1_for_any_f(f_value: float, df1: float, df2: float) -> None:
    low, high = eta_p2_ci(f_value, df1, df2)
    assert 0.0 <= low <= high <= 1.0
    eta = f_value * df1 / (f_value * df1 + df2)
    assert low <= eta + 1e-9


@settings(max_examples=100, deadline=None)
@given(
    shift=st.floats(-50, 50, allow_nan=False),
    spread=st.floats(1e-6, 10, allow_nan=False),
    n=st.integers(2, 200),
    seed=st.integers(0, 2**32 - 1),
)
def test_paired_difference_never_fails(shift: float, spread: float, n: int, seed: int) -> None:
    diff = shift + spread * np.random.default_rng(seed).standard_normal(n)
    result = paired_difference(diff)
    assert all(math.isfinite(result[k]) for k in ("t", "d_z", "d_z_ci_low", "d_z_ci_high"))
    assert result["d_z_ci_low"] <= result["d_z"] <= result["d_z_ci_high"]


def _dataset_with_rotation_t(t_value: float, n: int = 23, seed: int = 7) -> pd.DataFrame:
    """A 2 x 2 CSV table of ``n`` participants whose rotation contrast has exactly ``t_value``."""
    rng = np.random.default_rng(seed)
    z = rng.standard_normal(n)
    z = (z - z.mean()) / z.std(ddof=1)
    sd = 0.5
    rotation_diff = t_value * sd / math.sqrt(n) + sd * z  # mean / (sd / sqrt(n)) = t_value
    rows = []
    for p in range(n):
        base = 4 + rng.normal(0, 0.7)
        noise = rng.normal(0, 0.4, size=(2, 2))
        noise[1] += rotation_diff[p] - (noise[1].mean() - noise[0].mean())
        for i, rotation in enumerate(("off", "on")):
            for j, slide in enumerate(("off", "on")):
                score = base + noise[i, j]
                rows.append(
                    {"participant": f"P{p + 1:02d}", "rotation": rotation, "slide": slide,
                     "warmth": score, "likeability": base + rng.normal(0, 0.5)}
                )  # fmt: skip
    return pd.DataFrame(rows)


@pytest.mark.parametrize("t_value", [-3.0, -4.0, -4.75])
def test_analyze_json_succeeds_where_the_old_bracket_hit_nan(
    tmp_path: Path, t_value: float
) -> None:
    # The t values where the old search (bracket t +/- 10) met nctdtr's NaN at df = 22.
    path = tmp_path / "lab.csv"
    _dataset_with_rotation_t(t_value).to_csv(path, index=False)
    result = CliRunner().invoke(app, ["analyze", "--input", str(path), "--json"])
    assert result.exit_code == 0, result.output
    rotation = json.loads(result.stdout)["warmth"]["rotation"]
    assert rotation["F"] == pytest.approx(t_value**2, rel=1e-9)
    low, high = rotation["d_z_ci95"]
    assert low < rotation["d_z"] < high < 0

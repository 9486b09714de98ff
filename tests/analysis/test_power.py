"""Monte Carlo power against the analytic noncentral F, and what the Likert items change."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from analysis.fast_anova import contrasts_2x2
from analysis.power import (
    PAPER_MEASURES,
    EffectEstimate,
    LikertModel,
    MeasureSpec,
    PowerSettings,
    analytic_n_for_power,
    analytic_power,
    dz_from_eta_p2,
    paper_measures,
    pilot_array,
    power_analysis,
    power_curve,
    resampled_rejections,
    simulate_likert_scores,
    simulated_rejections,
)


def test_analytic_power_known_values() -> None:
    # Paired t-test, dz = 0.5, two-sided alpha .05: N = 34 for 80% (Cohen 1988; G*Power).
    eta = 0.25 / 1.25
    assert dz_from_eta_p2(eta) == pytest.approx(0.5)
    assert analytic_n_for_power(eta_p2=eta, target=0.8) == 34
    assert analytic_power(eta_p2=eta, n_participants=34) == pytest.approx(0.808, abs=0.002)
    # Same as the noncentral t of the one-sample test.
    n = 23
    dz = dz_from_eta_p2(0.168)
    critical = stats.t.isf(0.025, n - 1)
    by_t = stats.nct.sf(critical, n - 1, dz * math.sqrt(n)) + stats.nct.cdf(
        -critical, n - 1, dz * math.sqrt(n)
    )
    assert analytic_power(eta_p2=0.168, n_participants=n) == pytest.approx(by_t, rel=1e-9)
    assert analytic_power(eta_p2=0.0, n_participants=n) == pytest.approx(0.05)
    assert analytic_n_for_power(eta_p2=0.0, target=0.8) is None


@pytest.mark.parametrize("eta", [0.05, 0.168, 0.4])
def test_continuous_simulation_matches_the_noncentral_f(eta: float) -> None:
    sims = 20_000
    power = simulated_rejections(
        n_participants=23,
        n_sims=sims,
        eta_p2=[eta, eta / 2, 0.0],
        model=LikertModel(),
        rng=np.random.default_rng(11),
        likert=False,
    )
    for observed, effect in zip(power, [eta, eta / 2, 0.0], strict=True):
        expected = analytic_power(eta_p2=effect, n_participants=23)
        se = math.sqrt(expected * (1 - expected) / sims)
        assert abs(observed - expected) < 4 * se + 1e-3


def test_likert_items_mid_scale_keep_the_analytic_power() -> None:
    model = LikertModel(n_items=6, grand_mean=4.0, condition_sd=0.6, item_offset_sd=0.0)
    sims = 20_000
    power = simulated_rejections(
        n_participants=30, n_sims=sims, eta_p2=[0.2, 0.1, 0.05], model=model,
        rng=np.random.default_rng(12),
    )  # fmt: skip
    for observed, eta in zip(power, [0.2, 0.1, 0.05], strict=True):
        expected = analytic_power(eta_p2=eta, n_participants=30)
        assert abs(observed - expected) < 4 * math.sqrt(expected * (1 - expected) / sims) + 2e-3


def test_simulated_scores_have_the_moments_asked_for() -> None:
    model = LikertModel(n_items=6, grand_mean=4.0, condition_sd=0.8, within_correlation=0.4)
    scores = simulate_likert_scores(
        n_participants=400, n_sims=20, eta_p2=[0.3, 0.0, 0.0], model=model,
        rng=np.random.default_rng(13),
    )  # fmt: skip
    assert scores.shape == (20, 400, 2, 2)
    values = scores * 6
    assert np.allclose(values, np.rint(values))  # means of integer answers
    assert scores.min() >= 1 and scores.max() <= 7
    assert scores.std(axis=1, ddof=1).mean() == pytest.approx(0.8, rel=0.05)
    flat = scores.reshape(20, 400, 4)
    correlations = [np.corrcoef(flat[s, :, 0], flat[s, :, 3])[0, 1] for s in range(20)]
    assert np.mean(correlations) == pytest.approx(0.4, abs=0.04)
    d = contrasts_2x2(scores)
    dz = d[..., 0].mean(axis=1) / d[..., 0].std(axis=1, ddof=1)
    assert dz.mean() == pytest.approx(dz_from_eta_p2(0.3), rel=0.05)


def test_a_floor_costs_power() -> None:
    effects = [0.2, 0.0, 0.0]
    mid = LikertModel(n_items=5, grand_mean=4.0, condition_sd=1.0)
    floor = LikertModel(n_items=5, grand_mean=1.3, condition_sd=1.0)
    kwargs = {"n_participants": 25, "n_sims": 8_000, "eta_p2": effects}
    power_mid = simulated_rejections(**kwargs, model=mid, rng=np.random.default_rng(1))
    power_floor = simulated_rejections(**kwargs, model=floor, rng=np.random.default_rng(1))
    assert power_floor[0] < power_mid[0] - 0.1


def test_impossible_noise_is_refused() -> None:
    model = LikertModel(n_items=1, condition_sd=0.3, item_noise_sd=2.0)
    with pytest.raises(ValueError, match="items' noise"):
        simulate_likert_scores(
            n_participants=5,
            n_sims=2,
            eta_p2=[0.1, 0, 0],
            model=model,
            rng=np.random.default_rng(0),
        )
    with pytest.raises(ValueError):
        LikertModel(within_correlation=1.0)


def test_power_analysis_reports_power_and_the_n_needed() -> None:
    spec = MeasureSpec(name="dv", effects={"rotation": 0.3, "slide": 0.1})
    settings = PowerSettings(n_participants=20, n_sims=4_000, search_sims=2_000, likert=False)
    table = power_analysis([spec], settings=settings, seed=3).set_index("effect")
    assert list(table.index) == ["rotation", "slide", "rotation:slide"]
    rotation = table.loc["rotation"]
    assert rotation["power"] == pytest.approx(
        rotation["power_analytic"], abs=4 * rotation["mc_se"] + 1e-3
    )
    for target in (0.8, 0.9, 0.95):
        analytic = rotation[f"n_for_{target:g}_analytic"]
        simulated = rotation[f"n_for_{target:g}"]
        assert abs(simulated - analytic) <= max(2, 0.08 * analytic)
    interaction = table.loc["rotation:slide"]
    assert interaction["power"] == pytest.approx(0.05, abs=0.015)
    assert interaction["n_for_0.8_analytic"] is None or np.isnan(interaction["n_for_0.8_analytic"])


def test_the_default_is_the_papers_two_measures() -> None:
    assert [m.name for m in PAPER_MEASURES] == ["warmth", "likeability"]
    # Bias-adjusted by default: partial omega squared from the paper's F(1, 22).
    assert PAPER_MEASURES[0].effects["rotation"] == pytest.approx((32.76 - 1) / (32.76 + 23))
    assert PAPER_MEASURES[0].effects["slide"] == pytest.approx(3.46 / 27.46)
    assert PAPER_MEASURES[0].effects["rotation:slide"] == 0.0  # F < 1
    observed = paper_measures(EffectEstimate.OBSERVED)
    assert observed[0].effects["slide"] == 0.168
    settings = PowerSettings(n_sims=2_000, search_sims=500, n_max=60)
    table = power_analysis(settings=settings, seed=1)
    assert len(table) == 6
    warmth = table[(table["measure"] == "warmth") & (table["effect"] == "rotation")].iloc[0]
    assert warmth["power"] > 0.99 and warmth["n_for_0.8"] <= 10
    tiny = table[(table["measure"] == "likeability") & (table["effect"] == "slide")].iloc[0]
    assert np.isnan(tiny["n_for_0.8"])  # beyond n_max


def test_pilot_resampling(paper_like) -> None:  # type: ignore[no-untyped-def]
    pilot = pilot_array(paper_like.scores, measure="warmth", factors=paper_like.factors)
    assert pilot.shape == (23, 2, 2)
    power = resampled_rejections(
        pilot, n_participants=23, n_sims=3_000, rng=np.random.default_rng(0)
    )
    assert power[0] > 0.99  # F(1,22) = 32.76 in the pilot itself
    assert 0.3 < power[1] < 0.8  # F = 4.46: about half of the resampled studies
    table = power_analysis(
        settings=PowerSettings(n_sims=2_000, search_sims=500, n_max=80),
        pilot={"warmth": pilot},
        seed=2,
    )
    assert table.loc[0, "eta_p2"] == pytest.approx(0.598, abs=0.001)


def test_power_curve_reuses_the_streams() -> None:
    spec = MeasureSpec(name="dv", effects={"rotation": 0.3})
    settings = PowerSettings(n_participants=10, n_sims=1_000, search_sims=500, likert=False)
    table = power_analysis([spec], settings=settings, seed=4)
    curve = power_curve(table, n_values=[5, 10, 20, 40], sims=1_000)
    rotation = curve[curve["effect"] == "rotation"].sort_values("n")
    assert list(rotation["n"]) == [5, 10, 20, 40]
    assert rotation["power_simulated"].is_monotonic_increasing
    at_ten = rotation.set_index("n").loc[10, "power_simulated"]
    assert at_ten == pytest.approx(table.set_index("effect").loc["rotation", "power"])


def test_ten_thousand_studies_of_23_in_well_under_a_second() -> None:
    import time

    from analysis.fast_anova import rm_anova_2x2

    scores = np.random.default_rng(0).normal(size=(10_000, 23, 2, 2))
    started = time.perf_counter()
    rm_anova_2x2(scores)
    assert time.perf_counter() - started < 1.0


def test_the_item_noise_table_is_the_normal_to_one_bin() -> None:
    from analysis.power import _item_noise, _noise_table

    table = _noise_table()
    bins = table.size
    assert bins == 65536 and np.all(np.diff(table) > 0)
    # The share of table entries below any threshold is the normal CDF there, to within one bin
    # (so the probability of each rounded answer is off by at most 2 / 65536).
    thresholds = np.linspace(-4.0, 4.0, 801)
    shares = np.searchsorted(table, thresholds) / bins
    assert np.max(np.abs(shares - stats.norm.cdf(thresholds))) <= 1.0 / bins
    noise = _item_noise((2_000_000,), np.random.default_rng(5))
    assert noise.dtype == np.float32
    assert abs(noise.mean()) < 4 / math.sqrt(noise.size)
    assert noise.std() == pytest.approx(1.0, abs=4 / math.sqrt(2 * noise.size))
    # Answers on a 7-point scale: rounded-normal probabilities, as a chi-square would accept.
    answers = np.clip(np.rint(3.6 + 0.8 * noise), 1, 7)
    edges = (np.arange(1, 7) + 0.5 - 3.6) / 0.8
    expected = np.diff(np.concatenate([[0.0], stats.norm.cdf(edges), [1.0]]))
    observed = np.bincount(answers.astype(int), minlength=8)[1:] / noise.size
    se = np.sqrt(expected * (1 - expected) / noise.size)
    assert np.all(np.abs(observed - expected) < 5 * se + 1e-6)

"""Hypothesis over random lab data sets: the report never fails and equals a second 2 x 2 ANOVA.

Data sets of N 3 to 200 on 5- or 7-point scales, scores the means of 1 to 6 answers (ties
everywhere), effects of either sign and any size, constant responders. The oracle is a plain
numpy repeated-measures ANOVA written here from the textbook formulas (per-participant
contrasts: SS_effect = n mean(c)^2, SS_error = sum (c - mean c)^2), not from analysis.anova.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy import stats

from analysis.anova import NOISE_SHARE
from analysis.dataset import StudyDataset, condition_label
from analysis.report import build_report, render_html, render_markdown

from .conftest import assert_every_section_has_content

CELLS = [("off", "off"), ("off", "on"), ("on", "off"), ("on", "on")]


@st.composite
def lab_data(draw: st.DrawFn) -> np.ndarray:
    """Scores ``(n, 2, 2)`` (rotation, slide), as a lab's questionnaire means come out."""
    n = draw(st.one_of(st.integers(3, 12), st.integers(3, 200)))
    points = draw(st.sampled_from([5, 7]))
    answers = draw(st.integers(1, 6))
    effects = draw(st.lists(st.floats(-6, 6), min_size=3, max_size=3))
    noise = draw(st.sampled_from([0.0, 0.05, 0.5, 1.5]))
    person_sd = draw(st.sampled_from([0.0, 0.5, 1.5]))
    constant_share = draw(st.sampled_from([0.0, 0.2, 1.0]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    a = np.array([-0.5, 0.5])[None, :, None]
    b = np.array([-0.5, 0.5])[None, None, :]
    base = (points + 1) / 2 + rng.normal(0, person_sd, size=(n, 1, 1))
    mean = base + effects[0] * a + effects[1] * b + effects[2] * a * b
    latent = mean[..., None] + rng.normal(0, noise, size=(n, 2, 2, answers))
    scores = np.clip(np.round(latent), 1, points).mean(axis=-1)
    constant = rng.random(n) < constant_share
    scores[constant] = rng.integers(1, points + 1, size=(int(constant.sum()), 1, 1))
    return scores


def _dataset(scores: np.ndarray) -> StudyDataset:
    rows = [
        {
            "participant": f"p{p:03d}", "rotation": r, "slide": s,
            "condition": condition_label({"rotation": r, "slide": s}),
            "measure": "warmth", "score": float(scores[p, i // 2, i % 2]),
        }
        for p in range(len(scores))
        for i, (r, s) in enumerate(CELLS)
    ]  # fmt: skip
    return StudyDataset(
        scores=pd.DataFrame(rows),
        factors={"rotation": ("off", "on"), "slide": ("off", "on")},
        protocol_name="random",
        protocol_hash="x",
    )


def _oracle(scores: np.ndarray) -> dict[str, dict[str, float]]:
    n = len(scores)
    contrasts = {
        "rotation": scores[:, 1].mean(axis=1) - scores[:, 0].mean(axis=1),
        "slide": scores[:, :, 1].mean(axis=1) - scores[:, :, 0].mean(axis=1),
        "rotation:slide": (scores[:, 1, 1] - scores[:, 1, 0] - scores[:, 0, 1] + scores[:, 0, 0])
        / 2,
    }
    subjects = 4 * float(np.sum((scores.mean(axis=(1, 2)) - scores.mean()) ** 2))
    sums = {
        e: (n * float(c.mean()) ** 2, float(np.sum((c - c.mean()) ** 2)))
        for e, c in contrasts.items()
    }
    all_errors = subjects + sum(error for _, error in sums.values())
    noise = NOISE_SHARE * max(float(np.sum(scores**2)), 1.0)
    result = {}
    for effect, (effect_ss, error_ss) in sums.items():
        if error_ss <= noise:
            result[effect] = {"undefined": True}
            continue
        f_value = effect_ss / (error_ss / (n - 1))
        result[effect] = {
            "undefined": False,
            "F": f_value,
            "p": float(stats.f.sf(f_value, 1, n - 1)),
            "eta_p2": effect_ss / (effect_ss + error_ss),
            "eta_g2": effect_ss / (effect_ss + all_errors),
            "d_z": float(contrasts[effect].mean() / contrasts[effect].std(ddof=1)),
        }
    return result


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scores=lab_data())
def test_any_lab_data_set_is_analysed_and_equals_the_oracle(scores: np.ndarray) -> None:
    report = build_report(_dataset(scores), robustness=False)
    assert report.omitted == [], [o.sentence() for o in report.omitted]  # nothing failed
    (result,) = report.measures
    table = result.anova.set_index("effect")
    contrasts = result.contrasts.set_index("effect")
    for effect, expected in _oracle(scores).items():
        row = table.loc[effect]
        assert bool(row["undefined"]) == expected["undefined"], effect
        if expected["undefined"]:  # explained null: no F, and the report says why
            assert math.isnan(row["F"]) and math.isnan(row["p"])
            continue
        assert row["F"] == pytest.approx(expected["F"], rel=1e-7, abs=1e-9)
        assert row["p"] == pytest.approx(expected["p"], rel=1e-6, abs=1e-12)
        assert row["eta_p2"] == pytest.approx(expected["eta_p2"], rel=1e-7, abs=1e-12)
        assert row["eta_g2"] == pytest.approx(expected["eta_g2"], rel=1e-7, abs=1e-12)
        low, high = row["eta_p2_ci_low"], row["eta_p2_ci_high"]
        # The exact interval can lie below the estimate: for a tiny F even the upper bound is 0.
        assert 0 <= low <= high <= 1 and low <= row["eta_p2"] + 1e-9
        assert math.isfinite(row["omega_p2"])
        d = contrasts.loc[effect]
        assert d["d_z"] == pytest.approx(expected["d_z"], rel=1e-7, abs=1e-9)
        assert d["d_z_ci_low"] <= d["d_z"] <= d["d_z_ci_high"]
    text = render_markdown(report) + render_html(report)
    assert_every_section_has_content(render_markdown(report))
    assert "nan" not in text.replace("nanosecond", "").split("provenance")[0].lower()
    if any(e["undefined"] for e in _oracle(scores).values()):
        assert "no test: the error variance is zero" in render_markdown(report)

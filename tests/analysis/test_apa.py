"""APA formatting in the paper's style, and its edge cases."""

from __future__ import annotations

import pytest

from analysis import apa


@pytest.mark.parametrize(
    ("p", "text"),
    [
        (0.0000093, "p < .001"),
        (0.000999, "p < .001"),
        (0.001, "p = .001"),
        (0.0014, "p = .001"),
        (0.0459, "p = .046"),
        (0.3984, "p = .398"),
        (0.04996, "p = .04996"),  # would round up to .050 while significant
        (0.0496, "p = .0496"),
        (0.05, "p = .050"),
        (0.0504, "p = .050"),
        (0.9996, "p > .999"),
        (1.0, "p > .999"),
        (0.0, "p < .001"),
    ],
)
def test_p_values(p: float, text: str) -> None:
    assert apa.format_p(p) == text


def test_p_outside_zero_one_is_refused() -> None:
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        apa.format_p(1.2)
    assert apa.format_p(float("nan")) == "p = n/a"


@pytest.mark.parametrize(
    ("value", "text"),
    [(0.5983, "= .598"), (0.0326, "= .033"), (0.0003, "< .001"), (0.0, "= 0"),
     (0.00099, "< .001"), (0.001, "= .001"), (0.9999, "> .999"), (0.1685, "= .169")],
)  # fmt: skip
def test_effect_sizes_have_no_leading_zero(value: float, text: str) -> None:
    assert apa.format_effect_size(value) == text


def test_the_papers_sentences() -> None:
    assert (
        apa.format_f_test(32.7628, 1, 22, 9.3e-6, eta_p2=0.59827)
        == "F(1,22) = 32.76, p < .001, eta_p^2 = .598"
    )
    assert (
        apa.format_f_test(4.4581, 1, 22, 0.0463, eta_p2=0.16849)
        == "F(1,22) = 4.46, p = .046, eta_p^2 = .168"
    )
    assert (
        apa.format_f_test(0.0062, 1, 22, 0.938, eta_p2=0.00028)
        == "F(1,22) = 0.01, p = .938, eta_p^2 < .001"
    )


def test_corrected_degrees_of_freedom_and_generalised_eta() -> None:
    text = apa.format_f_test(4.389, 1.11355, 14.4761, 0.0508, eta_p2=0.2524, eta_g2=0.0941)
    assert text == "F(1.11,14.48) = 4.39, p = .051, eta_p^2 = .252, eta_G^2 = .094"


def test_markup_variants() -> None:
    html = apa.format_f_test(7.12, 1, 22, 0.014, eta_p2=0.244, markup="html")
    assert html == (
        "<i>F</i>(1,22) = 7.12, <i>p</i> = .014, <i>η</i><sup>2</sup><sub>p</sub> = .244"
    )
    assert "&lt; .001" in apa.format_p(0.0001, markup="html")
    markdown = apa.format_f_test(7.12, 1, 22, 0.0001, eta_p2=0.244, markup="markdown")
    assert markdown.startswith("*F*(1,22) = 7.12, *p* < .001")
    with pytest.raises(ValueError, match="markup"):
        apa.format_p(0.5, markup="latex")  # type: ignore[arg-type]


def test_numbers() -> None:
    assert apa.format_number(-0.001) == "0.00"  # no negative zero
    assert apa.format_number(float("inf")) == "n/a"
    assert apa.format_number(0.4567, decimals=3, leading_zero=False) == ".457"
    assert apa.strip_leading_zero("-0.25") == "-.25"
    assert apa.format_df(22.0) == "22" and apa.format_df(14.476) == "14.48"
    assert apa.format_mean_sd(4.519, 1.1) == "M = 4.52, SD = 1.10"
    assert apa.format_ci(3.951, 5.089) == "95% CI [3.95, 5.09]"


def test_the_papers_slide_numbers_need_f_in_a_narrow_window() -> None:
    # Why the first paper-like fixture printed .169: F = 4.46 (two decimals) and eta_p^2 = .168
    # (three) hold together only for F in [4.455, 4.4582); its F was 4.4631, the refitted 4.4582.
    def printed(f_value: float) -> str:
        return apa.format_f_test(f_value, 1, 22, 0.0462, eta_p2=f_value / (f_value + 22))

    assert printed(4.4560) == "F(1,22) = 4.46, p = .046, eta_p^2 = .168"
    assert printed(4.4581) == "F(1,22) = 4.46, p = .046, eta_p^2 = .168"
    assert printed(4.4583) == "F(1,22) = 4.46, p = .046, eta_p^2 = .169"
    assert printed(4.4631) == "F(1,22) = 4.46, p = .046, eta_p^2 = .169"


@pytest.mark.parametrize(
    ("value", "printed"),
    [(250.0, "> 100"), (3.7, "3.70"), (0.006, "0.01"), (0.004, "< 0.01"), (1 / 500, "< 0.01")],
)
def test_a_bayes_factor_never_prints_as_zero(value: float, printed: str) -> None:
    # BF01 = 1 / BF10: strong evidence for H1 shows as "< 0.01", never "0.00".
    assert apa.format_bayes_factor(value) == printed

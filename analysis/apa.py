"""APA-style numbers and sentences, in the paper's style: ``F(1,22) = 32.76, p < .001``.

Rules (APA 7, as the paper applies them): F and descriptive statistics with two decimals;
p with three decimals and no leading zero, ``p < .001`` below .001; effect sizes (bounded by 1)
with three decimals and no leading zero, ``< .001`` below .001. Degrees of freedom are integers,
or two decimals after a Greenhouse-Geisser correction. A p that rounds to .050 while below .05 is
given with more decimals, so a significant result never reads as ``p = .050``.
"""

from __future__ import annotations

import math
from typing import Literal

Markup = Literal["text", "markdown", "html"]

_SYMBOLS: dict[str, dict[str, str]] = {
    "text": {
        "F": "F", "p": "p", "eta_p2": "eta_p^2", "eta_g2": "eta_G^2", "M": "M", "SD": "SD",
        "omega_p2": "omega_p^2", "d_z": "d_z", "t": "t", "BF10": "BF10", "BF01": "BF01",
        "p_holm": "p_Holm", "p_bonferroni": "p_Bonferroni", "M_diff": "M_diff",
    },
    "markdown": {
        "F": "*F*",
        "p": "*p*",
        "eta_p2": "*η*²<sub>p</sub>",
        "eta_g2": "*η*²<sub>G</sub>",
        "M": "*M*",
        "SD": "*SD*",
        "omega_p2": "*ω*²<sub>p</sub>",
        "d_z": "*d*<sub>z</sub>",
        "t": "*t*",
        "BF10": "BF<sub>10</sub>",
        "BF01": "BF<sub>01</sub>",
        "p_holm": "*p*<sub>Holm</sub>",
        "p_bonferroni": "*p*<sub>Bonferroni</sub>",
        "M_diff": "*M*<sub>diff</sub>",
    },
    "html": {
        "F": "<i>F</i>",
        "p": "<i>p</i>",
        "eta_p2": "<i>η</i><sup>2</sup><sub>p</sub>",
        "eta_g2": "<i>η</i><sup>2</sup><sub>G</sub>",
        "M": "<i>M</i>",
        "SD": "<i>SD</i>",
        "omega_p2": "<i>ω</i><sup>2</sup><sub>p</sub>",
        "d_z": "<i>d</i><sub>z</sub>",
        "t": "<i>t</i>",
        "BF10": "BF<sub>10</sub>",
        "BF01": "BF<sub>01</sub>",
        "p_holm": "<i>p</i><sub>Holm</sub>",
        "p_bonferroni": "<i>p</i><sub>Bonferroni</sub>",
        "M_diff": "<i>M</i><sub>diff</sub>",
    },
}  # fmt: skip


def symbol(name: str, markup: Markup = "text") -> str:
    """The symbol of a statistic in ``markup``: ``symbol("eta_p2", "html")``."""
    return _check_markup(markup)[name]


def _check_markup(markup: str) -> dict[str, str]:
    if markup not in _SYMBOLS:
        raise ValueError(f"markup must be one of {sorted(_SYMBOLS)}, got {markup!r}")
    return _SYMBOLS[markup]


def _less_than(markup: str) -> str:
    return "&lt;" if markup == "html" else "<"


def _greater_than(markup: str) -> str:
    return "&gt;" if markup == "html" else ">"


def strip_leading_zero(text: str) -> str:
    """``"0.046"`` -> ``".046"``, ``"-0.5"`` -> ``"-.5"``; other strings unchanged."""
    if text.startswith("0."):
        return text[1:]
    if text.startswith("-0."):
        return "-" + text[2:]
    return text


def format_number(value: float, *, decimals: int = 2, leading_zero: bool = True) -> str:
    """A number with fixed decimals (``-0.00`` shown as ``0.00``); ``"n/a"`` if not finite.

    Examples
    --------
    >>> format_number(32.7571)
    '32.76'
    >>> format_number(0.5981, decimals=3, leading_zero=False)
    '.598'
    """
    if value is None or not math.isfinite(value):
        return "n/a"
    text = f"{value:.{decimals}f}"
    if float(text) == 0:
        text = text.lstrip("-")
    return text if leading_zero else strip_leading_zero(text)


def format_p_value(p: float, *, markup: Markup = "text", alpha: float = 0.05) -> str:
    """The p part of a result: ``"= .046"``, ``"< .001"`` (no symbol).

    Three decimals, no leading zero; below .001 as ``< .001``; a p that would round up to
    ``alpha`` (e.g. .0496 -> .050) gets as many decimals as it needs to stay below it; a p that
    rounds to 1 is ``> .999``.

    Raises
    ------
    ValueError
        If ``p`` is outside [0, 1].
    """
    _check_markup(markup)
    if p is None or not math.isfinite(p):
        return "= n/a"
    if not 0.0 <= p <= 1.0:
        raise ValueError(f"a p value lies in [0, 1], got {p}")
    if p < 0.001:
        return f"{_less_than(markup)} .001"
    decimals = 3
    while decimals < 6 and p < alpha <= round(p, decimals):
        decimals += 1
    if round(p, decimals) >= 1.0:
        return f"{_greater_than(markup)} .999"
    return "= " + format_number(p, decimals=decimals, leading_zero=False)


def format_p(p: float, *, markup: Markup = "text", alpha: float = 0.05) -> str:
    """A p value with its symbol: ``"p = .046"``, ``"p < .001"``.

    Examples
    --------
    >>> format_p(0.0459)
    'p = .046'
    >>> format_p(0.00002)
    'p < .001'
    """
    symbols = _check_markup(markup)
    return f"{symbols['p']} {format_p_value(p, markup=markup, alpha=alpha)}"


def format_effect_size(value: float, *, markup: Markup = "text") -> str:
    """An eta squared (or any proportion): ``"= .598"``, ``"< .001"`` (no symbol)."""
    _check_markup(markup)
    if value is None or not math.isfinite(value):
        return "= n/a"
    if value == 0:  # exactly none (omega_p^2 truncated at 0, a bound at 0): not "< .001"
        return "= 0"
    if value < 0.001:
        return f"{_less_than(markup)} .001"
    if round(value, 3) >= 1.0:
        return f"{_greater_than(markup)} .999"
    return "= " + format_number(value, decimals=3, leading_zero=False)


def format_df(df: float) -> str:
    """Degrees of freedom: integers as ``"22"``, corrected ones with two decimals."""
    if df is None or not math.isfinite(df):
        return "n/a"
    if abs(df - round(df)) < 1e-9:
        return str(int(round(df)))
    return format_number(df, decimals=2)


def format_f_test(
    f_value: float,
    df1: float,
    df2: float,
    p: float,
    *,
    eta_p2: float | None = None,
    eta_g2: float | None = None,
    markup: Markup = "text",
    alpha: float = 0.05,
    eta_p2_ci: tuple[float, float] | None = None,
    ci_level: float = 0.90,
    p_corrected: tuple[str, float] | None = None,
) -> str:
    """One ANOVA effect in the paper's style.

    Parameters
    ----------
    f_value, df1, df2, p : float
        The F statistic and its test; df may be Greenhouse-Geisser corrected (non-integer).
    eta_p2, eta_g2 : float, optional
        Effect sizes to append (partial, generalised).
    markup : {"text", "markdown", "html"}
        Plain text (``eta_p^2``), Markdown or HTML with italics and Greek letters.
    alpha : float
        Significance level (only used to keep p from rounding up to it).
    eta_p2_ci : tuple of float, optional
        Confidence interval of eta_p^2, appended after it (``90% CI [.002, .398]``).
    ci_level : float
        Its level.
    p_corrected : tuple of (str, float), optional
        A corrected p after the uncorrected one: ``("p_holm", 0.093)`` -> ``p_Holm = .093``.

    An undefined test (F NaN: no error variance) reads ``F(1,22) undefined (no error
    variance)``.

    Examples
    --------
    >>> format_f_test(4.4582, 1, 22, 0.0463, eta_p2=0.16849, eta_p2_ci=(0.0017, 0.398),
    ...               p_corrected=("p_holm", 0.0927))
    'F(1,22) = 4.46, p = .046, p_Holm = .093, eta_p^2 = .168, 90% CI [.002, .398]'
    >>> format_f_test(32.757, 1, 22, 0.00001, eta_p2=0.5983)
    'F(1,22) = 32.76, p < .001, eta_p^2 = .598'
    >>> format_f_test(0.0061, 1, 22, 0.938, eta_p2=0.0003)
    'F(1,22) = 0.01, p = .938, eta_p^2 < .001'
    """
    symbols = _check_markup(markup)
    head = f"{symbols['F']}({format_df(df1)},{format_df(df2)})"
    if f_value is None or not math.isfinite(f_value):
        parts = [f"{head} undefined (no error variance)"]
        if eta_g2 is not None:
            parts.append(f"{symbols['eta_g2']} {format_effect_size(eta_g2, markup=markup)}")
        return ", ".join(parts)
    parts = [
        f"{head} = {format_number(f_value, decimals=2)}",
        f"{symbols['p']} {format_p_value(p, markup=markup, alpha=alpha)}",
    ]
    if p_corrected is not None:
        name, value = p_corrected
        parts.append(f"{symbols[name]} {format_p_value(value, markup=markup, alpha=alpha)}")
    if eta_p2 is not None:
        text = f"{symbols['eta_p2']} {format_effect_size(eta_p2, markup=markup)}"
        if eta_p2_ci is not None:
            text += f", {format_interval(*eta_p2_ci, confidence=ci_level, proportion=True)}"
        parts.append(text)
    if eta_g2 is not None:
        parts.append(f"{symbols['eta_g2']} {format_effect_size(eta_g2, markup=markup)}")
    return ", ".join(parts)


def format_mean_sd(mean: float, sd: float, *, markup: Markup = "text") -> str:
    """``"M = 4.52, SD = 1.10"``."""
    symbols = _check_markup(markup)
    return f"{symbols['M']} = {format_number(mean)}, {symbols['SD']} = {format_number(sd)}"


def format_ci(low: float, high: float, *, confidence: float = 0.95) -> str:
    """``"95% CI [3.95, 5.09]"``."""
    return f"{round(confidence * 100):d}% CI [{format_number(low)}, {format_number(high)}]"


def format_interval(
    low: float, high: float, *, confidence: float = 0.95, proportion: bool = False
) -> str:
    """``"90% CI [.002, .398]"`` for a proportion (three decimals, no leading zero), else as
    :func:`format_ci`."""
    if not proportion:
        return format_ci(low, high, confidence=confidence)

    def bound(value: float) -> str:  # a bound exactly at 0 (the edge) prints as 0
        return "0" if value == 0 else format_number(value, decimals=3, leading_zero=False)

    return f"{round(confidence * 100):d}% CI [{bound(low)}, {bound(high)}]"


def format_t_test(
    t_value: float,
    df: float,
    p: float,
    *,
    markup: Markup = "text",
    alpha: float = 0.05,
) -> str:
    """``"t(22) = 2.11, p = .046"``; ``"t(22) undefined (no variance)"`` when t is NaN."""
    symbols = _check_markup(markup)
    if t_value is None or not math.isfinite(t_value):
        return f"{symbols['t']}({format_df(df)}) undefined (no variance)"
    return (
        f"{symbols['t']}({format_df(df)}) = {format_number(t_value)}, "
        f"{symbols['p']} {format_p_value(p, markup=markup, alpha=alpha)}"
    )


def format_bayes_factor(value: float) -> str:
    """A Bayes factor: two decimals from 0.01 to 100, ``"> 100"`` above (as JASP) and
    ``"< 0.01"`` below (a BF01 of 1/500 is not "0.00", which would read as no evidence at all),
    ``"n/a"``."""
    if value is None or not math.isfinite(value):
        return "n/a"
    if value > 100:
        return "> 100"
    if value < 0.005:  # would round to 0.00
        return "< 0.01"
    return format_number(value)

"""Effect sizes with confidence intervals, as R's ``effectsize`` computes them.

eta_p^2 CI
    Two-sided interval of partial eta squared from the noncentral F (Steiger 2004): the bounds of
    the noncentrality ``lambda`` with ``P(F' <= F_obs | lambda) = 1 - (1 - level) / 2`` and
    ``(1 - level) / 2``, mapped to ``lambda / (lambda + df2)``; a bound below zero is zero. The
    same as ``effectsize::F_to_eta2(F, df1, df2, ci = level, alternative = "two.sided")``
    (which finds the roots with ``optim``; ours are exact, so the two agree to about 1e-6).
    A 90% interval goes with a test at alpha = .05 (a 95% interval of a quantity bounded by 0
    would too often start at 0 for a significant F).
omega_p^2
    ``max(0, (F - 1) df1 / (F df1 + df2 + 1))``, ``effectsize::F_to_omega2``: the less biased
    estimate of the population proportion of variance that eta_p^2 overstates.
d_z and its CI
    A paired contrast's mean divided by its SD (``effectsize::cohens_d(x, y, paired = TRUE)``),
    with the interval from the noncentral t (bounds of the noncentrality divided by sqrt(n)).

Both intervals invert the noncentral distributions with :mod:`analysis.noncentral`, whose root
searches hold for every t, F and df (scipy's functions give NaN in the far tails).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

from analysis.fail_soft import attempt
from analysis.noncentral import ncf_ncp_bound, nct_ncp_bound


def eta_p2_ci(
    f_value: float, df1: float, df2: float, *, level: float = 0.90
) -> tuple[float, float]:
    """Two-sided ``level`` confidence interval of partial eta squared from F(df1, df2).

    Examples
    --------
    >>> low, high = eta_p2_ci(4.4582, 1, 22)
    >>> round(low, 4), round(high, 4)
    (0.0017, 0.398)
    """
    if not 0 < level < 1:
        raise ValueError(f"level must be between 0 and 1, got {level}")
    if not all(math.isfinite(v) for v in (f_value, df1, df2)) or df1 <= 0 or df2 <= 0:
        return (math.nan, math.nan)
    f_value = max(0.0, float(f_value))
    tail = (1 - level) / 2
    low_ncp = ncf_ncp_bound(f_value, df1, df2, 1 - tail)
    high_ncp = ncf_ncp_bound(f_value, df1, df2, tail)
    return (
        low_ncp / (low_ncp + df2),
        high_ncp / (high_ncp + df2) if math.isfinite(high_ncp) else 1.0,
    )


def omega_p2(f_value: float, df1: float, df2: float) -> float:
    """Partial omega squared of an effect from its F test (0 when F < 1).

    Examples
    --------
    >>> round(omega_p2(4.4582, 1, 22), 4)
    0.1259
    """
    if not all(math.isfinite(v) for v in (f_value, df1, df2)):
        return math.nan
    return max(0.0, (f_value - 1) * df1 / (f_value * df1 + df2 + 1))


def paired_difference(diff: np.ndarray, *, level: float = 0.95) -> dict[str, float]:
    """Mean of paired differences with its t CI, the t test, and d_z with its CI.

    Parameters
    ----------
    diff : numpy.ndarray
        One difference (or contrast) per participant; NaN are dropped.
    level : float
        Confidence level of both intervals.

    Returns
    -------
    dict
        ``n``, ``mean_diff``, ``sd``, ``ci_low``, ``ci_high`` (of the mean difference), ``t``,
        ``df``, ``p`` (two-sided), ``d_z``, ``d_z_ci_low``, ``d_z_ci_high``; the test and d_z are
        NaN when the differences have no variance (the test is undefined then).

    Examples
    --------
    >>> result = paired_difference(np.array([1.0, 0.0, 2.0, 1.0, 3.0, 2.0, 2.0]))
    >>> round(result["mean_diff"], 3), round(result["t"], 3)
    (1.571, 4.26)
    """
    values = np.asarray(diff, dtype=float)
    values = values[np.isfinite(values)]
    n = int(values.size)
    nan = math.nan
    result = {
        "n": n, "mean_diff": nan, "sd": nan, "ci_low": nan, "ci_high": nan, "t": nan,
        "df": nan, "p": nan, "d_z": nan, "d_z_ci_low": nan, "d_z_ci_high": nan,
    }  # fmt: skip
    if n == 0:
        return result
    mean = float(values.mean())
    result["mean_diff"] = mean
    if n < 2:
        return result
    sd = float(values.std(ddof=1))
    df = n - 1
    result.update(sd=sd, df=float(df))
    if not undefined_variance(values):
        se = sd / math.sqrt(n)
        half = float(stats.t.ppf(0.5 + level / 2, df)) * se
        t_value = mean / se
        tail = (1 - level) / 2
        d_z_low, d_z_high = attempt(
            f"the {round(level * 100)}% CI of d_z (t = {t_value:.4g}, df = {df})",
            lambda: (
                nct_ncp_bound(t_value, df, 1 - tail) / math.sqrt(n),
                nct_ncp_bound(t_value, df, tail) / math.sqrt(n),
            ),
            (nan, nan),
        )
        result.update(
            ci_low=mean - half,
            ci_high=mean + half,
            t=t_value,
            p=float(2 * stats.t.sf(abs(t_value), df)),
            d_z=mean / sd,
            d_z_ci_low=d_z_low,
            d_z_ci_high=d_z_high,
        )
    else:
        result.update(ci_low=mean, ci_high=mean)
    return result


# Relative size below which a variance is floating-point noise: scores are means of a handful of
# answers (at most 1/100 precision), so real spread is never 1e-10 of the scores' magnitude.
RELATIVE_NOISE = 1e-10


def undefined_variance(values: np.ndarray) -> bool:
    """True if ``values`` do not vary beyond floating-point noise (a t or F is undefined)."""
    values = np.asarray(values, dtype=float)
    if values.size < 2:
        return True
    spread = float(np.max(values) - np.min(values))
    scale = max(float(np.max(np.abs(values))), 1.0)
    return spread <= RELATIVE_NOISE * scale

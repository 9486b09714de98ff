"""Noncentrality bounds of the noncentral t and F, safe for every t, F and df.

A confidence interval of d_z (noncentral t) or of partial eta squared (noncentral F) inverts the
distribution function in its noncentrality: the bound is the ``ncp`` with
``P(T' <= t_obs | ncp) = probability``. scipy's ``nctdtr`` and ``ncfdtr`` return NaN far in the
tails (``nctdtr(22, 7.0, -3.0)``: the true value is below 1e-12), and a NaN handed to a root
finder stops it ("the function value is NaN; solver cannot continue"). These searches never do:

- The distribution function falls monotonically in ``ncp``. For 0 <= t <= 1000 (the t search
  works on |t|, by symmetry) a NaN from scipy only ever comes where the true value is within
  1e-10 of 0 or 1 (checked on grids of df 1..5000 and ncp from -t - 5 to 40 t + 100, and for
  the F of df1 1..3, df2 1..2000, ncp up to 1e9); which of the two it is follows from the side
  of the distribution's centre the ``ncp`` is on, so NaN is read as that limit (0 above the
  centre, 1 below it).
- The bracket starts at the centre (``ncp = t``, ``ncp = F df1``) and widens outwards until the
  function crosses ``probability``; the root is then inside a bracket with finite ends.
- Beyond |t| = 1000 and F = 1e6 (scipy gives NaN well inside the distribution from about
  |t| = 3000 and F = 1e10 on, and its t takes seconds a call near t = 1e8), the bound is the
  large-noncentrality limit: ``T' ~ ncp / sqrt(V / df)`` and ``F' ~ (ncp / df1) / (V / df2)``
  with ``V ~ chi2(df)``. At |t| = 1000 it is within 1e-4 (df
  4000) to 5e-7 (df 1) of the exact bound, relatively, and closer as t grows (as 1 / t^2); at
  F = 1e6 within 1e-4 (df2 2000) to 2e-5 (df2 22), closer as F grows (as 1 / sqrt(F)).
"""

from __future__ import annotations

import math
from collections.abc import Callable

from scipy import optimize, special, stats

# Tolerances of the root: the bounds are reported to 3 decimals, and R's optim to about 1e-6.
_XTOL = 1e-12
_RTOL = 1e-12
# Beyond this |t| the t bounds are the large-noncentrality limit (see the module's notes).
_T_LIMIT = 1000.0
_F_LIMIT = 1e6
# Below this |t| the t is 0 (scipy's t at df = 1 gives NaN for 0 < t < 1e-96 at any ncp).
_T_ZERO = 1e-50
# Where widening stops: an F whose noncentrality bound exceeds this is reported as the upper
# limit of eta_p^2 (1 to any printed precision: lambda / (lambda + df2) with df2 < 1e6).
_NCP_CEILING = 1e12


def _root(gap: Callable[[float], float], low: float, high: float) -> float:
    return float(optimize.brentq(gap, low, high, xtol=_XTOL, rtol=_RTOL))


def _nct_cdf(t_value: float, df: float, ncp: float) -> float:
    """``P(T' <= t_value | df, ncp)``, with scipy's NaN in the far tails read as its limit."""
    value = float(special.nctdtr(df, ncp, t_value))
    if math.isfinite(value):
        return min(1.0, max(0.0, value))
    return 0.0 if ncp > t_value else 1.0


def nct_ncp_bound(t_value: float, df: float, probability: float) -> float:
    """The noncentrality with ``P(T' <= t_value | df, ncp) = probability``.

    Parameters
    ----------
    t_value : float
        Observed t (any finite value).
    df : float
        Degrees of freedom (> 0).
    probability : float
        Strictly between 0 and 1 (``1 - alpha/2`` for a lower bound, ``alpha/2`` for an upper).

    Returns
    -------
    float
        The bound; NaN only for a non-finite t or df <= 0 (there is no interval then).

    Examples
    --------
    >>> round(nct_ncp_bound(-3.0, 22, 0.975), 4) < -3 < round(nct_ncp_bound(-3.0, 22, 0.025), 4)
    True
    """
    if not (math.isfinite(t_value) and math.isfinite(df) and df > 0 and 0 < probability < 1):
        return math.nan
    if abs(t_value) < _T_ZERO:  # P(T' <= 0) = P(Z + ncp <= 0) exactly
        return -float(special.ndtri(probability))
    if t_value < 0:  # T'(ncp) and -T'(-ncp) have the same law
        return -nct_ncp_bound(-t_value, df, 1.0 - probability)
    if t_value > _T_LIMIT or not math.isfinite(float(special.nctdtr(df, t_value, t_value))):
        # Large-ncp limit: P(ncp / S <= t) = P(V >= df (ncp / t)^2) with S = sqrt(V / df).
        return t_value * math.sqrt(float(stats.chi2.isf(probability, df)) / df)

    def gap(ncp: float) -> float:
        return _nct_cdf(t_value, df, ncp) - probability

    step = max(1.0, 0.5 * abs(t_value))
    if gap(t_value) > 0:  # the function falls with ncp: the root is above the centre
        low, high = t_value, t_value + step
        while gap(high) > 0:
            low, high, step = high, high + 2 * step, 2 * step
    else:
        low, high = t_value - step, t_value
        while gap(low) < 0:
            low, high, step = low - 2 * step, low, 2 * step
    return _root(gap, low, high)


def _ncf_cdf(f_value: float, df1: float, df2: float, ncp: float) -> float:
    """``P(F' <= f_value | df1, df2, ncp)``, with scipy's NaN in the far tails read as its limit."""
    if ncp <= 0:
        value = float(special.fdtr(df1, df2, f_value))
    else:
        value = float(special.ncfdtr(df1, df2, ncp, f_value))
    if math.isfinite(value):
        return min(1.0, max(0.0, value))
    return 0.0 if ncp > f_value * df1 else 1.0


def ncf_ncp_bound(f_value: float, df1: float, df2: float, probability: float) -> float:
    """The noncentrality with ``P(F' <= f_value | df1, df2, ncp) = probability``.

    0 when the central F already gives at most ``probability`` (the bound is at the edge of the
    parameter space); ``math.inf`` past 1e12 (eta_p^2's bound is then 1 to any precision).

    Examples
    --------
    >>> round(ncf_ncp_bound(4.4582, 1, 22, 0.05), 3)
    14.547
    >>> ncf_ncp_bound(0.1, 1, 22, 0.95)
    0.0
    """
    if not (
        all(math.isfinite(v) for v in (f_value, df1, df2))
        and df1 > 0
        and df2 > 0
        and 0 < probability < 1
    ):
        return math.nan
    f_value = max(0.0, f_value)
    if _ncf_cdf(f_value, df1, df2, 0.0) <= probability:
        return 0.0
    centre = f_value * df1
    centre_value = float(special.ncfdtr(df1, df2, centre, f_value)) if centre > 0 else 0.5
    if f_value > _F_LIMIT or not math.isfinite(centre_value):
        # Large-ncp limit: P((ncp / df1) / (V / df2) <= F) = P(V >= df2 ncp / (df1 F)).
        return f_value * df1 * float(stats.chi2.isf(probability, df2)) / df2

    def gap(ncp: float) -> float:
        return _ncf_cdf(f_value, df1, df2, ncp) - probability

    low, high = 0.0, max(1.0, centre)
    while gap(high) > 0:
        low, high = high, 2.0 * high
        if high > _NCP_CEILING:
            return math.inf
    return _root(gap, low, high)

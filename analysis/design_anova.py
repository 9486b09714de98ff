"""Repeated-measures and mixed ANOVA of any factorial design, as afex computes it.

Any number of within factors with any number of levels, any number of between factors with
unequal group sizes. Type 3 sums of squares with effect coding (afex's ``aov_ez`` default,
through ``car::Anova`` on the multivariate linear model): per within term ``W`` (a set of
within factors, possibly empty) the scores are projected on ``W``'s orthonormal contrasts,
``Z = Y M_W``; the between model is the saturated cell-means model of the between groups, and
the between term ``B``'s hypothesis is that ``B``'s orthonormal contrasts of the (unweighted) group
means of ``Z`` are zero. Effect ``B x W`` then has

- ``SS = tr(A' (K D K')^-1 A)`` with ``A = K Ybar M_W`` (``K``: ``B``'s contrasts of the groups,
  ``D = diag(1 / n_g)``, ``Ybar``: group means), ``df1 = q_B d_W``;
- the error ``SSE = tr(M_W' S M_W)`` (``S``: the pooled within-group SSP of ``Y``),
  ``df2 = (n - G) d_W``;
- sphericity figures from ``M_W' S M_W`` (:mod:`analysis.sphericity`) when ``d_W > 1``;
- ``eta_p2 = SS / (SS + SSE)`` and ``eta_g2 = SS / (SS + sum of every stratum's SSE)`` (afex's
  ``ges`` with ``observed = NULL``: every factor manipulated).

With orthonormal contrasts the design matrices are orthogonal, so no matrix is inverted except
the small ``K D K'`` (diagonal when the groups are equal). The core works on arrays
(:func:`anova_arrays`) so that the power simulation runs it without pandas.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import special

from analysis.anova import NOISE_SHARE, _orthonormal_contrasts
from analysis.design_data import DesignData, between_groups, design_data
from analysis.design_spec import AnalysisDesign, Effect
from analysis.sphericity import corrected_p, sphericity

NAN = float("nan")
# Columns of :func:`design_anova`'s table, in order.
DESIGN_ANOVA_COLUMNS = (
    "effect", "kind", "F", "df1", "df2", "p", "eta_p2", "eta_g2", "ss", "ss_error", "n",
    "eps_gg", "p_gg", "eps_hf", "p_hf", "mauchly_w", "mauchly_p", "undefined",
)  # fmt: skip


@functools.cache
def _basis(k: int) -> tuple[np.ndarray, np.ndarray]:
    """(mean vector ``k x 1``, orthonormal contrasts ``k x (k-1)``) of a factor with k levels."""
    return np.full((k, 1), 1 / math.sqrt(k)), _orthonormal_contrasts(k).T


def term_matrix(sizes: Sequence[int], in_term: Sequence[bool]) -> np.ndarray:
    """Kronecker product over the factors (first varying slowest) of each factor's contrasts when
    it is in the term, else its mean vector: ``prod(sizes) x prod(k - 1 for factors in term)``."""
    return _term_matrix(tuple(sizes), tuple(bool(b) for b in in_term))


@functools.cache
def _term_matrix(sizes: tuple[int, ...], in_term: tuple[bool, ...]) -> np.ndarray:
    # Cached: a power simulation asks for the same few matrices for every simulated study.
    matrix = np.ones((1, 1))
    for k, inside in zip(sizes, in_term, strict=True):
        mean, contrasts = _basis(k)
        matrix = np.kron(matrix, contrasts if inside else mean)
    matrix.setflags(write=False)
    return matrix


@dataclass(frozen=True)
class EffectResult:
    """One row of the ANOVA table (see :func:`design_anova` for the fields)."""

    effect: Effect
    F: float
    df1: float
    df2: float
    p: float
    eta_p2: float
    eta_g2: float
    ss: float
    ss_error: float
    eps_gg: float
    p_gg: float
    eps_hf: float
    p_hf: float
    mauchly_w: float
    mauchly_p: float
    undefined: bool


def anova_arrays(
    y: np.ndarray,
    group: np.ndarray,
    design: AnalysisDesign,
    *,
    sphericity_figures: bool = True,
) -> list[EffectResult]:
    """The ANOVA of ``y`` (participants x within cells) with participants' between ``group``
    indices (see :mod:`analysis.design_data` for the layouts); every group non-empty."""
    within_sizes = [len(v) for v in design.within.values()]
    between_sizes = [len(v) for v in design.between.values()]
    within_names = list(design.within)
    between_names = list(design.between)
    n, n_cells = y.shape
    n_groups = int(np.prod(between_sizes, dtype=int))
    sizes = np.bincount(group, minlength=n_groups).astype(float)
    means = np.zeros((n_groups, n_cells))
    np.add.at(means, group, y)
    means /= sizes[:, None]
    residual = y - means[group]
    pooled = residual.T @ residual  # within-group SSP of the cells
    error_df = n - n_groups
    noise = NOISE_SHARE * max(float(np.sum(y**2)), 1.0)

    # Every within term (including the empty one: the between-participants stratum).
    strata: dict[tuple[str, ...], tuple[np.ndarray, np.ndarray]] = {}
    for mask in _subsets(len(within_names)):
        m = term_matrix(within_sizes, mask)
        key = tuple(f for f, inside in zip(within_names, mask, strict=True) if inside)
        strata[key] = (m, m.T @ pooled @ m)
    total_error = sum(float(np.trace(sspe)) for _, sspe in strata.values())

    results = []
    for effect in design.effects():
        m, sspe = strata[effect.within]
        k = term_matrix(between_sizes, [f in effect.between for f in between_names]).T
        a = k @ means @ m
        v = (k / sizes) @ k.T
        ss = float(np.trace(a.T @ np.linalg.solve(v, a)))
        ss_error = float(np.trace(sspe))
        d = m.shape[1]
        df1 = float(k.shape[0] * d)
        df2 = float(error_df * d)
        undefined = ss_error <= noise
        if undefined:
            f_value = p = eta_p2 = NAN
        else:
            f_value = (ss / df1) / (ss_error / df2)
            p = float(special.fdtrc(df1, df2, f_value))
            eta_p2 = ss / (ss + ss_error)
        eta_g2 = ss / (ss + total_error) if ss + total_error > 0 else NAN
        if sphericity_figures and d > 1 and not undefined:
            figures = sphericity(sspe, error_df=error_df, n_cells=n_cells)
            eps_gg, eps_hf = figures.eps_gg, figures.eps_hf
            p_gg = corrected_p(f_value, df1, df2, eps_gg)
            p_hf = corrected_p(f_value, df1, df2, eps_hf)
            w, mauchly_p = figures.mauchly_w, figures.mauchly_p
        else:
            eps_gg = eps_hf = p_gg = p_hf = w = mauchly_p = NAN
        results.append(
            EffectResult(
                effect,
                f_value,
                df1,
                df2,
                p,
                eta_p2,
                eta_g2,
                ss,
                ss_error,
                eps_gg,
                p_gg,
                eps_hf,
                p_hf,
                w,
                mauchly_p,
                bool(undefined),
            )
        )
    return results


def _subsets(count: int) -> list[tuple[bool, ...]]:
    return [tuple(bool(i >> j & 1) for j in range(count)) for i in range(2**count)]


def design_anova(
    data: pd.DataFrame,
    *,
    design: AnalysisDesign,
    dv: str,
    subject: str = "participant",
    label: str | None = None,
) -> pd.DataFrame:
    """Repeated-measures / mixed ANOVA of one measure for any factorial design, as afex.

    Parameters
    ----------
    data : pandas.DataFrame
        Long table, one row per participant and within cell, with one column per factor of
        ``design`` (a between factor constant within each participant).
    design : AnalysisDesign
        Factors, within or between, with their levels (from the protocol).
    dv, subject : str
        Columns of the dependent variable and of the participant.
    label : str, optional
        Name of the measure in warnings and errors.

    Returns
    -------
    pandas.DataFrame
        One row per effect (:meth:`AnalysisDesign.effects` order, afex names) with ``effect``,
        ``kind`` (within / between / mixed), ``F``, ``df1``, ``df2``, ``p`` (uncorrected),
        ``eta_p2``, ``eta_g2`` (generalised, every factor manipulated), ``ss``, ``ss_error``,
        ``n`` (participants analysed); for effects whose within part has more than one degree of
        freedom ``eps_gg``, ``p_gg``, ``eps_hf`` (capped at 1), ``p_hf``, ``mauchly_w``,
        ``mauchly_p`` (NaN otherwise, and NaN when the error SSP matrix is singular: fewer
        participants than contrasts); ``undefined`` (no error variance: F, p, eta_p2 NaN).
        ``attrs``: ``dropped_participants`` (participant -> missing cells), ``dv``,
        ``group_sizes`` (between group -> participants).

    Raises
    ------
    ValueError
        See :func:`analysis.design_data.design_data`.

    Examples
    --------
    >>> import pandas as pd
    >>> from analysis.design_spec import AnalysisDesign
    >>> design = AnalysisDesign.of({"speed": ["slow", "normal", "fast"]})
    >>> data = pd.DataFrame({
    ...     "participant": [p for p in "abcd" for _ in range(3)],
    ...     "speed": ["slow", "normal", "fast"] * 4,
    ...     "warmth": [3, 4, 5, 2, 4, 4, 3, 3, 5, 4, 5, 6.0],
    ... })
    >>> table = design_anova(data, design=design, dv="warmth")
    >>> round(float(table.loc[0, "F"]), 3)
    18.0
    """
    prepared = design_data(data, design=design, dv=dv, subject=subject, label=label)
    return anova_table(prepared, dv=dv)


def anova_table(prepared: DesignData, *, dv: str) -> pd.DataFrame:
    """:func:`design_anova`'s table from already checked :class:`DesignData`."""
    rows = anova_arrays(prepared.y, prepared.group, prepared.design)
    table = pd.DataFrame(
        [
            {
                "effect": r.effect.name,
                "kind": r.effect.kind,
                "F": r.F,
                "df1": r.df1,
                "df2": r.df2,
                "p": r.p,
                "eta_p2": r.eta_p2,
                "eta_g2": r.eta_g2,
                "ss": r.ss,
                "ss_error": r.ss_error,
                "n": prepared.n,
                "eps_gg": r.eps_gg,
                "p_gg": r.p_gg,
                "eps_hf": r.eps_hf,
                "p_hf": r.p_hf,
                "mauchly_w": r.mauchly_w,
                "mauchly_p": r.mauchly_p,
                "undefined": r.undefined,
            }
            for r in rows
        ],
        columns=list(DESIGN_ANOVA_COLUMNS),
    )

    table.attrs["dv"] = dv
    table.attrs["dropped_participants"] = prepared.dropped
    table.attrs["group_sizes"] = {
        ", ".join(g): int(s)
        for g, s in zip(between_groups(prepared.design), prepared.group_sizes, strict=True)
    }
    return table

"""Post-hoc pairwise comparisons of a factor's levels, Holm-corrected, as emmeans on afex.

``pairs(emmeans(afex_fit, ~ factor), adjust = "holm")`` with afex's default multivariate model
(``afex_options(emmeans_model = "multivariate")``): the model is the linear model of the wide
scores (one column per within cell) on the between groups' cell means. A level's estimated
marginal mean averages the cells of that level over the other within factors and the groups
with equal weights (emmeans' default), so a comparison of two levels is the linear function
``w' Ybar a`` of the group means ``Ybar`` (``a``: weights over the within cells, ``w``: over the
groups), with standard error ``sqrt(a' Sigma a * sum(w_g^2 / n_g))`` from the pooled residual
covariance ``Sigma`` and ``n - G`` degrees of freedom. In a within-only design this is the
paired t test of the participants' marginal means.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pandas as pd
from scipy import special

from analysis.corrections import adjust_p
from analysis.design_data import DesignData, between_groups, within_cells

POSTHOC_COLUMNS = ("factor", "contrast", "estimate", "se", "df", "t", "p", "p_holm")


def pairwise_comparisons(prepared: DesignData, factor: str) -> pd.DataFrame:
    """Every pair of ``factor``'s levels (``"slow - normal"``: the earlier level in protocol
    order minus the later), marginal over the other factors, p Holm-corrected over the pairs.

    Returns
    -------
    pandas.DataFrame
        Columns :data:`POSTHOC_COLUMNS`.
    """
    design = prepared.design
    levels = design.levels(factor)
    cells = within_cells(design)
    groups = between_groups(design)
    y, group = prepared.y, prepared.group
    sizes = prepared.group_sizes.astype(float)
    n_groups = len(groups)
    means = np.zeros((n_groups, y.shape[1]))
    np.add.at(means, group, y)
    means /= sizes[:, None]
    residual = y - means[group]
    df = prepared.n - n_groups
    covariance = residual.T @ residual / df

    def weights(level: str) -> tuple[np.ndarray, np.ndarray]:
        """(cell weights, group weights) of ``level``'s marginal mean."""
        if factor in design.within:
            position = list(design.within).index(factor)
            a = np.array([c[position] == level for c in cells], dtype=float)
            return a / a.sum(), np.full(n_groups, 1 / n_groups)
        position = list(design.between).index(factor)
        w = np.array([g[position] == level for g in groups], dtype=float)
        return np.full(len(cells), 1 / len(cells)), w / w.sum()

    rows = []
    for first, second in itertools.combinations(levels, 2):
        a1, w1 = weights(first)
        a2, w2 = weights(second)
        # Each comparison is linear in the cells and the groups: a within comparison has equal
        # group weights, a between one equal cell weights, so the difference factorises.
        if factor in design.within:
            a, w = a1 - a2, w1
        else:
            a, w = a1, w1 - w2
        estimate = float(w @ means @ a)
        se = math.sqrt(float(a @ covariance @ a) * float(np.sum(w**2 / sizes)))
        t = estimate / se if se > 0 else math.nan
        p = float(2 * special.stdtr(df, -abs(t))) if math.isfinite(t) else math.nan
        rows.append(
            {
                "factor": factor,
                "contrast": f"{first} - {second}",
                "estimate": estimate,
                "se": se,
                "df": float(df),
                "t": t,
                "p": p,
            }
        )
    table = pd.DataFrame(rows, columns=list(POSTHOC_COLUMNS[:-1]))
    table["p_holm"] = adjust_p(table["p"].to_numpy(dtype=float), "holm")
    return table


def posthoc_tables(prepared: DesignData, *, min_levels: int = 3) -> pd.DataFrame:
    """:func:`pairwise_comparisons` of every factor with at least ``min_levels`` levels,
    stacked in protocol order (empty with the columns when there is none)."""
    tables = [
        pairwise_comparisons(prepared, f.id)
        for f in prepared.design.factors
        if len(f.levels) >= min_levels
    ]
    if not tables:
        return pd.DataFrame({c: pd.Series(dtype=float) for c in POSTHOC_COLUMNS})
    return pd.concat(tables, ignore_index=True)

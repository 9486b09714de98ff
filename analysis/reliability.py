"""Internal consistency (Cronbach's alpha, McDonald's omega) of each questionnaire subscale.

Alpha is computed per subscale and condition (each participant answered every subscale once per
session), and over all sessions pooled, with the Feldt 95% confidence interval that
:func:`pingouin.cronbach_alpha` reports. Reverse-keyed items are reversed first
(``scale_points + 1 - value``).

McDonald's omega (total) comes from a one-factor maximum-likelihood factor analysis of the items'
correlations (statsmodels ``Factor(method="ml")``, the model of R's ``factanal``):
``omega = (sum of loadings)^2 / ((sum of loadings)^2 + sum of uniquenesses)``. Unlike alpha it
does not assume every item measures the factor equally well (tau-equivalence).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pandas as pd


def cronbach_alpha(answers: pd.DataFrame) -> tuple[float, float, float]:
    """Cronbach's alpha of a respondents x items table, with its 95% confidence interval.

    Parameters
    ----------
    answers : pandas.DataFrame
        One row per respondent (or respondent x session), one column per item; rows with a
        missing answer are dropped.

    Returns
    -------
    alpha, ci_low, ci_high : float
        NaN when fewer than two items or two complete rows remain.

    Examples
    --------
    >>> import pandas as pd
    >>> answers = pd.DataFrame({"a": [1, 2, 3, 4, 5], "b": [2, 2, 3, 5, 5], "c": [1, 3, 3, 4, 4]})
    >>> round(cronbach_alpha(answers)[0], 3)
    0.954
    """
    import pingouin as pg

    complete = answers.dropna().astype(float)
    if complete.shape[1] < 2 or complete.shape[0] < 2:
        return (np.nan, np.nan, np.nan)
    if (complete.var(ddof=1) == 0).all():
        return (np.nan, np.nan, np.nan)
    with warnings.catch_warnings(), np.errstate(divide="ignore", invalid="ignore"):
        warnings.filterwarnings("ignore", category=DeprecationWarning)
        warnings.filterwarnings("ignore", category=FutureWarning)
        alpha, ci = pg.cronbach_alpha(data=complete)
    return (float(alpha), float(ci[0]), float(ci[1]))


def _alpha_of(matrix: np.ndarray) -> float:
    """Cronbach's alpha of a complete rows x items array (NaN without variance)."""
    k = matrix.shape[1]
    total = float(np.var(matrix.sum(axis=1), ddof=1))
    if k < 2 or total <= 0:
        return math.nan
    return k / (k - 1) * (1 - float(np.var(matrix, axis=0, ddof=1).sum()) / total)


def participant_bootstrap_ci(
    answers: pd.DataFrame, *, level: float = 0.95, draws: int = 2000, seed: int = 0
) -> tuple[float, float]:
    """Percentile interval of the pooled alpha, resampling participants with all their
    sessions (the rows of one participant are not independent). ``answers`` is indexed by
    ``participant`` (first level) x session; seeded, so a report is reproducible."""
    complete = answers.dropna().astype(float)
    if complete.shape[1] < 2 or complete.shape[0] < 2:
        return (math.nan, math.nan)
    people = complete.index.get_level_values(0)
    blocks = [complete.to_numpy()[people == p] for p in pd.unique(people)]
    if len(blocks) < 3:
        return (math.nan, math.nan)
    rng = np.random.default_rng(seed)
    values = []
    for _ in range(draws):
        chosen = rng.integers(0, len(blocks), size=len(blocks))
        value = _alpha_of(np.concatenate([blocks[i] for i in chosen]))
        if math.isfinite(value):
            values.append(value)
    if len(values) < draws // 2:
        return (math.nan, math.nan)
    tail = (1 - level) / 2 * 100
    low, high = np.percentile(values, [tail, 100 - tail])
    return (float(low), float(high))


def mcdonald_omega(answers: pd.DataFrame) -> float:
    """McDonald's omega (total) of a respondents x items table (one-factor ML model).

    NaN with fewer than three items (a one-factor model is not identified from two) or
    fewer rows than items + 1, or when the fit fails.

    Examples
    --------
    >>> import numpy as np, pandas as pd
    >>> rng = np.random.default_rng(0)
    >>> factor = rng.normal(size=(200, 1))
    >>> items = pd.DataFrame(factor * [0.8, 0.7, 0.6, 0.5] + rng.normal(size=(200, 4)) * 0.6)
    >>> 0.7 < mcdonald_omega(items) < 0.9
    True
    """
    from statsmodels.multivariate.factor import Factor

    complete = answers.dropna().astype(float)
    complete = complete.loc[:, complete.var(ddof=1) > 0]
    n_rows, n_items = complete.shape
    if n_items < 3 or n_rows <= n_items:
        return float("nan")
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        try:
            fit = Factor(complete.to_numpy(), n_factor=1, method="ml").fit()
        except (np.linalg.LinAlgError, ValueError, ArithmeticError, IndexError):
            return float("nan")
    loadings = np.asarray(fit.loadings, dtype=float).ravel()
    uniqueness = np.asarray(fit.uniqueness, dtype=float).ravel()
    if not (np.all(np.isfinite(loadings)) and np.all(np.isfinite(uniqueness))):
        return float("nan")
    common = float(np.sum(loadings)) ** 2
    return common / (common + float(np.sum(uniqueness)))


def keyed_values(items: pd.DataFrame, *, scale_points: int) -> pd.Series:
    """Answers with reverse-keyed items reversed (``scale_points + 1 - value``)."""
    values = pd.to_numeric(items["value"], errors="coerce").astype(float)
    reverse = items["reverse_keyed"].fillna(False).astype(bool).to_numpy()
    return values.where(~reverse, scale_points + 1 - values)


def alpha_by_subscale(items: pd.DataFrame, *, scale_points: int) -> pd.DataFrame:
    """Cronbach's alpha of every instrument subscale, per condition and pooled.

    Parameters
    ----------
    items : pandas.DataFrame
        Item-level answers (``StudyDataset.items``): ``participant``, ``condition``,
        ``instrument``, ``subscale``, ``item_id``, ``value``, ``reverse_keyed``.
    scale_points : int
        Points of the answer scale (for reverse keying).

    Returns
    -------
    pandas.DataFrame
        One row per instrument x subscale x condition, plus a row with condition ``"all"``
        (every participant x session as a row; its 95% CI from resampling participants with
        all their sessions, :func:`participant_bootstrap_ci`, since one participant's rows are
        not independent): ``instrument``, ``subscale``, ``condition``,
        ``n_items``, ``n_rows``, ``alpha``, ``ci_low``, ``ci_high``, ``omega`` (McDonald's).
        Empty if ``items`` is.
    """
    columns = [
        "instrument",
        "subscale",
        "condition",
        "n_items",
        "n_rows",
        "alpha",
        "ci_low",
        "ci_high",
        "omega",
    ]
    if items.empty:
        return pd.DataFrame(columns=columns)
    table = items.copy()
    table["keyed"] = keyed_values(table, scale_points=scale_points)
    rows = []
    for (instrument, subscale), block in table.groupby(["instrument", "subscale"], sort=False):
        wide = block.pivot_table(
            index=["participant", "condition"], columns="item_id", values="keyed", aggfunc="first"
        )
        groups: list[tuple[str, pd.DataFrame]] = [
            (str(c), pd.DataFrame(wide.xs(c, level="condition")))
            for c in pd.unique(block["condition"])
        ]
        groups.append(("all", wide))
        for condition, answers in groups:
            alpha, low, high = cronbach_alpha(answers)
            if condition == "all":
                # Each participant gives a row per session: the rows are not independent, and
                # Feldt's interval (which counts them as respondents) would be too narrow.
                low, high = participant_bootstrap_ci(answers)
            rows.append(
                {
                    "instrument": instrument,
                    "subscale": subscale,
                    "condition": condition,
                    "n_items": int(answers.shape[1]),
                    "n_rows": int(answers.dropna().shape[0]),
                    "alpha": alpha,
                    "ci_low": low,
                    "ci_high": high,
                    "omega": mcdonald_omega(answers),
                }
            )
    return pd.DataFrame(rows, columns=columns)

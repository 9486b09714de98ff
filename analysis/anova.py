"""Repeated-measures ANOVA of a within-participant design, as a tidy table.

Built on :func:`pingouin.rm_anova` (one or two within factors). Participants with a missing cell
are dropped listwise with an :class:`IncompleteDataWarning` that names them, and the table
records them in ``table.attrs["dropped_participants"]``.
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Sequence

import numpy as np
import pandas as pd

EFFECT_COLUMNS = (
    "effect", "F", "df1", "df2", "p", "eta_p2", "eta_g2", "n",
    "eta_p2_ci_low", "eta_p2_ci_high", "omega_p2", "undefined",
)  # fmt: skip
# Level of the eta_p^2 interval: 90% two-sided goes with a test at alpha = .05.
ETA_CI_LEVEL = 0.90
SPHERICITY_COLUMNS = ("eps_gg", "df1_gg", "df2_gg", "p_gg", "W_mauchly", "p_mauchly", "sphericity")


class IncompleteDataWarning(UserWarning):
    """Some participants lacked a cell of the design and were left out of the ANOVA."""


def warn_dropped(label: str, dropped: dict[str, list[str]], *, stacklevel: int = 3) -> None:
    """Warn that ``dropped`` participants (participant -> missing cells) left the ANOVA."""
    if not dropped:
        return
    detail = "; ".join(f"{p} ({', '.join(cells)})" for p, cells in dropped.items())
    warnings.warn(
        f"{label}: {len(dropped)} participant(s) dropped listwise for missing cells: {detail}",
        IncompleteDataWarning,
        stacklevel=stacklevel,
    )


def effect_name(factors: Sequence[str]) -> str:
    """Name of an effect in the tables and the JSON output: ``"rotation:slide"``."""
    return ":".join(factors)


def complete_cases(
    data: pd.DataFrame, *, dv: str, within: Sequence[str], subject: str
) -> tuple[pd.DataFrame, dict[str, list[str]]]:
    """Keep the participants with a finite ``dv`` in every cell of the design.

    Parameters
    ----------
    data : pandas.DataFrame
        Long table, one row per participant and cell.
    dv, subject : str
        Column names of the dependent variable and of the participant identifier.
    within : sequence of str
        Within-factor columns; the design's cells are every combination of their observed levels.

    Returns
    -------
    complete : pandas.DataFrame
        The rows of the complete participants.
    dropped : dict
        Participant -> labels of the cells that were missing or NaN.

    Raises
    ------
    ValueError
        If a participant has two rows for the same cell.
    """
    within = list(within)
    duplicated = data.duplicated(subset=[subject, *within], keep=False)
    if duplicated.any():
        row = data.loc[duplicated].iloc[0]
        cell = ", ".join(f"{f} {row[f]}" for f in within)
        raise ValueError(f"participant {row[subject]} has more than one {dv!r} row for {cell}")
    levels = [pd.unique(data[f]) for f in within]
    cells = pd.MultiIndex.from_product(levels, names=within)
    dropped: dict[str, list[str]] = {}
    keep = []
    for participant, rows in data.groupby(subject, sort=False):
        values = rows.set_index(within)[dv].reindex(cells)
        bad = ~np.isfinite(values.to_numpy(dtype=float))
        if bad.any():
            dropped[str(participant)] = [
                ", ".join(f"{f} {lv}" for f, lv in zip(within, key, strict=True))
                for key, is_bad in zip(values.index, bad, strict=True)
                if is_bad
            ]
        else:
            keep.append(participant)
    return data[data[subject].isin(keep)].reset_index(drop=True), dropped


def rm_anova(
    data: pd.DataFrame,
    *,
    dv: str,
    within: str | Sequence[str],
    subject: str,
    label: str | None = None,
) -> pd.DataFrame:
    """Repeated-measures ANOVA with one or two within factors.

    Parameters
    ----------
    data : pandas.DataFrame
        Long table with one row per participant and cell of the design.
    dv : str
        Column of the dependent variable (numeric).
    within : str or sequence of str
        One or two within-factor columns.
    subject : str
        Column identifying the participant.
    label : str, optional
        Name of the measure in warnings and errors (``dv`` by default).

    Returns
    -------
    pandas.DataFrame
        One row per effect (main effects in the order of ``within``, then the interaction
        ``"a:b"``) with the columns ``effect``, ``F``, ``df1``, ``df2``, ``p`` (uncorrected),
        ``eta_p2`` (partial eta squared), ``eta_g2`` (generalised eta squared, Bakeman 2005) and
        ``n`` (participants analysed), ``eta_p2_ci_low`` / ``eta_p2_ci_high`` (two-sided 90% CI
        from the noncentral F, as ``effectsize::F_to_eta2``), ``omega_p2`` (partial omega
        squared) and ``undefined`` (True when the effect's error variance is zero or
        floating-point noise: F, p and the partial effect sizes are NaN then, since no test
        exists; see :func:`error_sums_of_squares`). When a factor has more than two levels,
        also ``eps_gg``
        (Greenhouse-Geisser epsilon), ``df1_gg``, ``df2_gg``, ``p_gg`` (corrected p),
        ``W_mauchly``, ``p_mauchly`` and ``sphericity`` (Mauchly p > .05); effects with one
        degree of freedom have ``eps_gg`` = 1 and no Mauchly test. ``attrs`` holds
        ``dropped_participants`` (participant -> missing cells) and ``dv``.

    Raises
    ------
    ValueError
        Missing column, non-numeric ``dv``, more than two factors, a factor with fewer than two
        levels, duplicated cells, or fewer than two complete participants.

    Warns
    -----
    IncompleteDataWarning
        When participants are dropped listwise because of missing cells.

    Examples
    --------
    >>> import pandas as pd
    >>> data = pd.DataFrame({
    ...     "participant": ["a", "a", "b", "b", "c", "c"],
    ...     "rotation": ["off", "on"] * 3,
    ...     "warmth": [3.0, 4.5, 2.5, 4.0, 4.0, 4.5],
    ... })
    >>> table = rm_anova(data, dv="warmth", within="rotation", subject="participant")
    >>> round(float(table.loc[0, "F"]), 3)
    12.25
    """
    import pingouin as pg

    factors = [within] if isinstance(within, str) else list(within)
    if not 1 <= len(factors) <= 2:
        raise ValueError(
            f"rm_anova supports one or two within factors, got {len(factors)}: {factors}"
        )
    missing = [c for c in [dv, subject, *factors] if c not in data.columns]
    if missing:
        raise ValueError(f"data has no column(s) {', '.join(repr(m) for m in missing)}")
    if not pd.api.types.is_numeric_dtype(data[dv]):
        raise ValueError(f"column {dv!r} must be numeric, got {data[dv].dtype}")
    for factor in factors:
        if data[factor].isna().any():
            raise ValueError(f"factor column {factor!r} has missing values")
        if data[factor].nunique() < 2:
            raise ValueError(f"factor {factor!r} needs at least two levels")

    label = label or dv
    table = data[[subject, *factors, dv]].copy()
    for factor in factors:
        table[factor] = table[factor].astype(str)
    complete, dropped = complete_cases(table, dv=dv, within=factors, subject=subject)
    warn_dropped(label, dropped)
    n_subjects = complete[subject].nunique()
    if n_subjects < 2:
        raise ValueError(f"{label}: fewer than two participants with every cell ({n_subjects})")

    pingouin_within: str | list[str] = factors[0] if len(factors) == 1 else factors
    with np.errstate(divide="ignore", invalid="ignore"), warnings.catch_warnings():
        # pingouin still uses pandas idioms that newer pandas deprecates; not ours to fix.
        warnings.filterwarnings("ignore", category=DeprecationWarning)
        warnings.filterwarnings("ignore", category=FutureWarning)
        try:
            by_np2 = pg.rm_anova(
                data=complete, dv=dv, within=pingouin_within, subject=subject,
                correction=True, effsize="np2",
            )  # fmt: skip
            by_ng2 = pg.rm_anova(
                data=complete, dv=dv, within=pingouin_within, subject=subject,
                correction=True, effsize="ng2",
            )  # fmt: skip
        except (ZeroDivisionError, np.linalg.LinAlgError) as exc:
            # Mauchly's chi-square approximation divides by zero for an effect with 2 degrees
            # of freedom and 2 participants (its correction factor is 0 there).
            raise ValueError(
                f"{label}: {n_subjects} participants are too few for the sphericity test of "
                "these within factors"
            ) from exc

    effects = [*factors, effect_name(factors)] if len(factors) == 2 else factors
    result = pd.DataFrame(
        {
            "effect": effects,
            "F": by_np2["F"].to_numpy(dtype=float),
            "df1": by_np2["ddof1"].to_numpy(dtype=float),
            "df2": by_np2["ddof2"].to_numpy(dtype=float),
            "p": by_np2["p_unc"].to_numpy(dtype=float),
            "eta_p2": by_np2["np2"].to_numpy(dtype=float),
            "eta_g2": by_ng2["ng2"].to_numpy(dtype=float),
            "n": n_subjects,
        }
    )
    _mark_undefined(result, complete, dv=dv, factors=factors, subject=subject)
    _add_effect_sizes(result)
    if any(complete[f].nunique() > 2 for f in factors):
        one_df = result["df1"].to_numpy() <= 1
        eps = np.where(one_df, 1.0, _column(by_np2, "eps", len(result), 1.0))
        result["eps_gg"] = eps
        result["df1_gg"] = result["df1"] * eps
        result["df2_gg"] = result["df2"] * eps
        result["p_gg"] = np.where(
            one_df, result["p"], _column(by_np2, "p_GG_corr", len(result), np.nan)
        )
        result["W_mauchly"] = np.where(
            one_df, np.nan, _column(by_np2, "W_spher", len(result), np.nan)
        )
        result["p_mauchly"] = np.where(
            one_df, np.nan, _column(by_np2, "p_spher", len(result), np.nan)
        )
        # With fewer participants than an effect's degrees of freedom + 1 the covariance of
        # its contrasts is singular: Mauchly's W is 0 by construction and its p meaningless
        # (pingouin gives 0 or 1). Sphericity cannot be assumed then; the Greenhouse-Geisser
        # epsilon is still the sample estimate, so the corrected test is reported.
        untestable = ~one_df & (result["df1"].to_numpy() > n_subjects - 1)
        result.loc[untestable, ["W_mauchly", "p_mauchly"]] = np.nan
        result["sphericity"] = [
            True if single else (False if blind else bool(p > 0.05))
            for single, blind, p in zip(one_df, untestable, result["p_mauchly"], strict=True)
        ]
        result.loc[result["undefined"], ["p_gg", "W_mauchly", "p_mauchly"]] = np.nan
    result.attrs["dv"] = dv
    result.attrs["dropped_participants"] = dropped
    return result


def error_sums_of_squares(
    data: pd.DataFrame, *, dv: str, factors: Sequence[str], subject: str
) -> dict[str, tuple[float, float]]:
    """Effect -> (SS of the effect, SS of its error term) from orthonormal contrasts.

    For complete data the univariate repeated-measures ANOVA's sums of squares equal those of the
    per-participant orthonormal contrasts of each effect: SS_effect = n * |mean contrast|^2 and
    SS_error = the contrasts' squared deviations from their mean.
    """
    factors = list(factors)
    levels = [list(pd.unique(data[f])) for f in factors]
    wide = data.pivot_table(index=subject, columns=factors, values=dv, aggfunc="first")
    columns = pd.MultiIndex.from_product(levels, names=factors) if len(factors) > 1 else levels[0]
    y = wide.reindex(columns=columns).to_numpy(dtype=float)
    n = y.shape[0]
    contrasts = [_orthonormal_contrasts(len(lv)) for lv in levels]
    averages = [np.full((1, len(lv)), 1 / np.sqrt(len(lv))) for lv in levels]
    if len(factors) == 1:
        matrices = {factors[0]: contrasts[0]}
    else:
        matrices = {
            factors[0]: np.kron(contrasts[0], averages[1]),
            factors[1]: np.kron(averages[0], contrasts[1]),
            effect_name(factors): np.kron(contrasts[0], contrasts[1]),
        }
    result = {}
    for effect, matrix in matrices.items():
        scores = y @ matrix.T
        mean = scores.mean(axis=0)
        result[effect] = (
            float(n * (mean**2).sum()),
            float(((scores - mean) ** 2).sum()),
        )
    return result


def _orthonormal_contrasts(k: int) -> np.ndarray:
    """``(k - 1) x k`` orthonormal contrasts (normalised Helmert)."""
    rows = []
    for j in range(1, k):
        row = np.zeros(k)
        row[:j] = 1.0
        row[j] = -float(j)
        rows.append(row / np.linalg.norm(row))
    return np.array(rows)


# An error SS below this share of the data's sum of squares is rounding noise, not variance:
# scores are means of a few integer answers, so a real error SS is never 1e-20 of it.
NOISE_SHARE = 1e-20


def _mark_undefined(
    result: pd.DataFrame,
    complete: pd.DataFrame,
    *,
    dv: str,
    factors: Sequence[str],
    subject: str,
) -> None:
    sums = error_sums_of_squares(complete, dv=dv, factors=factors, subject=subject)
    values = complete[dv].to_numpy(dtype=float)
    scale = float(np.sum(values**2))
    undefined = [sums[e][1] <= NOISE_SHARE * max(scale, 1.0) for e in result["effect"]]
    result["undefined"] = undefined
    result.loc[result["undefined"], ["F", "p", "eta_p2"]] = np.nan


def _add_effect_sizes(result: pd.DataFrame) -> None:
    """eta_p^2's CI and omega_p^2 per effect; one that fails is NaN with an omission recorded
    (:mod:`analysis.fail_soft`), the table itself always comes out."""
    from analysis.effect_sizes import eta_p2_ci, omega_p2
    from analysis.fail_soft import attempt

    nan = float("nan")
    lows, highs, omegas = [], [], []
    for effect, f, d1, d2 in zip(
        result["effect"], result["F"], result["df1"], result["df2"], strict=True
    ):
        name = " x ".join(str(effect).split(":"))
        low, high = attempt(
            f"the {round(ETA_CI_LEVEL * 100)}% CI of eta_p^2 of {name}",
            functools.partial(eta_p2_ci, f, d1, d2, level=ETA_CI_LEVEL),
            (nan, nan),
        )
        lows.append(low)
        highs.append(high)
        omegas.append(attempt(f"omega_p^2 of {name}", functools.partial(omega_p2, f, d1, d2), nan))
    result["eta_p2_ci_low"] = lows
    result["eta_p2_ci_high"] = highs
    result["omega_p2"] = omegas


def _column(table: pd.DataFrame, name: str, length: int, default: float) -> np.ndarray:
    if name not in table.columns:
        return np.full(length, default)
    return table[name].to_numpy(dtype=float)


def rm_anova_by_measure(
    scores: pd.DataFrame,
    *,
    within: Sequence[str],
    subject: str = "participant",
    measure: str = "measure",
    score: str = "score",
    measures: Sequence[str] | None = None,
) -> pd.DataFrame:
    """:func:`rm_anova` of every measure of a long scores table, stacked.

    Parameters
    ----------
    scores : pandas.DataFrame
        Long table (participant x condition x measure), e.g. ``StudyDataset.scores``.
    within : sequence of str
        Within-factor columns.
    subject, measure, score : str
        Column names.
    measures : sequence of str, optional
        Measures to analyse, in order; all of them by default.

    Returns
    -------
    pandas.DataFrame
        The :func:`rm_anova` columns with a leading ``measure`` column; ``attrs`` holds
        ``dropped_participants`` as measure -> participant -> missing cells.
    """
    names = list(pd.unique(scores[measure])) if measures is None else list(measures)
    tables = []
    dropped: dict[str, dict[str, list[str]]] = {}
    for name in names:
        subset = scores[scores[measure] == name]
        if subset.empty:
            raise ValueError(f"no scores for measure {name!r}")
        table = rm_anova(subset, dv=score, within=list(within), subject=subject, label=name)
        if table.attrs["dropped_participants"]:
            dropped[name] = table.attrs["dropped_participants"]
        table.insert(0, "measure", name)
        tables.append(table)
    result = pd.concat(tables, ignore_index=True)
    result.attrs["dropped_participants"] = dropped
    return result

"""Robustness checks beside the ANOVA: a mixed model of the items, Bayes factors, order effects,
floor and ceiling shares.

Mixed model (:func:`item_mixed_model`)
    A linear mixed model of the item-level answers (reverse-keyed items reversed), fitted by REML
    with statsmodels ``MixedLM``: fixed effects of the factors coded -1/2 (off) and +1/2 (on), so
    a main effect's coefficient is the on - off difference and the interaction's the difference
    of differences, as in the ANOVA's contrasts; random intercepts (variance components) for the
    participant, the item and the participant's session (participant x condition: without it
    the six answers of one questionnaire count as six independent observations and the SEs are
    too small). It uses every answer given, so nobody is dropped listwise. The same model in R:
    ``lme4::lmer(value ~ rotation * slide + (1 | participant) + (1 | participant:condition) +
    (1 | item), REML = TRUE)`` with the same coding. Wald z tests.
Bayes factors (:func:`bayes_factors`)
    Each one-df effect of a 2 x 2 design is a one-sample t test of its paired contrast, so its
    JZS Bayes factor (Rouder et al. 2009, Cauchy prior of scale r = .707 on d_z) is
    ``pingouin.bayesfactor_ttest(t, n, paired=True)``, the same as
    ``BayesFactor::ttestBF(contrast, mu = 0, rscale = "medium")``. BF01 = 1 / BF10 is the
    evidence for the null (e.g. no effect of slide on likeability, P4).
Order and period (:func:`order_effects`)
    The Williams design balances the positions, but a reviewer will still ask: a one-way
    repeated-measures ANOVA of the scores by session position (1st .. 4th session: practice,
    fatigue), and, when every order group has two or more people, a mixed ANOVA with the
    participant's order as between factor (its interaction with the condition is carry-over).
Floor and ceiling (:func:`floor_ceiling`)
    Share of scores at the scale's lowest and highest possible value per condition, flagged
    above 15% (Terwee et al. 2007).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from analysis.dataset import condition_label
from analysis.fast_anova import one_blas_thread
from analysis.satterthwaite import indicator, reml_fit, satterthwaite_df

# Share of scores at an end of the scale above which a floor or ceiling effect is flagged.
FLOOR_CEILING_SHARE = 0.15
MIXED_COLUMNS = (
    "effect", "estimate", "se", "t", "df", "p", "ci_low", "ci_high", "n_answers", "n",
)  # fmt: skip


def _two_level_codes(levels: Sequence[str]) -> dict[str, float]:
    from analysis.contrasts import ordered_pair

    high, low = ordered_pair(levels)
    return {high: 0.5, low: -0.5}


def item_mixed_model(
    items: pd.DataFrame,
    *,
    measure: str,
    factors: Mapping[str, Sequence[str]],
    scale_points: int,
) -> pd.DataFrame:
    """Fixed effects of a REML mixed model of one measure's item answers.

    Parameters
    ----------
    items : pandas.DataFrame
        ``StudyDataset.items``; the measure's answers are the rows whose ``subscale`` is
        ``measure``.
    measure : str
        The measure (subscale).
    factors : mapping
        The design's factors and levels (two levels each).
    scale_points : int
        For reverse keying.

    Returns
    -------
    pandas.DataFrame
        One row per effect (main effects, then the interaction): ``effect``, ``estimate``
        (on - off, in answer-scale points), ``se``, ``t``, ``df`` (Satterthwaite, as lmerTest's
        ``summary``; :mod:`analysis.satterthwaite`), ``p`` and the 95% ``ci_low``, ``ci_high``
        on those df, ``n_answers``, ``n`` (participants); ``attrs`` holds the variance
        components and whether the fit converged. Empty if the measure has no answers or a
        factor has more than two levels. Where the df cannot be computed (more answers than
        :data:`analysis.satterthwaite.MAX_OBSERVATIONS`, a singular information matrix) the
        p and CI are the Wald z ones and ``attrs["df_method"]`` says so.
    """
    import statsmodels.formula.api as smf

    from analysis.reliability import keyed_values

    names = list(factors)
    rows = items[items["subscale"].astype(str) == measure]
    if rows.empty or any(len(levels) != 2 for levels in factors.values()):
        empty = pd.DataFrame(columns=list(MIXED_COLUMNS))
        empty.attrs["reason"] = (
            "no item-level answers for this measure (scores only)"
            if rows.empty
            else "a factor has more than two levels"
        )
        return empty
    by_label = {
        condition_label(dict(zip(names, combo, strict=True))): combo
        for combo in _product([list(map(str, factors[f])) for f in names])
    }
    data = pd.DataFrame(
        {
            "value": keyed_values(rows, scale_points=scale_points).to_numpy(),
            "participant": rows["participant"].astype(str).to_numpy(),
            "item": rows["item_id"].astype(str).to_numpy(),
            "condition": rows["condition"].astype(str).to_numpy(),
        }
    ).dropna()
    data = data[data["condition"].isin(by_label)]
    columns = {}
    for index, factor in enumerate(names):
        codes = _two_level_codes(factors[factor])
        columns[f"x{index}"] = data["condition"].map(lambda c, i=index: by_label[c][i]).map(codes)
    data = data.assign(**columns, session=data["participant"] + " | " + data["condition"])
    terms = " * ".join(columns)
    model = smf.mixedlm(
        f"value ~ {terms}",
        data,
        groups=np.ones(len(data)),
        re_formula="0",
        vc_formula={
            "participant": "0 + C(participant)",
            "session": "0 + C(session)",
            "item": "0 + C(item)",
        },
    )
    # One BLAS thread: the fit is hundreds of solves of one answers x answers system (all
    # answers are one group, so participant and item can be crossed), and OpenBLAS's spinning
    # threads made it three times slower on two shared cores (12 s -> 3.5 s per report).
    with warnings.catch_warnings(), one_blas_thread():
        warnings.simplefilter("ignore")  # statsmodels' convergence chatter; converged is kept
        fit = model.fit(reml=True, method=["lbfgs", "cg"])
    effect_names = {f"x{i}": f for i, f in enumerate(names)}
    effect_names[":".join(columns)] = ":".join(names)
    components = {
        name: float(value) for name, value in zip(model.exog_vc.names, fit.vcomp, strict=True)
    }
    terms_in_x = list(model.exog_names)
    estimates = {t: float(fit.fe_params[t]) for t in terms_in_x}
    ses = {t: float(fit.bse_fe[t]) for t in terms_in_x}
    residual, converged = float(fit.scale), bool(fit.converged)
    df_method = "Satterthwaite"
    y = data["value"].to_numpy(dtype=float)
    groups = {k: indicator(data[k]) for k in components}
    try:
        with one_blas_thread():
            # statsmodels can stop short of the REML optimum while saying it converged.
            polished = reml_fit(y, model.exog, groups, components, residual)
            components, residual = polished.variances, polished.residual
            converged = polished.converged
            estimates = dict(zip(terms_in_x, map(float, polished.beta), strict=True))
            ses = dict(
                zip(terms_in_x, map(float, np.sqrt(np.diag(polished.cov_beta))), strict=True)
            )
            dfs = satterthwaite_df(
                y, model.exog, groups, components, residual,
                np.array([[float(t == term) for t in terms_in_x] for term in effect_names]),
            )  # fmt: skip
    except (ValueError, np.linalg.LinAlgError) as exc:
        dfs = np.full(len(effect_names), math.inf)
        df_method = f"Wald z (no Satterthwaite df: {exc})"
    if not np.all(np.isfinite(dfs)) and df_method == "Satterthwaite":
        df_method = "Wald z where no Satterthwaite df exists"
    result = []
    for (term, effect), df in zip(effect_names.items(), dfs, strict=True):
        estimate, se = estimates[term], ses[term]
        t_value = estimate / se
        tail = stats.t(df) if math.isfinite(df) else stats.norm()
        half = float(tail.ppf(0.975)) * se
        result.append(
            {
                "effect": effect,
                "estimate": estimate,
                "se": se,
                "t": t_value,
                "df": float(df),
                "p": float(2 * tail.sf(abs(t_value))),
                "ci_low": estimate - half,
                "ci_high": estimate + half,
                "n_answers": len(data),
                "n": int(data["participant"].nunique()),
            }
        )
    table = pd.DataFrame(result, columns=list(MIXED_COLUMNS))
    table.attrs["variance_components"] = components | {"residual": residual}
    table.attrs["converged"] = converged
    table.attrs["df_method"] = df_method
    return table


def _product(levels: list[list[str]]) -> list[tuple[str, ...]]:
    combos: list[tuple[str, ...]] = [()]
    for values in levels:
        combos = [c + (v,) for c in combos for v in values]
    return combos


def bayes_factors(contrasts: pd.DataFrame, *, r: float = 0.707) -> pd.DataFrame:
    """JZS Bayes factors of the paired contrasts of :func:`analysis.contrasts.effect_contrasts`.

    Returns
    -------
    pandas.DataFrame
        ``effect``, ``bf10``, ``bf01``; NaN where the t test is undefined.
    """
    import pingouin as pg

    rows = []
    for record in contrasts.to_dict("records"):
        t_value, n = float(record["t"]), int(record["n"])
        bf10 = math.nan
        if math.isfinite(t_value) and n >= 2:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                bf10 = float(pg.bayesfactor_ttest(t_value, n, paired=True, r=r))
        rows.append(
            {"effect": record["effect"], "bf10": bf10, "bf01": 1 / bf10 if bf10 else math.nan}
        )
    return pd.DataFrame(rows, columns=["effect", "bf10", "bf01"])


def evidence_label(bf10: float) -> str:
    """Jeffreys' (Lee & Wagenmakers 2013) words for a Bayes factor: "moderate evidence for H1"."""
    if not math.isfinite(bf10) or bf10 <= 0:
        return "undefined"
    strength = max(bf10, 1 / bf10)
    side = "H1" if bf10 >= 1 else "H0"
    if strength < 3:
        return f"anecdotal evidence for {side}"
    if strength < 10:
        return f"moderate evidence for {side}"
    if strength < 30:
        return f"strong evidence for {side}"
    if strength < 100:
        return f"very strong evidence for {side}"
    return f"extreme evidence for {side}"


def _dummies(values: pd.Series) -> np.ndarray:
    """Treatment-coded indicator columns of a categorical (its first level is the baseline)."""
    codes, levels = pd.factorize(values, sort=True)
    return np.eye(len(levels))[codes][:, 1:]


def _residual_ss(design: np.ndarray, y: np.ndarray) -> tuple[float, int]:
    coefficients, *_ = np.linalg.lstsq(design, y, rcond=None)
    residual = y - design @ coefficients
    return float(residual @ residual), int(np.linalg.matrix_rank(design))


def period_adjusted(merged: pd.DataFrame) -> dict[str, Any]:
    """The period (session position) effect adjusted for condition: the crossover model
    ``score ~ participant + condition + position`` (fixed effects, as Jones & Kenward's
    analysis of a crossover trial), position tested after participant and condition.

    Unlike the one-way ANOVA by position, a condition effect does not show up here as a period
    effect when the orders are unbalanced; where position and condition cannot be told apart
    (every participant had the same order) ``available`` is False with the reason.
    ``merged``: ``participant``, ``condition``, ``session_position``, ``score`` (complete).
    """
    y = merged["score"].to_numpy(dtype=float)
    ones = np.ones((len(y), 1))
    reduced = np.hstack(
        [ones, _dummies(merged["participant"].astype(str)), _dummies(merged["condition"])]
    )
    full = np.hstack([reduced, _dummies(merged["session_position"].astype(int))])
    ss_reduced, rank_reduced = _residual_ss(reduced, y)
    ss_full, rank_full = _residual_ss(full, y)
    df1, df2 = rank_full - rank_reduced, len(y) - rank_full
    if df1 == 0:
        return {
            "available": False,
            "reason": "session position cannot be told apart from condition (every participant "
            "had the conditions in the same positions)",
        }
    scale = float(np.sum((y - y.mean()) ** 2)) or 1.0
    if df2 == 0 or ss_full <= 1e-20 * scale:
        return {"available": False, "reason": "no error variance is left to test position"}
    effect = max(ss_reduced - ss_full, 0.0)
    f_value = (effect / df1) / (ss_full / df2)
    return {
        "available": True,
        "F": f_value,
        "df1": float(df1),
        "df2": float(df2),
        "p": float(stats.f.sf(f_value, df1, df2)),
        "eta_p2": effect / (effect + ss_full),
    }


def order_effects(scores: pd.DataFrame, sessions: pd.DataFrame, *, measure: str) -> dict[str, Any]:
    """Period (session position) and order (sequence group) effects on one measure.

    Parameters
    ----------
    scores : pandas.DataFrame
        One measure's score rows (``participant``, ``condition``, ``score``).
    sessions : pandas.DataFrame
        ``participant``, ``session_position``, ``condition`` (:meth:`StudyDataset.session_order`).
    measure : str
        Its name, for messages.

    Returns
    -------
    dict
        ``available`` (False with a ``reason`` when the positions are unknown or too few
        participants have them); ``period``: F, df1, df2, p (Greenhouse-Geisser corrected when
        sphericity is violated), eta_p2, n and the mean score per position (afex's one-way
        ANOVA by position); ``period_adjusted``: the same effect adjusted for condition
        (:func:`period_adjusted`, what the report reads); ``order``: the
        mixed ANOVA's ``order`` and ``condition x order`` rows (F, df1, df2, p, eta_p2), or a
        ``reason`` when an order group has fewer than two participants.
    """
    from analysis.anova import rm_anova

    if sessions.empty:
        return {"available": False, "reason": "no session positions in this dataset"}
    merged = scores.merge(
        sessions[["participant", "condition", "session_position"]].astype(
            {"participant": str, "condition": str}
        ),
        on=["participant", "condition"],
        how="inner",
    ).dropna(subset=["score"])
    counts = merged.groupby("participant")["condition"].nunique()
    n_conditions = scores["condition"].nunique()
    complete = counts[counts == n_conditions].index
    merged = merged[merged["participant"].isin(complete)]
    if len(complete) < 3:
        return {
            "available": False,
            "reason": "fewer than three participants with every session's position "
            f"({len(complete)})",
        }
    if merged.groupby("participant")["session_position"].nunique().min() < n_conditions:
        return {"available": False, "reason": "a participant has two conditions in one position"}
    period_table = rm_anova(
        merged.assign(position=merged["session_position"].astype(int).astype(str)),
        dv="score",
        within="position",
        subject="participant",
        label=f"{measure} by session position",
    )
    row = period_table.iloc[0]
    use_gg = "eps_gg" in row and not bool(row["sphericity"])
    period = {
        "F": float(row["F"]),
        "df1": float(row["df1_gg"] if use_gg else row["df1"]),
        "df2": float(row["df2_gg"] if use_gg else row["df2"]),
        "p": float(row["p_gg"] if use_gg else row["p"]),
        "greenhouse_geisser": bool(use_gg),
        "eta_p2": float(row["eta_p2"]),
        "n": int(row["n"]),
        "means": {
            int(str(k)): float(v)
            for k, v in merged.groupby("session_position")["score"].mean().sort_index().items()
        },
    }
    order_of = (
        merged.sort_values("session_position")
        .groupby("participant")["condition"]
        .agg(lambda c: " > ".join(c))
    )
    merged = merged.assign(order=merged["participant"].map(order_of))
    group_sizes = order_of.value_counts()
    result: dict[str, Any] = {
        "available": True,
        "period": period,
        "period_adjusted": period_adjusted(merged),
        "orders": int(len(group_sizes)),
    }
    if len(group_sizes) < 2:
        result["order"] = {
            "reason": "every participant had the same order, so order cannot be told apart "
            "from condition"
        }
        return result
    if group_sizes.min() < 2:
        sizes = ", ".join(str(int(v)) for v in sorted(group_sizes.to_numpy(), reverse=True))
        result["order"] = {
            "reason": f"an order group has fewer than two participants ({len(group_sizes)} "
            f"orders with {sizes} participants)"
        }
        return result
    import pingouin as pg

    with warnings.catch_warnings(), np.errstate(divide="ignore", invalid="ignore"):
        warnings.simplefilter("ignore")
        mixed = pg.mixed_anova(
            data=merged, dv="score", within="condition", between="order", subject="participant"
        )
    rows = {}
    for _, r in mixed.iterrows():
        key = {"order": "order", "Interaction": "condition x order"}.get(str(r["Source"]))
        if key is not None:
            rows[key] = {
                "F": float(r["F"]),
                "df1": float(r["DF1"]),
                "df2": float(r["DF2"]),
                "p": float(r["p_unc"] if "p_unc" in r else r["p-unc"]),
                "eta_p2": float(r["np2"]),
            }
    result["order"] = rows
    return result


def floor_ceiling(
    scores: pd.DataFrame, *, within: Sequence[str], scale_points: int
) -> pd.DataFrame:
    """Share of one measure's scores at the lowest (1) and highest possible value per condition.

    Returns
    -------
    pandas.DataFrame
        The factor columns, ``n``, ``floor_share``, ``ceiling_share``, ``flag`` (``"floor"``,
        ``"ceiling"``, ``"floor, ceiling"`` or ``""``: share above 15%).
    """
    within = list(within)
    rows = []
    tolerance = 1e-9
    for key, cell in scores.dropna(subset=["score"]).groupby(within, sort=False):
        key = key if isinstance(key, tuple) else (key,)
        values = cell["score"].to_numpy(dtype=float)
        n = int(values.size)
        floor = float(np.mean(values <= 1 + tolerance)) if n else math.nan
        ceiling = float(np.mean(values >= scale_points - tolerance)) if n else math.nan
        flags = [
            name
            for name, share in (("floor", floor), ("ceiling", ceiling))
            if share > FLOOR_CEILING_SHARE
        ]
        rows.append(
            {
                **dict(zip(within, key, strict=True)),
                "n": n,
                "floor_share": floor,
                "ceiling_share": ceiling,
                "flag": ", ".join(flags),
            }
        )
    return pd.DataFrame(rows, columns=[*within, "n", "floor_share", "ceiling_share", "flag"])

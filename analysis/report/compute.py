"""Compute the report: every measure's ANOVA and, fail-soft, each optional quantity around it
(effect sizes' CIs, contrasts, simple effects, checks, robustness), then the predictions."""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from analysis.anova import IncompleteDataWarning, complete_cases, rm_anova
from analysis.assumptions import normality_checks, outliers, residuals
from analysis.contrasts import effect_contrasts, simple_effects
from analysis.corrections import Correction
from analysis.dataset import StudyDataset
from analysis.descriptives import CiKind, describe_conditions
from analysis.fail_soft import attempt, collecting, for_measure, record_omission
from analysis.reliability import alpha_by_subscale
from analysis.report.model import AnalysisReport, MeasureResult, display_levels
from analysis.report.predictions import Prediction, evaluate_predictions
from analysis.report.significance import add_corrections
from analysis.robustness import bayes_factors, floor_ceiling, item_mixed_model, order_effects


def build_report(
    dataset: StudyDataset,
    *,
    predictions: Sequence[Any] | None = None,
    ci: CiKind = "ordinary",
    alpha: float = 0.05,
    confidence: float = 0.95,
    correction: str | None = None,
    robustness: bool = True,
) -> AnalysisReport:
    """Run every analysis of the report on ``dataset`` (within factors only: a dataset with
    between factors is refused, as its ANOVA would silently leave them out; see
    :mod:`analysis.design_report`).

    Parameters
    ----------
    dataset : StudyDataset
        The study's tables.
    predictions : sequence, optional
        Predictions as :class:`Prediction`, mappings or objects with ``id``, ``dv``, ``effect``,
        ``direction`` (and ``text``); the dataset's (its protocol's) by default. Data
        without a protocol (a CSV) have none: the report says no predictions were registered
        and every test in it is exploratory.
    ci : {"ordinary", "within"}
        Interval of the descriptives and figures (the paper shows ordinary 95% CIs).
    alpha : float
        Significance level of the tests and of "supported".
    confidence : float
        Level of the confidence intervals of means and differences (eta_p^2 has a 90% interval,
        the two-sided match of a test at alpha = .05).
    correction : {"holm", "bonferroni", "none"}, optional
        The corrected reading's method across the measures, per effect; the dataset's (its
        protocol's ``[analysis] correction``) by default.
    robustness : bool
        Compute the item-level mixed models, Bayes factors and order checks (the slow part).

    Returns
    -------
    AnalysisReport
        Participants dropped listwise are named in each measure's ``dropped`` and in the
        sentences, not warned about (call :func:`analysis.anova.rm_anova` for the warning).
    """
    if dataset.between:
        raise ValueError(
            f"the paper-style report has within factors only; this study has between factor(s) "
            f"{', '.join(dataset.between)}: use analysis.design_report (study-app analyze does)"
        )
    method = Correction(correction if correction is not None else dataset.correction)
    factors = {f: display_levels(levels) for f, levels in dataset.factors.items()}
    with collecting() as omitted:
        sessions = (
            attempt("the session order (for the order checks)", dataset.session_order, None)
            if robustness
            else None
        )
        results: list[MeasureResult] = []
        not_analysed: dict[str, str] = {}
        for measure in dataset.measures:
            with for_measure(dataset.measure_label(measure)):
                outcome = _measure_result(
                    dataset, measure, factors=factors, sessions=sessions, ci=ci,
                    alpha=alpha, confidence=confidence, robustness=robustness,
                )  # fmt: skip
            if isinstance(outcome, str):
                not_analysed[measure] = outcome
            else:
                results.append(outcome)
        if predictions is None:  # only a protocol registers predictions; no second copy here
            predictions = dataset.predictions or ()
        specs = [Prediction.coerce(p) for p in predictions]
        add_corrections(results, predicted={(spec.dv, spec.effect) for spec in specs})
        evaluated = evaluate_predictions(
            specs,
            results,
            dataset=dataset,
            alpha=alpha,
            correction=method,
            not_analysed=not_analysed,
        )
        reliability = attempt(
            "the reliability (Cronbach's alpha) of the subscales",
            lambda: alpha_by_subscale(dataset.items, scale_points=dataset.scale_points),
            pd.DataFrame(),
        )
    return AnalysisReport(
        dataset=dataset,
        measures=results,
        predictions=evaluated,
        reliability=reliability,
        ci=ci,
        alpha=alpha,
        confidence=confidence,
        display_factors=factors,
        correction=str(method),
        robustness=robustness,
        not_analysed=not_analysed,
        omitted=omitted,
    )


def _measure_result(
    dataset: StudyDataset,
    measure: str,
    *,
    factors: Mapping[str, Sequence[str]],
    sessions: pd.DataFrame | None,
    ci: CiKind,
    alpha: float,
    confidence: float,
    robustness: bool,
) -> MeasureResult | str:
    """Everything about one measure, or why it has no ANOVA. Only the ANOVA is required: each
    other quantity that fails is empty, with an omission recorded (:mod:`analysis.fail_soft`)."""
    within = list(factors)
    rows = dataset.scores_of(measure)
    complete, dropped = complete_cases(rows, dv="score", within=within, subject="participant")
    n_complete = int(complete["participant"].nunique())
    if n_complete < 2:  # no error variance can be estimated: say so instead of failing
        return f"fewer than two participants with every condition ({n_complete})"
    with warnings.catch_warnings():
        # The report names the dropped participants itself (sentences, results.json).
        warnings.simplefilter("ignore", IncompleteDataWarning)
        try:
            table = rm_anova(rows, dv="score", within=within, subject="participant", label=measure)
        except ValueError as exc:  # a design these data cannot fill
            return str(exc).removeprefix(f"{measure}: ")
    ordered = _order_cells(complete, factors)
    design: dict[str, Any] = {"dv": "score", "within": within, "subject": "participant"}
    empty = pd.DataFrame()
    contrasts = attempt(
        "the effects as mean differences with d_z",
        lambda: effect_contrasts(complete, **design, levels=dataset.factors, confidence=confidence),
        empty,
    )
    simple = (
        attempt(
            "the simple effects",
            lambda: simple_effects(
                complete, **design, levels=dataset.factors, confidence=confidence
            ),
            empty,
        )
        if len(within) == 2 or any(len(v) > 2 for v in factors.values())
        else empty
    )
    if any(len(v) > 2 for v in factors.values()):
        table, posthoc = attempt(
            "the Huynh-Feldt correction and the post-hoc pairs",
            lambda: _huynh_feldt_and_pairs(table, complete, factors),
            (table, empty),
        )
    else:
        posthoc = empty
    extra: dict[str, Any] = {}
    if robustness:
        extra = _robustness_checks(
            dataset, measure=measure, rows=rows, contrasts=contrasts, sessions=sessions
        )
    return MeasureResult(
        measure=measure,
        label=dataset.measure_label(measure),
        anova=table,
        descriptives=attempt(
            "the descriptives",
            lambda: describe_conditions(ordered, **design, ci=ci, confidence=confidence),
            empty,
        ),
        normality=attempt(
            "the normality checks",
            lambda: normality_checks(complete, **design, alpha=alpha),
            empty,
        ),
        outliers=attempt("the outlier check", lambda: outliers(complete, **design), empty),
        dropped=dropped,
        n=n_complete,
        contrasts=contrasts,
        simple_effects=simple,
        floor_ceiling=attempt(
            "the floor and ceiling check",
            lambda: floor_ceiling(ordered, within=within, scale_points=dataset.scale_points),
            empty,
        ),
        residuals=attempt(
            "the ANOVA residuals (Q-Q plot)",
            lambda: residuals(complete, **design),
            pd.Series(dtype=float),
        ),
        complete=ordered,
        posthoc=posthoc,
        **extra,
    )


def _robustness_checks(
    dataset: StudyDataset,
    *,
    measure: str,
    rows: pd.DataFrame,
    contrasts: pd.DataFrame,
    sessions: pd.DataFrame | None,
) -> dict[str, Any]:
    """The robustness checks of one measure; a check that cannot be computed on these data (too
    few participants for a mixed model or a sphericity test, say) gives its reason instead of
    taking the whole report down."""

    def mixed() -> pd.DataFrame:
        try:
            return item_mixed_model(
                dataset.items, measure=measure, factors=dataset.factors,
                scale_points=dataset.scale_points,
            )  # fmt: skip
        except Exception as exc:  # noqa: BLE001 - optional; the reason goes into the report
            table = pd.DataFrame()
            table.attrs["reason"] = f"the model cannot be fitted to these data ({exc})"
            record_omission("the item-level mixed model", f"{type(exc).__name__}: {exc}")
            return table

    def order() -> Mapping[str, Any]:
        if sessions is None:
            return {"available": False, "reason": "the session order is not known"}
        try:
            return order_effects(rows, sessions, measure=measure)
        except Exception as exc:  # noqa: BLE001 - optional; the reason goes into the report
            record_omission("the order check", f"{type(exc).__name__}: {exc}")
            return {"available": False, "reason": f"cannot be computed here ({exc})"}

    return {
        "bayes": attempt("the Bayes factors", lambda: bayes_factors(contrasts), pd.DataFrame()),
        "mixed": mixed(),
        "order": order(),
    }


def _order_cells(data: pd.DataFrame, factors: Mapping[str, Sequence[str]]) -> pd.DataFrame:
    keys = []
    for factor, levels in factors.items():
        keys.append(data[factor].astype(str).map({lv: i for i, lv in enumerate(levels)}))
    order = pd.concat(keys, axis=1).apply(tuple, axis=1)
    return data.assign(_order=order).sort_values("_order", kind="stable").drop(columns="_order")


def _huynh_feldt_and_pairs(
    table: pd.DataFrame, complete: pd.DataFrame, factors: Mapping[str, Sequence[str]]
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The ANOVA table with afex's Huynh-Feldt epsilon and p added (from the general ANOVA, which
    equals this one's F), and the marginal post-hoc pairs of the factors with > 2 levels."""
    from analysis.design_anova import anova_table
    from analysis.design_data import design_data
    from analysis.design_spec import AnalysisDesign
    from analysis.posthoc import posthoc_tables

    design = AnalysisDesign.of({f: list(v) for f, v in factors.items()})
    prepared = design_data(complete, design=design, dv="score", subject="participant")
    general = anova_table(prepared, dv="score").set_index("effect")
    table = table.copy()
    one_df = table["df1"].to_numpy() <= 1
    hf = general.reindex(table["effect"])
    table["eps_hf"] = np.where(one_df, 1.0, hf["eps_hf"].to_numpy(dtype=float))
    table["p_hf"] = np.where(one_df, table["p"], hf["p_hf"].to_numpy(dtype=float))
    return table, posthoc_tables(prepared)

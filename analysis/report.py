"""The analysis report: paper-style sentences, tables, figures, predictions, checks.

:func:`build_report` computes everything from a :class:`~analysis.dataset.StudyDataset`;
:func:`render_markdown` and :func:`render_html` write it out; :func:`write_report` puts
``report.md``, ``report.html``, ``results.json`` and ``figures/<measure>.png|svg`` in a folder.
:func:`report_html_fragment` gives the HTML body with inline SVG figures, for the dashboard.
"""

from __future__ import annotations

import base64
import contextlib
import functools
import hashlib
import html
import io
import json
import math
import re
import warnings
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from analysis import apa
from analysis.anova import ETA_CI_LEVEL, IncompleteDataWarning, complete_cases, rm_anova
from analysis.assumptions import normality_checks, outliers, residuals
from analysis.contrasts import effect_contrasts, simple_effects
from analysis.corrections import Correction, adjust_p
from analysis.dataset import StudyDataset, condition_label
from analysis.descriptives import CiKind, describe_conditions
from analysis.fail_soft import Omission, attempt, collecting, for_measure, record_omission
from analysis.reliability import alpha_by_subscale
from analysis.robustness import (
    FLOOR_CEILING_SHARE,
    bayes_factors,
    evidence_label,
    floor_ceiling,
    item_mixed_model,
    order_effects,
)

_DIRECTION = re.compile(
    r"^\s*(?:(?P<factor>[A-Za-z0-9_]+)\s+)?(?P<high>\S+)\s*(?P<op>[<>])\s*(?P<low>\S+)\s*$"
)


@dataclass(frozen=True)
class Prediction:
    """A directional prediction about one effect of one measure.

    ``direction`` names the level expected higher: ``"on > off"`` or ``"rotation on > off"``
    (``<`` works too). For an interaction only significance is checked.
    """

    id: str
    dv: str
    effect: str
    direction: str
    text: str = ""

    @classmethod
    def coerce(cls, value: Any) -> Prediction:
        """From a mapping or any object with ``id``, ``dv``, ``effect``, ``direction``."""
        if isinstance(value, Prediction):
            return value
        get = value.get if isinstance(value, Mapping) else lambda k, d=None: getattr(value, k, d)
        missing = [k for k in ("id", "dv", "effect", "direction") if get(k) in (None, "")]
        if missing:
            raise ValueError(f"prediction {value!r} lacks {', '.join(missing)}")
        return cls(
            id=str(get("id")),
            dv=str(get("dv")),
            effect=str(get("effect")),
            direction=str(get("direction")),
            text=str(get("text", "") or ""),
        )

    def expected_order(self) -> tuple[str, str]:
        """(level expected higher, level expected lower)."""
        match = _DIRECTION.match(self.direction)
        if match is None:
            raise ValueError(
                f"prediction {self.id}: direction {self.direction!r} is not like 'on > off'"
            )
        if match["factor"] is not None and match["factor"] != self.effect:
            raise ValueError(
                f"prediction {self.id}: direction names {match['factor']!r}, effect is "
                f"{self.effect!r}"
            )
        high, low = match["high"], match["low"]
        return (high, low) if match["op"] == ">" else (low, high)


# The paper's predictions (Sec. 5.1); "prefer" is measured by Godspeed likeability.
PAPER_PREDICTIONS = (
    Prediction(
        "P1",
        "warmth",
        "rotation",
        "rotation on > off",
        "Participants will rate as warmer a robot initiating body rotation compared to a robot "
        "without body rotation.",
    ),
    Prediction(
        "P2",
        "likeability",
        "rotation",
        "rotation on > off",
        "Participants will prefer a robot initiating body rotation compared to a robot without "
        "body rotation.",
    ),
    Prediction(
        "P3",
        "warmth",
        "slide",
        "slide on > off",
        "Participants will rate as warmer a robot sliding forward while crossing compared to a "
        "robot stopping.",
    ),
    Prediction(
        "P4",
        "likeability",
        "slide",
        "slide on > off",
        "Participants will prefer a robot sliding forward while crossing compared to a robot "
        "stopping.",
    ),
)


@dataclass(frozen=True, eq=False)
class MeasureResult:
    """Everything the report says about one measure."""

    measure: str
    label: str
    anova: pd.DataFrame
    descriptives: pd.DataFrame
    normality: pd.DataFrame
    outliers: pd.DataFrame
    dropped: Mapping[str, list[str]]
    n: int
    contrasts: pd.DataFrame = field(default_factory=pd.DataFrame)
    simple_effects: pd.DataFrame = field(default_factory=pd.DataFrame)
    floor_ceiling: pd.DataFrame = field(default_factory=pd.DataFrame)
    residuals: pd.Series = field(default_factory=lambda: pd.Series(dtype=float))
    complete: pd.DataFrame = field(default_factory=pd.DataFrame)
    bayes: pd.DataFrame = field(default_factory=pd.DataFrame)
    mixed: pd.DataFrame = field(default_factory=pd.DataFrame)
    order: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class AnalysisReport:
    """The computed report, before rendering.

    ``correction`` is the method of the corrected reading (each ANOVA table carries both
    ``p_holm`` and ``p_bonferroni``); ``robustness`` says whether the mixed models, Bayes
    factors and order checks were computed. ``not_analysed``: measure -> why it has no ANOVA
    (fewer than two participants with every condition, say); such a measure is not in
    ``measures`` and its predictions are "not tested" with that reason.
    """

    dataset: StudyDataset
    measures: list[MeasureResult]
    predictions: pd.DataFrame
    reliability: pd.DataFrame
    ci: str
    alpha: float
    confidence: float
    display_factors: dict[str, tuple[str, ...]] = field(default_factory=dict)
    correction: str = "holm"
    robustness: bool = True
    not_analysed: dict[str, str] = field(default_factory=dict)
    omitted: list[Omission] = field(default_factory=list)

    def anova_table(self) -> pd.DataFrame:
        """Every measure's ANOVA stacked, with a leading ``measure`` column."""
        return pd.concat(
            [m.anova.assign(measure=m.measure) for m in self.measures], ignore_index=True
        )[["measure", *self.measures[0].anova.columns]]

    def to_json_dict(self) -> dict[str, Any]:
        """The report's numbers at full precision (NaN as null)."""
        return _clean_json(
            {
                "protocol_name": self.dataset.protocol_name,
                "protocol_hash": self.dataset.protocol_hash,
                "source": self.dataset.source,
                "ci": self.ci,
                "alpha": self.alpha,
                "correction": self.correction,
                "excluded": self.dataset.excluded.astype(object).to_dict("records"),
                "measures": {
                    m.measure: {
                        "label": m.label,
                        "n": m.n,
                        "dropped_participants": dict(m.dropped),
                        "anova": m.anova.to_dict("records"),
                        "contrasts": m.contrasts.to_dict("records"),
                        "simple_effects": m.simple_effects.to_dict("records"),
                        "descriptives": m.descriptives.to_dict("records"),
                        "normality": m.normality.to_dict("records"),
                        "outliers": m.outliers.to_dict("records"),
                        "floor_ceiling": m.floor_ceiling.to_dict("records"),
                        "bayes_factors": m.bayes.to_dict("records"),
                        "mixed_model": {
                            "effects": m.mixed.to_dict("records"),
                            "variance_components": m.mixed.attrs.get("variance_components", {}),
                            "converged": m.mixed.attrs.get("converged"),
                        },
                        "order": dict(m.order),
                        "constant_responders": constant_responders(m),
                    }
                    for m in self.measures
                },
                "not_analysed": dict(self.not_analysed),
                "omitted": [
                    {
                        "measure": o.measure,
                        "quantity": o.quantity,
                        "reason": o.reason,
                        "sentence": o.sentence(),
                    }
                    for o in self.omitted
                ],  # fmt: skip
                "predictions": self.predictions.to_dict("records"),
                "reliability": self.reliability.to_dict("records"),
            }
        )


def _clean_json(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _clean_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean_json(v) for v in value]
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def display_levels(levels: Sequence[str]) -> tuple[str, ...]:
    """Levels in display order: ``off`` before ``on`` (the baseline first), others as given."""
    levels = tuple(levels)
    if set(levels) == {"on", "off"}:
        return ("off", "on")
    return levels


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
    """Run every analysis of the report on ``dataset``.

    Parameters
    ----------
    dataset : StudyDataset
        The study's tables.
    predictions : sequence, optional
        Predictions as :class:`Prediction`, mappings or objects with ``id``, ``dv``, ``effect``,
        ``direction`` (and ``text``); the dataset's (its protocol's) by default, else the
        paper's P1-P4.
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
        if predictions is None:
            predictions = (
                dataset.predictions if dataset.predictions is not None else PAPER_PREDICTIONS
            )
        specs = [Prediction.coerce(p) for p in predictions]
        _add_corrections(results, predicted={(spec.dv, spec.effect) for spec in specs})
        evaluated = _evaluate_predictions(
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


def _add_corrections(
    results: Sequence[MeasureResult], *, predicted: set[tuple[str, str]] | None = None
) -> None:
    """``p_holm`` and ``p_bonferroni`` per effect across the measures (the p used: corrected
    for sphericity where the report uses that one).

    The family of an effect is the measures the protocol's predictions test it on
    (``predicted``: (measure, effect) pairs), so a CSV's extra columns do not dilute the
    confirmatory tests; the other measures of that effect (exploratory) form a family of their
    own. Without predictions for an effect, every measure is in its one family."""
    predicted = predicted or set()
    effects = list(dict.fromkeys(e for r in results for e in r.anova["effect"]))
    for result in results:
        result.anova["p_holm"] = float("nan")
        result.anova["p_bonferroni"] = float("nan")
    for effect in effects:
        families: dict[bool, list[tuple[MeasureResult, Any, float]]] = {True: [], False: []}
        for result in results:
            index = result.anova.index[result.anova["effect"] == effect]
            if len(index):
                confirmatory = (result.measure, effect) in predicted
                families[confirmatory].append(
                    (result, index[0], _p_used(result.anova.loc[index[0]]))
                )
        for members in families.values():
            ps = [p for _, _, p in members]
            for name in ("holm", "bonferroni"):
                for (result, index, _), adjusted in zip(members, adjust_p(ps, name), strict=True):
                    result.anova.loc[index, f"p_{name}"] = float(adjusted)


def p_corrected(row: Mapping[str, Any] | pd.Series, correction: str) -> float:
    """The corrected p of an ANOVA row (the uncorrected one for ``"none"``)."""
    if correction == Correction.NONE:
        return _p_used(pd.Series(dict(row)))
    return float(row[f"p_{correction}"])


def _order_cells(data: pd.DataFrame, factors: Mapping[str, Sequence[str]]) -> pd.DataFrame:
    keys = []
    for factor, levels in factors.items():
        keys.append(data[factor].astype(str).map({lv: i for i, lv in enumerate(levels)}))
    order = pd.concat(keys, axis=1).apply(tuple, axis=1)
    return data.assign(_order=order).sort_values("_order", kind="stable").drop(columns="_order")


PREDICTION_COLUMNS = (
    "id", "dv", "effect", "direction", "text", "status", "supported", "evidence",
    "F", "df1", "df2", "p", "eta_p2", "correction", "p_corrected", "status_corrected",
    "supported_corrected",
)  # fmt: skip


def _reading(significant: bool, direction_ok: bool) -> tuple[bool, str]:
    supported = significant and direction_ok
    if supported:
        return True, "significant, in the predicted direction"
    if significant:
        return False, "significant, but opposite to the predicted direction"
    return False, "not significant"


def _evaluate_predictions(
    specs: Sequence[Prediction],
    results: Sequence[MeasureResult],
    *,
    dataset: StudyDataset,
    alpha: float,
    correction: Correction = Correction.HOLM,
    not_analysed: Mapping[str, str] | None = None,
) -> pd.DataFrame:
    """Each prediction's uncorrected reading (``status``, the paper's) and its reading with p
    corrected across the measures (``status_corrected``)."""
    not_analysed = not_analysed or {}
    by_measure = {r.measure: r for r in results}
    rows = []
    for spec in specs:
        row: dict[str, Any] = {
            "id": spec.id,
            "dv": spec.dv,
            "effect": spec.effect,
            "direction": spec.direction,
            "text": spec.text,
            "correction": str(correction),
        }
        result = by_measure.get(spec.dv)
        effect_rows = (
            None if result is None else result.anova[result.anova["effect"] == spec.effect]
        )
        if effect_rows is None or effect_rows.empty:
            rows.append(
                {
                    **row,
                    "status": "not tested",
                    "supported": None,
                    "evidence": (
                        f"{spec.dv} not analysed: {not_analysed[spec.dv]}"
                        if spec.dv in not_analysed
                        else f"no {spec.dv!r} scores"
                        if result is None
                        else f"no effect {spec.effect!r}"
                    ),
                    "status_corrected": "not tested",
                    "supported_corrected": None,
                }
            )
            continue
        test = effect_rows.iloc[0]
        numbers = {
            "F": float(test["F"]),
            "df1": float(test["df1"]),
            "df2": float(test["df2"]),
            "p": float(test["p"]),
            "eta_p2": float(test["eta_p2"]),
        }
        if bool(test.get("undefined", False)):
            text = apa.format_f_test(test["F"], test["df1"], test["df2"], test["p"])
            rows.append(
                {
                    **row,
                    **numbers,
                    "status": "undefined",
                    "supported": None,
                    "evidence": f"{text}: every participant shows the same difference, so "
                    "there is no test",
                    "status_corrected": "undefined",
                    "supported_corrected": None,
                    "p_corrected": None,
                }
            )
            continue
        corrected = p_corrected(test, correction)
        correction_name = None if correction is Correction.NONE else f"p_{correction}"
        test_text = apa.format_f_test(
            test["F"], test["df1"], test["df2"], _p_used(test), eta_p2=test["eta_p2"],
            alpha=alpha,
            p_corrected=(correction_name, corrected) if correction_name else None,
        )  # fmt: skip
        direction_ok = True
        means_text = ""
        if ":" not in spec.effect:
            high, low = spec.expected_order()
            scores = dataset.scores_of(spec.dv)
            complete, _ = complete_cases(
                scores, dv="score", within=dataset.factor_names, subject="participant"
            )
            marginal = complete.groupby(complete[spec.effect].astype(str))["score"].mean()
            if high not in marginal.index or low not in marginal.index:
                raise ValueError(
                    f"prediction {spec.id}: levels {high!r}/{low!r} are not levels of "
                    f"{spec.effect!r} ({list(marginal.index)})"
                )
            direction_ok = bool(marginal[high] > marginal[low])
            relation = ">" if marginal[high] > marginal[low] else "<="
            means_text = (
                f"; {spec.effect} {high} M = {apa.format_number(marginal[high])} {relation} "
                f"{low} M = {apa.format_number(marginal[low])}"
            )
        supported, reason = _reading(_p_used(test) < alpha, direction_ok)
        supported_corrected, reason_corrected = _reading(corrected < alpha, direction_ok)
        evidence = f"{test_text}{means_text} ({reason}"
        if correction is not Correction.NONE:
            evidence += f"; after {_CORRECTION_NAMES[correction]}: {reason_corrected}"
        rows.append(
            {
                **row,
                **numbers,
                "status": "supported" if supported else "not supported",
                "supported": supported,
                "evidence": evidence + ")",
                "p_corrected": corrected,
                "status_corrected": "supported" if supported_corrected else "not supported",
                "supported_corrected": supported_corrected,
            }
        )
    return pd.DataFrame(rows, columns=list(PREDICTION_COLUMNS))


_CORRECTION_NAMES = {
    Correction.HOLM: "Holm's correction",
    Correction.BONFERRONI: "Bonferroni's correction",
    Correction.NONE: "no correction",
}


# ----------------------------------------------------------------------------- sentences


def _tuples(table: pd.DataFrame) -> Iterator[Any]:
    """``table.itertuples()`` with rows typed Any (their columns are known by name only)."""
    return iter(table.itertuples())


def _effect_phrase(effect: str) -> str:
    return " x ".join(effect.split(":"))


def _test_text(
    row: pd.Series, *, markup: apa.Markup, alpha: float, correction: str | None = None
) -> str:
    """The test of one effect, Greenhouse-Geisser corrected when sphericity is violated; with
    the 90% CI of eta_p^2 and, given a ``correction``, the p corrected across the measures."""
    corrected = None
    if correction not in (None, Correction.NONE) and f"p_{correction}" in row:
        corrected = (f"p_{correction}", float(row[f"p_{correction}"]))
    interval = None
    if "eta_p2_ci_low" in row and math.isfinite(row["eta_p2_ci_low"]):
        interval = (float(row["eta_p2_ci_low"]), float(row["eta_p2_ci_high"]))
    common = {
        "eta_p2": row["eta_p2"], "markup": markup, "alpha": alpha, "eta_p2_ci": interval,
        "ci_level": ETA_CI_LEVEL, "p_corrected": corrected,
    }  # fmt: skip
    if "eps_gg" in row and row["df1"] > 1 and not bool(row["sphericity"]):
        text = apa.format_f_test(row["F"], row["df1_gg"], row["df2_gg"], row["p_gg"], **common)
        epsilon = apa.format_number(row["eps_gg"], decimals=3, leading_zero=False)
        return f"{text}, Greenhouse-Geisser corrected, epsilon = {epsilon}"
    return apa.format_f_test(row["F"], row["df1"], row["df2"], row["p"], **common)


def _p_decision(row: pd.Series, correction: str | None) -> float:
    """The p that decides "significant": corrected across the measures where the report
    corrects (``p_holm`` by default), else the one :func:`_p_used` gives."""
    if correction not in (None, Correction.NONE) and f"p_{correction}" in row:
        value = float(row[f"p_{correction}"])
        if math.isfinite(value):
            return value
    return _p_used(row)


def _interaction_significant(
    result: MeasureResult, *, alpha: float, correction: str | None = None
) -> bool:
    interactions = result.anova[result.anova["effect"].str.contains(":")]
    return any(_p_decision(r, correction) < alpha for _, r in interactions.iterrows())


def _p_used(row: pd.Series) -> float:
    if "eps_gg" in row and row["df1"] > 1 and not bool(row["sphericity"]):
        return float(row["p_gg"])
    return float(row["p"])


def result_sentences(
    result: MeasureResult,
    *,
    markup: apa.Markup = "text",
    alpha: float = 0.05,
    correction: str | None = None,
) -> str:
    """The paper-style paragraph of one measure's ANOVA.

    Example: "Repeated-measures ANOVA of warmth shows a significant effect of rotation
    (F(1,22) = 32.76, p < .001, eta_p^2 = .598, 90% CI [.359, .737]) and of slide (...). The
    interaction rotation x slide is not significant (F(1,22) = 0.74, p = .398, ...)." With a
    ``correction`` ("holm", "bonferroni") each test also gives its p corrected across the
    measures. An effect without error variance is said to have no test.
    """
    significant: list[tuple[str, str, str]] = []
    other: list[tuple[str, str, str]] = []
    undefined: list[str] = []
    for _, row in result.anova.iterrows():
        phrase = _effect_phrase(row["effect"])
        if bool(row.get("undefined", False)):
            undefined.append(phrase)
            continue
        entry = (
            row["effect"],
            phrase,
            _test_text(row, markup=markup, alpha=alpha, correction=correction),
        )
        (significant if _p_decision(row, correction) < alpha else other).append(entry)
    # "Warmth (RoSAS)" -> "warmth (RoSAS)": lower the sentence's noun, keep the acronym.
    name = result.label[:1].lower() + result.label[1:]
    sentences = []
    main_sig = [e for e in significant if ":" not in e[0]]
    inter_sig = [e for e in significant if ":" in e[0]]
    main_other = [e for e in other if ":" not in e[0]]
    inter_other = [e for e in other if ":" in e[0]]
    if main_sig:
        parts = [f"{phrase} ({test})" for _, phrase, test in main_sig]
        sentences.append(
            f"Repeated-measures ANOVA of {name} shows a significant effect of "
            + _join([parts[0]] + [f"of {p}" for p in parts[1:]])
            + "."
        )
        if main_other:
            parts = [f"{phrase} ({test})" for _, phrase, test in main_other]
            sentences.append("No significant effect was observed for " + _join(parts) + ".")
    elif main_other:
        parts = [f"{phrase} ({test})" for _, phrase, test in main_other]
        sentences.append(
            f"Repeated-measures ANOVA of {name} shows no significant effect of "
            + _join([parts[0]] + [f"of {p}" for p in parts[1:]], last=" or ")
            + "."
        )
    for _, phrase, test in inter_sig:
        sentences.append(f"The interaction {phrase} is significant ({test}).")
    for _, phrase, test in inter_other:
        sentences.append(f"The interaction {phrase} is not significant ({test}).")
    if undefined:
        verb = "has" if len(undefined) == 1 else "have"
        sentences.append(
            f"{_join(undefined).capitalize()} {verb} no test: the error variance is zero "
            "(every participant shows the same difference), so F, p and eta_p^2 are undefined."
        )
    if result.dropped:
        sentences.append(
            f"{len(result.dropped)} participant(s) with missing cells were left out "
            f"(listwise): {', '.join(result.dropped)}."
        )
    return " ".join(sentences)


def contrast_sentence(
    result: MeasureResult, *, markup: apa.Markup = "text", confidence: float = 0.95
) -> str:
    """The effects as raw mean differences with CIs and d_z: "In scale points (95% CI): rotation
    on - off M_diff = 0.88 [0.56, 1.19], d_z = 1.19 [0.65, 1.72]; ..."."""
    if result.contrasts.empty:
        return ""
    diff, dz = apa.symbol("M_diff", markup), apa.symbol("d_z", markup)
    parts = []
    for row in _tuples(result.contrasts):
        text = (
            f"{_effect_phrase(row.effect)} {row.contrast if ':' not in row.effect else ''}".strip()
            + f" {diff} = {apa.format_number(row.mean_diff)} "
            f"[{apa.format_number(row.ci_low)}, {apa.format_number(row.ci_high)}]"
        )
        if math.isfinite(row.d_z):
            text += (
                f", {dz} = {apa.format_number(row.d_z)} "
                f"[{apa.format_number(row.d_z_ci_low)}, {apa.format_number(row.d_z_ci_high)}]"
            )
        parts.append(text)
    level = round(confidence * 100)
    return f"As mean differences in scale points ({level}% CI): " + "; ".join(parts) + "."


def simple_effects_sentence(
    result: MeasureResult,
    *,
    markup: apa.Markup = "text",
    alpha: float = 0.05,
    correction: str | None = None,
) -> str:
    """Simple effects, said when an interaction is significant - after the report's correction
    across the measures, given a ``correction`` - (else empty)."""
    if result.simple_effects.empty:
        return ""
    if not _interaction_significant(result, alpha=alpha, correction=correction):
        return ""
    diff = apa.symbol("M_diff", markup)
    parts = []
    for row in _tuples(result.simple_effects):
        at = ", ".join(f"{f} {lv}" for f, lv in row.at.items())
        text = (
            f"{row.effect} {row.contrast}{' with ' + at if at else ''}: "
            f"{diff} = {apa.format_number(row.mean_diff)}, "
            + apa.format_t_test(row.t, row.df, row.p, markup=markup, alpha=alpha)
        )
        if row.p_holm != row.p and math.isfinite(row.p_holm):
            text += (
                f", {apa.symbol('p_holm', markup)} {apa.format_p_value(row.p_holm, markup=markup)}"
            )
        parts.append(text)
    return (
        "The interaction is significant; simple effects (paired t tests): " + "; ".join(parts) + "."
    )


def _join(parts: Sequence[str], *, last: str = " and ") -> str:
    if len(parts) <= 1:
        return "".join(parts)
    return ", ".join(parts[:-1]) + last + parts[-1]


def predictions_sentence(predictions: pd.DataFrame, *, corrected: bool = False) -> str:
    """E.g. "Predictions P1, P2 and P3 are supported; P4 is not supported."

    ``corrected`` reads ``status_corrected`` (p corrected across the measures) instead.
    """
    column = "status_corrected" if corrected else "status"
    if column not in predictions:
        column = "status"
    supported = list(predictions.loc[predictions[column] == "supported", "id"])
    rejected = list(predictions.loc[predictions[column] == "not supported", "id"])
    untested = list(predictions.loc[predictions[column] == "not tested", "id"])
    undefined = list(predictions.loc[predictions[column] == "undefined", "id"])
    parts = []
    if supported:
        verb = "is" if len(supported) == 1 else "are"
        parts.append(f"{_plural('Prediction', supported)} {_join(supported)} {verb} supported")
    if rejected:
        verb = "is" if len(rejected) == 1 else "are"
        parts.append(f"{_join(rejected)} {verb} not supported")
    if untested:
        verb = "was" if len(untested) == 1 else "were"
        parts.append(f"{_join(untested)} {verb} not tested (no data)")
    if undefined:
        verb = "has" if len(undefined) == 1 else "have"
        parts.append(f"{_join(undefined)} {verb} no test (zero error variance)")
    return ("; ".join(parts) + ".") if parts else "No predictions."


def predictions_readings(report: AnalysisReport) -> list[str]:
    """The uncorrected (the paper's) and the corrected reading of the predictions, as
    sentences, saying which correction the protocol chose."""
    table = report.predictions
    if table.empty:
        return ["No predictions."]
    n_measures = len(report.measures)
    lines = [f"Uncorrected, as the paper reads them: {predictions_sentence(table)}"]
    if report.correction == Correction.NONE:
        lines.append("No correction across the measures (the protocol's choice).")
    else:
        name = _CORRECTION_NAMES[Correction(report.correction)]
        across = (
            f"across the {n_measures} measures, per effect"
            if n_measures != 1
            else "across the measures (only one analysed, so p is unchanged)"
        )
        if n_measures == 0:
            across = "across the measures (none analysed)"
        lines.append(
            f"With {name} {across} (the protocol's choice): "
            f"{predictions_sentence(table, corrected=True)}"
        )
    return lines


def _plural(word: str, items: Sequence[str]) -> str:
    return word + ("s" if len(items) > 1 else "")


# ----------------------------------------------------------------------------- figures


def make_figures(report: AnalysisReport) -> dict[str, Any]:
    """One condition-means figure per measure (matplotlib Figures), with each participant's
    scores drawn under the means; a figure that cannot be drawn is left out with an omission
    (:mod:`analysis.fail_soft`)."""
    from analysis.plots import plot_condition_means

    figures = {}
    points = report.dataset.scale_points
    for result in report.measures:
        table = result.descriptives

        def draw(table: pd.DataFrame = table, result: MeasureResult = result) -> Any:
            on_scale = bool(table["ci_low"].min() >= 1 and table["ci_high"].max() <= points)
            return plot_condition_means(
                table,
                factors=report.display_factors,
                title=result.label,
                # The answer scale when the scores are on it, else let matplotlib choose.
                y_label=f"Mean rating (1-{points})" if on_scale else "Mean",
                y_range=(1, points) if on_scale else None,
                points=result.complete if not result.complete.empty else None,
            )

        with for_measure(result.label):
            figure = attempt("the figure of the condition means", draw, None)
        if figure is not None:
            figures[result.measure] = figure
    return figures


def make_qq_figures(report: AnalysisReport) -> dict[str, Any]:
    """A normal Q-Q plot of each measure's ANOVA residuals (left out, with an omission, where
    it cannot be drawn)."""
    from analysis.plots import plot_qq

    figures = {}
    for result in report.measures:
        if result.residuals.empty:
            continue
        with for_measure(result.label):
            figure = attempt(
                "the Q-Q plot of the residuals",
                functools.partial(
                    plot_qq, result.residuals.to_numpy(), title=f"{result.label}: residuals"
                ),
                None,
            )
        if figure is not None:
            figures[result.measure] = figure
    return figures


@contextlib.contextmanager
def _omissions_into(report: AnalysisReport) -> Iterator[None]:
    """Omissions of the block (figures drawn after :func:`build_report`) join the report's."""
    with collecting() as omitted:
        yield
    report.omitted.extend(o for o in omitted if o not in report.omitted)


def figure_stem(measure: str) -> str:
    """File name (without suffix) of a measure's figure: ASCII letters, digits, ``_`` and ``-``;
    a name that needed changing (Japanese, spaces, punctuation) gets a short hash of itself, so
    two measures never share a file ("温かさ" and "好感度" were both "_").

    Examples
    --------
    >>> figure_stem("warmth"), figure_stem("my score (1-7)")
    ('warmth', 'my_score_1-7-574993')
    """
    slug = re.sub(r"[^A-Za-z0-9_-]+", "_", measure).strip("_")
    if slug == measure:
        return measure
    digest = hashlib.sha256(measure.encode()).hexdigest()[:6]
    return f"{slug or 'measure'}-{digest}"


def _svg_text(figure: Any) -> str:
    buffer = io.StringIO()
    figure.savefig(buffer, format="svg")
    text = buffer.getvalue()
    return text[text.index("<svg") :]


# ----------------------------------------------------------------------------- tables

# Column headers with Greek letters: plain-text name -> (Markdown, HTML).
_HEADERS = {
    "eta_p^2": ("η²p", "<i>η</i><sup>2</sup><sub>p</sub>"),
    "eta_p^2 [90% CI]": ("η²p [90% CI]", "<i>η</i><sup>2</sup><sub>p</sub> [90% CI]"),
    "eta_G^2": ("η²G", "<i>η</i><sup>2</sup><sub>G</sub>"),
    "omega_p^2": ("ω²p", "<i>ω</i><sup>2</sup><sub>p</sub>"),
    "d_z": ("dz", "<i>d</i><sub>z</sub>"),
    "d_z [95% CI]": ("dz [95% CI]", "<i>d</i><sub>z</sub> [95% CI]"),
    "p": ("p", "<i>p</i>"),
    "F": ("F", "<i>F</i>"),
    "t": ("t", "<i>t</i>"),
    "z": ("z", "<i>z</i>"),
    "M": ("M", "<i>M</i>"),
    "SD": ("SD", "<i>SD</i>"),
    "SE": ("SE", "<i>SE</i>"),
    "n": ("n", "<i>n</i>"),
    "W": ("W", "<i>W</i>"),
    "M_diff": ("Mdiff", "<i>M</i><sub>diff</sub>"),
    "p_Holm": ("p (Holm)", "<i>p</i><sub>Holm</sub>"),
    "p_Bonferroni": ("p (Bonferroni)", "<i>p</i><sub>Bonferroni</sub>"),
    "BF10": ("BF10", "BF<sub>10</sub>"),
    "BF01": ("BF01", "BF<sub>01</sub>"),
    "alpha": ("α", "<i>α</i>"),
    "omega": ("ω", "<i>ω</i>"),
    "Mauchly W": ("Mauchly W", "Mauchly <i>W</i>"),
    "p (Mauchly)": ("p (Mauchly)", "<i>p</i> (Mauchly)"),
    "GG epsilon": ("GG epsilon", "GG <i>ε</i>"),
    "p (GG)": ("p (GG)", "<i>p</i> (GG)"),
}


def _header(name: str, markup: str) -> str:
    if name not in _HEADERS or markup == "text":
        return html.escape(name) if markup == "html" else name
    md, tag = _HEADERS[name]
    return tag if markup == "html" else md


def _p_cell(value: float, alpha: float) -> str:
    return apa.format_p_value(value, alpha=alpha).removeprefix("= ")


def _es_cell(value: float) -> str:
    return apa.format_effect_size(value).removeprefix("= ")


def _prop(value: float) -> str:
    if value == 0:  # a bound at the edge of the parameter space is exactly 0, not ".000"
        return "0"
    return apa.format_number(value, decimals=3, leading_zero=False)


def _shows_simple_effects(
    result: MeasureResult, report: AnalysisReport, corrected: str | None
) -> bool:
    """Simple effects follow up a significant interaction (after the report's correction);
    a design without an interaction (one factor of three levels) shows its pairs always."""
    if result.simple_effects.empty:
        return False
    if not result.anova["effect"].str.contains(":").any():
        return True
    return _interaction_significant(
        result, alpha=report.alpha, correction=report.correction if corrected else None
    )


def _no_simple_effects_text(report: AnalysisReport, corrected: str | None) -> str:
    after = f" after {_CORRECTION_NAMES[Correction(report.correction)]}" if corrected else ""
    return (
        f"Simple effects are not examined: the interaction is not significant{after} (they "
        "are in results.json for readers who want them)."
    )


def _correction_column(report: AnalysisReport) -> str | None:
    if report.correction == Correction.NONE or len(report.measures) < 2:
        return None
    return f"p_{report.correction}"


def _anova_rows(
    result: MeasureResult, *, alpha: float, corrected: str | None = None
) -> list[list[str]]:
    rows = []
    has_gg = "eps_gg" in result.anova.columns
    for _, row in result.anova.iterrows():
        undefined = bool(row.get("undefined", False))
        interval = (
            f"{_es_cell(row['eta_p2'])} [{_prop(row['eta_p2_ci_low'])}, "
            f"{_prop(row['eta_p2_ci_high'])}]"
            if not undefined and "eta_p2_ci_low" in row
            else "n/a"
        )
        cells = [
            _effect_phrase(row["effect"]),
            f"{apa.format_df(row['df1'])}, {apa.format_df(row['df2'])}",
            "undefined" if undefined else apa.format_number(row["F"]),
            "n/a" if undefined else _p_cell(row["p"], alpha),
        ]
        if corrected is not None:
            cells.append("n/a" if undefined else _p_cell(row[corrected], alpha))
        cells += [
            interval,
            "n/a" if undefined else _es_cell(row.get("omega_p2", float("nan"))),
            _es_cell(row["eta_g2"]),
        ]
        if has_gg:
            one_df = row["df1"] <= 1
            cells += [
                ""
                if one_df
                else apa.format_number(row["W_mauchly"], decimals=3, leading_zero=False),
                "" if one_df else apa.format_p_value(row["p_mauchly"]).removeprefix("= "),
                "" if one_df else apa.format_number(row["eps_gg"], decimals=3, leading_zero=False),
                "" if one_df else _p_cell(row["p_gg"], alpha),
            ]
        rows.append(cells)
    return rows


def _anova_header(result: MeasureResult, corrected: str | None = None) -> list[str]:
    header = ["effect", "df", "F", "p"]
    if corrected is not None:
        header.append("p_Holm" if corrected == "p_holm" else "p_Bonferroni")
    header += ["eta_p^2 [90% CI]", "omega_p^2", "eta_G^2"]
    if "eps_gg" in result.anova.columns:
        header += ["Mauchly W", "p (Mauchly)", "GG epsilon", "p (GG)"]
    return header


def _interval(low: float, high: float) -> str:
    return f"[{apa.format_number(low)}, {apa.format_number(high)}]"


def _contrast_rows(result: MeasureResult, *, alpha: float) -> list[list[str]]:
    return [
        [
            _effect_phrase(row.effect),
            row.contrast,
            apa.format_number(row.mean_diff),
            _interval(row.ci_low, row.ci_high),
            apa.format_number(row.t) if math.isfinite(row.t) else "undefined",
            apa.format_df(row.df),
            _p_cell(row.p, alpha) if math.isfinite(row.p) else "n/a",
            f"{apa.format_number(row.d_z)} {_interval(row.d_z_ci_low, row.d_z_ci_high)}"
            if math.isfinite(row.d_z)
            else "n/a",
        ]
        for row in _tuples(result.contrasts)
    ]


_CONTRAST_HEADER = ["effect", "contrast", "M_diff", "95% CI", "t", "df", "p", "d_z [95% CI]"]


def _simple_rows(result: MeasureResult, *, alpha: float) -> list[list[str]]:
    return [
        [
            row.effect,
            ", ".join(f"{f} {lv}" for f, lv in row.at.items()) or "-",
            row.contrast,
            apa.format_number(row.mean_diff),
            _interval(row.ci_low, row.ci_high),
            apa.format_number(row.t) if math.isfinite(row.t) else "undefined",
            apa.format_df(row.df),
            _p_cell(row.p, alpha) if math.isfinite(row.p) else "n/a",
            _p_cell(row.p_holm, alpha) if math.isfinite(row.p_holm) else "n/a",
            apa.format_number(row.d_z),
        ]
        for row in _tuples(result.simple_effects)
    ]


_SIMPLE_HEADER = [
    "effect", "at", "contrast", "M_diff", "95% CI", "t", "df", "p (uncorrected)",
    "p_Holm (within family)", "d_z",
]  # fmt: skip


def _descriptive_rows(
    result: MeasureResult, factors: Sequence[str], confidence: float
) -> list[list[str]]:
    rows = []
    for _, row in result.descriptives.iterrows():
        rows.append(
            [
                condition_label({f: str(row[f]) for f in factors}),
                str(int(row["n"])),
                apa.format_number(row["mean"]),
                apa.format_number(row["sd"]),
                f"[{apa.format_number(row['ci_low'])}, {apa.format_number(row['ci_high'])}]",
            ]
        )
    return rows


def _descriptive_header(confidence: float, ci: str) -> list[str]:
    kind = "within-subject " if ci == "within" else ""
    return ["condition", "n", "M", "SD", f"{round(confidence * 100)}% {kind}CI"]


# "departure detected", not "normal": a non-significant Shapiro-Wilk does not show normality.
_NORMALITY_HEADER = ["Shapiro-Wilk on", "n", "W", "p", "departure from normality detected"]


def _normality_rows(result: MeasureResult) -> list[list[str]]:
    return [
        [
            str(row["target"]).replace(":", " x "),
            str(int(row["n"])),
            apa.format_number(row["W"], decimals=3, leading_zero=False),
            apa.format_p_value(row["p"]).removeprefix("= "),
            "not detected" if row["normal"] else "yes",
        ]
        for _, row in result.normality.iterrows()
    ]


def _reliability_rows(reliability: pd.DataFrame) -> list[list[str]]:
    return [
        [
            str(row["instrument"]),
            str(row["subscale"]),
            str(row["condition"]),
            str(int(row["n_items"])),
            str(int(row["n_rows"])),
            apa.format_number(row["alpha"], decimals=2, leading_zero=False),
            f"[{apa.format_number(row['ci_low'], decimals=2, leading_zero=False)}, "
            f"{apa.format_number(row['ci_high'], decimals=2, leading_zero=False)}]",
            apa.format_number(row.get("omega", float("nan")), decimals=2, leading_zero=False),
        ]
        for _, row in reliability.iterrows()
    ]


_RELIABILITY_HEADER = [
    "instrument", "subscale", "condition", "items", "responses", "alpha", "95% CI", "omega",
]  # fmt: skip


def _floor_rows(result: MeasureResult, factors: Sequence[str]) -> list[list[str]]:
    return [
        [
            condition_label({f: str(getattr(row, f)) for f in factors}),
            str(int(row.n)),
            f"{100 * row.floor_share:.0f}%",
            f"{100 * row.ceiling_share:.0f}%",
            row.flag or "-",
        ]
        for row in _tuples(result.floor_ceiling)
    ]


_FLOOR_HEADER = ["condition", "n", "at 1 (floor)", "at the top (ceiling)", "flag"]


def _mixed_rows(result: MeasureResult, *, alpha: float) -> list[list[str]]:
    return [
        [
            _effect_phrase(row.effect),
            apa.format_number(row.estimate),
            apa.format_number(row.se, decimals=3),
            apa.format_number(row.t),
            apa.format_number(row.df) if math.isfinite(row.df) else "n/a (z)",
            _p_cell(row.p, alpha),
            _interval(row.ci_low, row.ci_high),
        ]
        for row in _tuples(result.mixed)
    ]


_MIXED_HEADER = ["effect", "estimate (on - off)", "SE", "t", "df (Satterthwaite)", "p", "95% CI"]


def _bayes_rows(result: MeasureResult) -> list[list[str]]:
    return [
        [
            _effect_phrase(row.effect),
            apa.format_bayes_factor(row.bf10),
            apa.format_bayes_factor(row.bf01),
            evidence_label(row.bf10),
        ]
        for row in _tuples(result.bayes)
    ]


_BAYES_HEADER = ["effect", "BF10", "BF01", "evidence"]


def _outlier_text(result: MeasureResult, factors: Sequence[str]) -> str:
    if result.outliers.empty:
        return "No score outside 1.5 IQR of its condition's quartiles."
    parts = []
    for _, row in result.outliers.iterrows():
        where = condition_label({f: str(row[f]) for f in factors})
        kind = "extreme" if row["is_extreme"] else "outlier"
        parts.append(f"{row['participant']} ({where}: {apa.format_number(row['value'])}, {kind})")
    return "Boxplot-rule outliers: " + "; ".join(parts) + "."


def _mixed_text(result: MeasureResult, *, alpha: float) -> str:
    if result.mixed.empty:
        if result.mixed.attrs.get("reason"):
            return f"No mixed model: {result.mixed.attrs['reason']}."
        return "No mixed model."
    answers = int(result.mixed["n_answers"].iloc[0])
    people = int(result.mixed["n"].iloc[0])
    anova = result.anova.set_index("effect")
    differs = []
    for row in _tuples(result.mixed):
        if row.effect not in anova.index or bool(anova.loc[row.effect].get("undefined", False)):
            continue
        if (row.p < alpha) != (_p_used(anova.loc[row.effect]) < alpha):
            differs.append(_effect_phrase(row.effect))
    if not result.mixed.attrs.get("converged", True):
        # A fit that stopped before its optimum says nothing about the ANOVA either way.
        verdict = (
            "The fit did not converge, so its estimates are not a check of the ANOVA: they are "
            "shown for completeness only."
        )
    elif not differs:
        verdict = "It agrees with the ANOVA on the significance of every effect."
    else:
        verdict = f"It differs from the ANOVA on the significance of {_join(differs)}."
    method = result.mixed.attrs.get("df_method", "Satterthwaite")
    tests = (
        "t tests with Satterthwaite df, as lmerTest"
        if method == "Satterthwaite"
        else f"tests: {method}"
    )
    converged = "" if result.mixed.attrs.get("converged", True) else " - did not converge"
    return (
        f"Linear mixed model of the {answers} item answers of {people} participants (REML; "
        "random intercepts for participant, participant x session and item; effects coded "
        f"-1/2, +1/2; {tests}){converged}. Nobody is dropped listwise. {verdict}"
    )


def _order_text(result: MeasureResult, *, alpha: float) -> str:
    order = result.order
    if not order:
        return ""
    if not order.get("available"):
        return f"Order and period: not checked ({order.get('reason', 'no session positions')})."
    period = order["period"]
    test = apa.format_f_test(
        period["F"], period["df1"], period["df2"], period["p"], eta_p2=period["eta_p2"], alpha=alpha
    )
    means = ", ".join(f"{k}: {apa.format_number(v)}" for k, v in period["means"].items())
    gg = ", Greenhouse-Geisser corrected" if period.get("greenhouse_geisser") else ""
    # A non-significant test is no evidence of absence: say what was (not) detected.
    verdict = (
        "has a significant effect on the scores"
        if period["p"] < alpha
        else "shows no significant effect on the scores (which does not show there is none)"
    )
    text = f"Session position (period) {verdict} ({test}{gg}; mean by position {means})."
    groups = order.get("order", {})
    if "reason" in groups:
        text += f" Order groups not compared: {groups['reason']}."
    else:
        for key in ("order", "condition x order"):
            if key in groups:
                g = groups[key]
                part = apa.format_f_test(
                    g["F"], g["df1"], g["df2"], g["p"], eta_p2=g["eta_p2"], alpha=alpha
                )
                label = (
                    "Order group (between)" if key == "order" else "Condition x order (carry-over)"
                )
                text += f" {label}: {part}."
    return text


def constant_responders(result: MeasureResult) -> list[str]:
    """Participants who gave one and the same score in every condition of this measure."""
    if result.complete.empty:
        return []
    spread = result.complete.groupby("participant", sort=False)["score"].agg(["min", "max"])
    return [str(p) for p, row in spread.iterrows() if row["min"] == row["max"]]


def _constant_text(result: MeasureResult) -> str:
    same = constant_responders(result)
    if not same:
        return ""
    return (
        f" {len(same)} participant(s) gave the same score in every condition ({', '.join(same)}):"
        " constant responders, worth checking for inattentive answering."
    )


def _floor_text(result: MeasureResult) -> str:
    return _floor_ceiling_text(result) + _constant_text(result)


def _floor_ceiling_text(result: MeasureResult) -> str:
    if result.floor_ceiling.empty:
        return "The floor and ceiling check was not computed."
    flagged = result.floor_ceiling[result.floor_ceiling["flag"] != ""]
    share = round(FLOOR_CEILING_SHARE * 100)
    if flagged.empty:
        return f"No condition has more than {share}% of its scores at an end of the scale."
    return (
        f"{len(flagged)} condition(s) have more than {share}% of scores at an end of the scale "
        "(floor or ceiling): effects there are compressed."
    )


# ----------------------------------------------------------------------------- Markdown


def _md_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    head = [_header(h, "markdown") for h in header]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(c.replace("|", "\\|") for c in row) + " |" for row in rows]
    return lines


def _analysed_text(report: AnalysisReport) -> str:
    counts = {r.label: r.n for r in report.measures}
    with_scores = len(report.dataset.participants)
    if not counts:
        if report.not_analysed:
            return f"Participants analysed: none ({with_scores} with any score)"
        return f"Participants analysed: {with_scores}"
    if len(set(counts.values())) == 1 and next(iter(counts.values())) == with_scores:
        return f"Participants analysed: {with_scores} (every measure)"
    per_measure = ", ".join(f"{label} {n}" for label, n in counts.items())
    return (
        f"Participants analysed: {per_measure} (of {with_scores} with any score; a participant "
        "missing a condition of a measure is left out of that measure)"
    )


def _provenance(report: AnalysisReport) -> list[str]:
    ds = report.dataset
    lines = [
        f"- Data: {ds.source or 'n/a'}",
        f"- Protocol: {ds.protocol_name} (`{ds.protocol_hash}`)",
        f"- {_analysed_text(report)}",
    ]
    if report.not_analysed:
        reasons = "; ".join(
            f"{ds.measure_label(measure)}: {reason}"
            for measure, reason in report.not_analysed.items()
        )
        lines.append(f"- Not analysed (no ANOVA): {reasons}")
    if report.omitted:
        sentences = " ".join(o.sentence() for o in report.omitted)
        lines.append(f"- Not computed ({len(report.omitted)}; everything else stands): {sentences}")
    if not ds.excluded.empty:
        excluded = "; ".join(f"{r.participant}: {r.reason}" for r in ds.excluded.itertuples())
        lines.append(f"- Excluded before the analysis ({len(ds.excluded)}): {excluded}")
    else:
        lines.append("- Excluded before the analysis: none")
    kind = "within-subject (Cousineau-Morey)" if report.ci == "within" else "ordinary"
    lines.append(
        f"- Significance level {apa.format_number(report.alpha, decimals=2, leading_zero=False)}; "
        f"{round(report.confidence * 100)}% confidence intervals: {kind}; eta_p^2 with its 90% "
        "CI (noncentral F)"
    )
    if len(report.measures) > 1:
        lines.append(
            f"- Correction across the {len(report.measures)} measures, per effect: "
            f"{_CORRECTION_NAMES[Correction(report.correction)]} (protocol key "
            "`[analysis] correction`); uncorrected p given too"
        )
    return lines


def render_markdown(report: AnalysisReport, *, figure_dir: str | None = "figures") -> str:
    """The report as Markdown; figures referenced as ``<figure_dir>/<measure>.png``."""
    ds = report.dataset
    factors = list(report.display_factors)
    corrected = _correction_column(report)
    lines = [f"# Analysis report: {ds.protocol_name}", "", *_provenance(report), ""]
    lines += ["## Results", ""]
    for measure, reason in report.not_analysed.items():
        lines += [f"### {ds.measure_label(measure)}", "", f"No ANOVA: {reason}.", ""]
    for result in report.measures:
        # APA symbols as docs/analysis.md promises: italics and Greek letters (*F*, *η*²p).
        paragraph = result_sentences(
            result, markup="markdown", alpha=report.alpha,
            correction=report.correction if corrected else None,
        )  # fmt: skip
        extra = " ".join(
            t for t in (
                contrast_sentence(result, markup="markdown", confidence=report.confidence),
                simple_effects_sentence(
                    result, markup="markdown", alpha=report.alpha,
                    correction=report.correction if corrected else None,
                ),
            ) if t
        )  # fmt: skip
        lines += [f"### {result.label}", "", paragraph, ""]
        if extra:
            lines += [extra, ""]
        if figure_dir is not None:
            image = f"{figure_dir}/{figure_stem(result.measure)}.png"
            lines += [f"![{result.label}: means per condition]({image})", ""]
        lines += _md_table(
            _anova_header(result, corrected),
            _anova_rows(result, alpha=report.alpha, corrected=corrected),
        )
        lines += [""]
        if not result.contrasts.empty:
            lines += _md_table(_CONTRAST_HEADER, _contrast_rows(result, alpha=report.alpha))
            lines += [""]
        if _shows_simple_effects(result, report, corrected):
            lines += ["Simple effects (paired t tests; Holm within each factor at each level):", ""]
            lines += _md_table(_SIMPLE_HEADER, _simple_rows(result, alpha=report.alpha))
            lines += [""]
        elif not result.simple_effects.empty:
            lines += [_no_simple_effects_text(report, corrected), ""]
        lines += _md_table(
            _descriptive_header(report.confidence, report.ci),
            _descriptive_rows(result, factors, report.confidence),
        )
        lines += [""]
    lines += ["## Predictions", ""]
    for sentence in predictions_readings(report):
        lines += [sentence, ""]
    lines += _md_table(
        ["id", "prediction", "measure", "effect", "direction", "uncorrected", "corrected",
         "evidence"],
        [
            [str(v) for v in (r.id, r.text, r.dv, r.effect, r.direction, r.status,
                              r.status_corrected, r.evidence)]
            for r in _tuples(report.predictions)
        ],
    )  # fmt: skip
    lines += ["", "## Robustness", ""]
    for result in report.measures:
        lines += [f"### {result.label}", ""]
        if report.robustness:
            lines += [_mixed_text(result, alpha=report.alpha), ""]
            if not result.mixed.empty:
                lines += _md_table(_MIXED_HEADER, _mixed_rows(result, alpha=report.alpha)) + [""]
            if not result.bayes.empty:
                lines += [
                    "JZS Bayes factors of the paired contrasts (Cauchy prior, r = .707):",
                    "",
                ]
                lines += _md_table(_BAYES_HEADER, _bayes_rows(result)) + [""]
            order = _order_text(result, alpha=report.alpha)
            if order:
                lines += [order, ""]
        lines += [_floor_text(result), ""]
        lines += _md_table(_FLOOR_HEADER, _floor_rows(result, factors)) + [""]
        if figure_dir is not None:
            image = f"{figure_dir}/{figure_stem(result.measure)}_qq.png"
            lines += [f"![{result.label}: normal Q-Q plot of the residuals]({image})", ""]
    lines += ["## Reliability (Cronbach's alpha, McDonald's omega)", ""]
    if report.reliability.empty:
        lines.append("No item-level answers in this dataset (scores only), so no alpha.")
    else:
        lines += _md_table(_RELIABILITY_HEADER, _reliability_rows(report.reliability))
    lines += ["", "## Assumption checks", ""]
    for result in report.measures:
        lines += [f"### {result.label}", ""]
        lines += _md_table(_NORMALITY_HEADER, _normality_rows(result))
        lines += ["", _outlier_text(result, factors), ""]
    lines += [
        "Residuals: score minus participant mean minus condition mean plus grand mean. For a "
        "one-df within effect the F test assumes the per-participant contrast to be normal.",
        "",
    ]
    return "\n".join(lines)


# ----------------------------------------------------------------------------- HTML

_CSS = """
body { font-family: system-ui, sans-serif; max-width: 60rem; margin: 2rem auto; padding: 0 1rem;
       color: #222; line-height: 1.45; }
table { border-collapse: collapse; margin: 0.75rem 0; font-size: 0.92rem; }
th, td { border-bottom: 1px solid #ccc; padding: 0.25rem 0.6rem; text-align: left; }
th { border-bottom: 2px solid #444; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
.supported { color: #0a6b2d; font-weight: 600; }
.not-supported { color: #a33; font-weight: 600; }
figure { margin: 1rem 0; max-width: 32rem; }
figure.qq { max-width: 22rem; }
figure img, figure svg { width: 100%; height: auto; }
.provenance { color: #444; font-size: 0.92rem; }
code { font-size: 0.85rem; }
"""


def _html_table(
    header: Sequence[str], rows: Sequence[Sequence[str]], *, numeric_from: int = 1
) -> str:
    head = "".join(f"<th>{_header(h, 'html')}</th>" for h in header)
    body = []
    for row in rows:
        cells = []
        for index, cell in enumerate(row):
            css = ' class="num"' if index >= numeric_from else ""
            cells.append(f"<td{css}>{html.escape(cell)}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _md_inline_to_html(line: str) -> str:
    text = html.escape(line.removeprefix("- "))
    return re.sub(r"`([^`]+)`", r"<code>\1</code>", text)


def _html_figure(content: str | None, *, alt: str, caption: str, css: str = "") -> str:
    if not content:
        return ""
    if content.lstrip().startswith("<svg"):
        # As a data URI, not inline markup: matplotlib's SVG carries <style> and style="..."
        # that the dashboard's Content-Security-Policy (style-src 'self') would refuse.
        source = "data:image/svg+xml;base64," + base64.b64encode(content.encode()).decode()
    else:
        source = content
    body = f'<img src="{html.escape(source)}" alt="{html.escape(alt)}">'
    klass = f' class="{css}"' if css else ""
    return f"<figure{klass}>{body}<figcaption>{html.escape(caption)}</figcaption></figure>"


def _status_cell(status: str) -> str:
    css = "supported" if status == "supported" else "not-supported"
    return f'<td class="{css}">{html.escape(status)}</td>'


def render_html(
    report: AnalysisReport,
    *,
    figures: Mapping[str, str] | None = None,
    qq_figures: Mapping[str, str] | None = None,
    standalone: bool = True,
) -> str:
    """The report as HTML.

    Parameters
    ----------
    report : AnalysisReport
    figures, qq_figures : mapping, optional
        Measure -> either a relative image path (``"figures/warmth.svg"``) or inline SVG text
        (starting with ``<svg``): the means figure and the residuals' Q-Q plot. None: no figures.
    standalone : bool
        A whole document with its stylesheet (True) or the body fragment only (for the dashboard).
    """
    factors = list(report.display_factors)
    corrected = _correction_column(report)
    parts = [f"<h1>Analysis report: {html.escape(report.dataset.protocol_name)}</h1>"]
    parts.append(
        '<ul class="provenance">'
        + "".join(f"<li>{_md_inline_to_html(line)}</li>" for line in _provenance(report))
        + "</ul>"
    )
    parts.append("<h2>Results</h2>")
    for measure, reason in report.not_analysed.items():
        parts.append(f"<h3>{html.escape(report.dataset.measure_label(measure))}</h3>")
        parts.append(f"<p>No ANOVA: {html.escape(reason)}.</p>")
    for result in report.measures:
        parts.append(f"<h3>{html.escape(result.label)}</h3>")
        parts.append(
            "<p>"
            + result_sentences(
                result,
                markup="html",
                alpha=report.alpha,
                correction=report.correction if corrected else None,
            )  # fmt: skip
            + "</p>"
        )
        for text in (
            contrast_sentence(result, markup="html", confidence=report.confidence),
            simple_effects_sentence(
                result,
                markup="html",
                alpha=report.alpha,
                correction=report.correction if corrected else None,
            ),
        ):
            if text:
                parts.append(f"<p>{text}</p>")
        parts.append(
            _html_figure(
                (figures or {}).get(result.measure),
                alt=result.label,
                caption=f"{result.label}: means per condition; bars are "
                + ("within-subject (Cousineau-Morey) " if report.ci == "within" else "")
                + f"{round(report.confidence * 100)}% confidence intervals of the mean "
                f"(N = {result.n}); grey points and lines: each participant's conditions.",
            )
        )
        parts.append(
            _html_table(
                _anova_header(result, corrected),
                _anova_rows(result, alpha=report.alpha, corrected=corrected),
            )
        )
        if not result.contrasts.empty:
            parts.append(
                _html_table(
                    _CONTRAST_HEADER, _contrast_rows(result, alpha=report.alpha), numeric_from=2
                )
            )
        if not _shows_simple_effects(result, report, corrected):
            if not result.simple_effects.empty:
                parts.append(f"<p>{html.escape(_no_simple_effects_text(report, corrected))}</p>")
        else:
            parts.append(
                "<p>Simple effects (paired <i>t</i> tests; Holm within each factor at each "
                "level):</p>"
            )
            parts.append(
                _html_table(
                    _SIMPLE_HEADER, _simple_rows(result, alpha=report.alpha), numeric_from=3
                )
            )
        parts.append(
            _html_table(
                _descriptive_header(report.confidence, report.ci),
                _descriptive_rows(result, factors, report.confidence),
            )
        )
    parts.append("<h2>Predictions</h2>")
    parts += [f"<p>{html.escape(line)}</p>" for line in predictions_readings(report)]
    rows = []
    for record in report.predictions.to_dict("records"):
        r = {key: html.escape(str(value)) for key, value in record.items()}
        rows.append(
            "<tr>"
            f"<td>{r['id']}</td><td>{r['text']}</td><td>{r['dv']}</td><td>{r['effect']}</td>"
            f"<td>{r['direction']}</td>{_status_cell(str(record['status']))}"
            f"{_status_cell(str(record['status_corrected']))}<td>{r['evidence']}</td></tr>"
        )
    header = "".join(
        f"<th>{h}</th>"
        for h in (
            "id", "prediction", "measure", "effect", "direction", "uncorrected", "corrected",
            "evidence",
        )
    )  # fmt: skip
    parts.append(f"<table><thead><tr>{header}</tr></thead><tbody>{''.join(rows)}</tbody></table>")
    parts.append("<h2>Robustness</h2>")
    for result in report.measures:
        parts.append(f"<h3>{html.escape(result.label)}</h3>")
        if report.robustness:
            parts.append(f"<p>{html.escape(_mixed_text(result, alpha=report.alpha))}</p>")
            if not result.mixed.empty:
                parts.append(_html_table(_MIXED_HEADER, _mixed_rows(result, alpha=report.alpha)))
            if not result.bayes.empty:
                parts.append(
                    "<p>JZS Bayes factors of the paired contrasts (Cauchy prior, "
                    "<i>r</i> = .707):</p>"
                )
                parts.append(_html_table(_BAYES_HEADER, _bayes_rows(result)))
            order = _order_text(result, alpha=report.alpha)
            if order:
                parts.append(f"<p>{html.escape(order)}</p>")
        parts.append(f"<p>{html.escape(_floor_text(result))}</p>")
        parts.append(_html_table(_FLOOR_HEADER, _floor_rows(result, factors)))
        parts.append(
            _html_figure(
                (qq_figures or {}).get(result.measure),
                alt=f"{result.label}: Q-Q plot",
                caption=f"{result.label}: normal Q-Q plot of the ANOVA residuals.",
                css="qq",
            )
        )
    parts.append("<h2>Reliability (Cronbach's alpha, McDonald's omega)</h2>")
    if report.reliability.empty:
        parts.append("<p>No item-level answers in this dataset (scores only), so no alpha.</p>")
    else:
        parts.append(
            _html_table(_RELIABILITY_HEADER, _reliability_rows(report.reliability), numeric_from=3)
        )
    parts.append("<h2>Assumption checks</h2>")
    for result in report.measures:
        parts.append(f"<h3>{html.escape(result.label)}</h3>")
        parts.append(_html_table(_NORMALITY_HEADER, _normality_rows(result)))
        parts.append(f"<p>{html.escape(_outlier_text(result, factors))}</p>")
    body = "\n".join(part for part in parts if part)
    if not standalone:
        return f'<section class="analysis-report">\n{body}\n</section>'
    title = html.escape(f"Analysis report: {report.dataset.protocol_name}")
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        f"<title>{title}</title>\n<style>{_CSS}</style>\n</head>\n<body>\n{body}\n</body>\n</html>\n"
    )


def report_html_fragment(
    dataset: StudyDataset,
    *,
    ci: CiKind = "ordinary",
    predictions: Sequence[Any] | None = None,
    robustness: bool = True,
) -> str:
    """The report body with inline SVG figures, ready to embed in a dashboard page."""
    report = build_report(dataset, ci=ci, predictions=predictions, robustness=robustness)
    with _omissions_into(report):
        figures = {name: _svg_text(figure) for name, figure in make_figures(report).items()}
        qq = {name: _svg_text(figure) for name, figure in make_qq_figures(report).items()}
    return render_html(report, figures=figures, qq_figures=qq, standalone=False)


def write_report(
    dataset: StudyDataset,
    *,
    out_dir: str | Path,
    ci: CiKind = "ordinary",
    predictions: Sequence[Any] | None = None,
    alpha: float = 0.05,
) -> dict[str, Path]:
    """Build the report of ``dataset`` and write it into ``out_dir`` (see :func:`save_report`)."""
    report = build_report(dataset, ci=ci, predictions=predictions, alpha=alpha)
    return save_report(report, out_dir=out_dir)


def save_report(report: AnalysisReport, *, out_dir: str | Path) -> dict[str, Path]:
    """Write ``report.md``, ``report.html``, ``results.json`` and the figures into ``out_dir``.

    Returns
    -------
    dict
        Name -> path of every file written (``report.md``, ``report.html``, ``results.json``,
        ``figures/<measure>.png|svg``, ``figures/<measure>_qq.png|svg``).
    """
    from analysis.plots import save_figure

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: dict[str, Path] = {}
    refs: dict[str, dict[str, str]] = {"means": {}, "qq": {}}
    with _omissions_into(report):
        for kind, made in (("means", make_figures(report)), ("qq", make_qq_figures(report))):
            for measure, figure in made.items():
                stem = figure_stem(measure) + ("_qq" if kind == "qq" else "")
                label = report.dataset.measure_label(measure)
                with for_measure(label):
                    no_paths: list[Path] = []
                    paths = attempt(
                        f"the figure file {stem}.png/.svg",
                        functools.partial(save_figure, figure, out / "figures" / stem),
                        no_paths,
                    )
                for path in paths:
                    written[f"figures/{path.name}"] = path
                if paths:
                    refs[kind][measure] = f"figures/{stem}.svg"
    (out / "report.md").write_text(render_markdown(report))
    written["report.md"] = out / "report.md"
    (out / "report.html").write_text(
        render_html(report, figures=refs["means"], qq_figures=refs["qq"])
    )
    written["report.html"] = out / "report.html"
    (out / "results.json").write_text(
        json.dumps(report.to_json_dict(), indent=2, allow_nan=False) + "\n"
    )
    written["results.json"] = out / "results.json"
    return written

"""What the report computed, before rendering: one :class:`MeasureResult` per measure and
the :class:`AnalysisReport` that holds them (and writes itself as ``results.json``)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import pandas as pd

from analysis.dataset import StudyDataset
from analysis.fail_soft import Omission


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
    # Marginal pairs of every factor with more than two levels (analysis.posthoc).
    posthoc: pd.DataFrame = field(default_factory=pd.DataFrame)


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
                        "posthoc": m.posthoc.to_dict("records"),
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


def constant_responders(result: MeasureResult) -> list[str]:
    """Participants who gave one and the same score in every condition of this measure."""
    if result.complete.empty:
        return []
    spread = result.complete.groupby("participant", sort=False)["score"].agg(["min", "max"])
    return [str(p) for p, row in spread.iterrows() if row["min"] == row["max"]]

"""The protocol's predictions and how each one reads against the ANOVA: uncorrected (the
paper's reading) and with p corrected across the measures (the protocol's correction)."""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import pandas as pd

from analysis import apa
from analysis.anova import complete_cases
from analysis.corrections import Correction
from analysis.dataset import StudyDataset
from analysis.report.model import MeasureResult
from analysis.report.significance import CORRECTION_NAMES, p_corrected, p_used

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


def evaluate_predictions(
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
            test["F"], test["df1"], test["df2"], p_used(test), eta_p2=test["eta_p2"],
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
        supported, reason = _reading(p_used(test) < alpha, direction_ok)
        supported_corrected, reason_corrected = _reading(corrected < alpha, direction_ok)
        evidence = f"{test_text}{means_text} ({reason}"
        if correction is not Correction.NONE:
            evidence += f"; after {CORRECTION_NAMES[correction]}: {reason_corrected}"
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

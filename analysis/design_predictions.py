"""The protocol's predictions read against the ANOVA of any design.

A prediction names a measure (``dv``), a main effect (``effect``: a factor id) and a direction
between two of its levels (``"on > off"``, or ``"speed fast > slow"``). It is *supported* when
the effect's test is significant (Greenhouse-Geisser corrected when the factor has more than two
levels, as the report reads it) and the two levels' estimated marginal means differ in the
predicted direction - for a factor with more than two levels, that pair's Holm-corrected post-hoc
test must be significant too. A significant difference the other way is *opposite*; anything
else *not supported*. An interaction has no direction between two levels, so a prediction about
one is *not tested*, and says why.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from analysis.design_results import DesignResults
from analysis.posthoc import pairwise_comparisons


def _levels(direction: str) -> tuple[str, str] | None:
    left, sep, right = direction.partition(">")
    if not sep or not left.split() or not right.split():
        return None
    return left.split()[-1], right.split()[0]


def read_predictions(
    results: DesignResults, predictions: Sequence[Any], *, alpha: float = 0.05
) -> list[dict[str, Any]]:
    """One reading per prediction (objects or mappings with ``id``, ``dv``, ``effect``,
    ``direction``, ``text``): ``id``, ``dv``, ``effect``, ``direction``, ``status``, ``p`` (the
    effect's p as read), ``difference`` (higher-predicted level minus the other), ``p_pair``
    (its Holm post-hoc p, for factors with more than two levels), ``evidence`` (why)."""
    by_measure = {a.measure: a for a in results.measures}
    readings = []
    for spec in predictions:
        get = spec.get if isinstance(spec, dict) else lambda k, s=spec: getattr(s, k, "")
        row: dict[str, Any] = {k: str(get(k)) for k in ("id", "dv", "effect", "direction", "text")}
        row.update(status="not tested", p=None, difference=None, p_pair=None)
        analysis = by_measure.get(row["dv"])
        levels = _levels(row["direction"])
        design = results.design
        if analysis is None:
            row["evidence"] = results.not_analysed.get(row["dv"], f"no {row['dv']!r} scores")
        elif ":" in row["effect"]:
            row["evidence"] = "an interaction has no direction between two levels"
        elif row["effect"] not in design.names:
            row["evidence"] = f"the design has no factor {row['effect']!r}"
        elif (
            levels is None
            or levels[0] == levels[1]
            or not set(levels) <= set(design.levels(row["effect"]))
        ):
            row["evidence"] = (
                f"direction {row['direction']!r} does not name two levels of {row['effect']}"
            )
        else:
            readings.append({**row, **_reading(analysis, row["effect"], levels, alpha)})
            continue
        readings.append(row)
    return readings


def _reading(analysis: Any, factor: str, levels: tuple[str, str], alpha: float) -> dict[str, Any]:
    effect = analysis.anova.set_index("effect").loc[factor]
    corrected = math.isfinite(float(effect["eps_gg"]))
    p = float(effect["p_gg"] if corrected else effect["p"])
    high, low = levels
    order = analysis.data.design.levels(factor)
    pairs = pairwise_comparisons(analysis.data, factor).set_index("contrast")
    forward = order.index(high) < order.index(low)
    pair = pairs.to_dict(orient="index")[f"{high} - {low}" if forward else f"{low} - {high}"]
    difference = float(pair["estimate"]) * (1 if forward else -1)
    p_pair = float(pair["p_holm"]) if len(order) > 2 else None
    significant = math.isfinite(p) and p < alpha and (p_pair is None or p_pair < alpha)
    if significant and difference > 0:
        status = "supported"
    elif significant and difference < 0:
        status = "opposite"
    else:
        status = "not supported"
    reading = "GG-corrected p" if corrected else "p"
    evidence = f"{reading} = {p:.3g}; {high} - {low} = {difference:.3g}"
    if p_pair is not None:
        evidence += f" (Holm p = {p_pair:.3g})"
    return {
        "status": status,
        "p": p,
        "difference": difference,
        "p_pair": p_pair,
        "evidence": evidence,
    }

"""Paired contrasts of a within design: effects as mean differences, and simple effects.

Every one-df effect of two-level factors is a per-participant contrast (APA JARS asks for it as a
raw mean difference with its CI, beside the F): a main effect is the participant's mean over the
"on" cells minus the mean over the "off" cells, the interaction the difference of the
differences. Its one-sample t equals the ANOVA's F (t^2 = F).

Simple effects test each factor at each level of the other with paired t tests (the effect of
slide with rotation on, with rotation off, ...). For a factor with more than two levels, every
pair of its levels is compared at each level of the other factor, Holm-corrected within that
family, as ``emmeans::emmeans(fit, pairwise ~ A | B, model = "multivariate", adjust = "holm")``
does on an ``afex`` fit (separate error per comparison: a paired t test).

Direction: ``on`` minus ``off`` for an on/off factor; otherwise the earlier level minus the later
one in the order the design lists them (the protocol's, or ``--factor``'s).
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from analysis.corrections import adjust_p
from analysis.effect_sizes import paired_difference

CONTRAST_COLUMNS = (
    "effect", "contrast", "n", "mean_diff", "ci_low", "ci_high", "t", "df", "p",
    "d_z", "d_z_ci_low", "d_z_ci_high",
)  # fmt: skip
SIMPLE_COLUMNS = (
    "effect", "at", "contrast", "n", "mean_diff", "ci_low", "ci_high", "t", "df", "p",
    "p_holm", "d_z",
)  # fmt: skip


def ordered_pair(levels: Sequence[str]) -> tuple[str, str]:
    """(minuend, subtrahend) of a two-level factor: ``("on", "off")`` for a switch.

    Examples
    --------
    >>> ordered_pair(["off", "on"])
    ('on', 'off')
    >>> ordered_pair(["slow", "fast"])
    ('slow', 'fast')
    """
    levels = [str(v) for v in levels]
    if len(levels) != 2:
        raise ValueError(f"a contrast needs two levels, got {levels}")
    if set(levels) == {"on", "off"}:
        return ("on", "off")
    return (levels[0], levels[1])


def _wide(data: pd.DataFrame, *, dv: str, within: Sequence[str], subject: str) -> pd.DataFrame:
    table = data.assign(**{f: data[f].astype(str) for f in within})
    wide = table.pivot_table(index=subject, columns=list(within), values=dv, aggfunc="first")
    return wide.dropna()


def _cell(wide: pd.DataFrame, within: Sequence[str], levels: Mapping[str, str]) -> np.ndarray:
    key = tuple(levels[f] for f in within)
    column = key if len(within) > 1 else key[0]
    return wide[column].to_numpy(dtype=float)


def effect_contrasts(
    data: pd.DataFrame,
    *,
    dv: str,
    within: Sequence[str],
    subject: str,
    levels: Mapping[str, Sequence[str]],
    confidence: float = 0.95,
) -> pd.DataFrame:
    """Raw mean difference, its CI, t, p and d_z (with CI) of every one-df effect.

    Parameters
    ----------
    data : pandas.DataFrame
        Complete long table (one row per participant and cell).
    dv, subject : str
        Column names.
    within : sequence of str
        Within factors (one or two).
    levels : mapping
        Levels of each factor in the design's order.
    confidence : float
        Level of both intervals.

    Returns
    -------
    pandas.DataFrame
        One row per effect whose factors all have two levels: ``effect``, ``contrast`` (e.g.
        ``"on - off"`` or ``"(on - off) - (on - off)"`` for the interaction), ``n``,
        ``mean_diff``, ``ci_low``, ``ci_high``, ``t``, ``df``, ``p``, ``d_z``, ``d_z_ci_low``,
        ``d_z_ci_high``. A main effect's difference is between marginal means (the mean over
        the other factor's levels).
    """
    within = list(within)
    wide = _wide(data, dv=dv, within=within, subject=subject)
    two_level = [f for f in within if len(levels[f]) == 2]
    pairs = {f: ordered_pair(levels[f]) for f in two_level}
    cells = [
        dict(zip(within, combo, strict=True))
        for combo in itertools.product(*(list(map(str, levels[f])) for f in within))
    ]
    rows = []
    for size in range(1, len(two_level) + 1):
        for effect in itertools.combinations(two_level, size):
            others = [f for f in within if f not in effect]
            # Each cell weighs +-1 (the sign of its levels of the effect's factors), divided by
            # the number of cells of the other factors: a main effect is then the difference of
            # marginal means, the interaction the difference of differences.
            share = 1.0 / float(np.prod([len(levels[f]) for f in others])) if others else 1.0
            diff = np.zeros(len(wide))
            for assignment in cells:
                sign = 1.0
                for factor in effect:
                    sign *= 1.0 if assignment[factor] == pairs[factor][0] else -1.0
                diff += sign * share * _cell(wide, within, assignment)
            if len(effect) == 1:
                contrast = " - ".join(pairs[effect[0]])
            else:
                (a_high, a_low), (b_high, b_low) = pairs[effect[0]], pairs[effect[1]]
                contrast = (
                    f"({b_high} - {b_low} at {effect[0]} {a_high}) - "
                    f"({b_high} - {b_low} at {effect[0]} {a_low})"
                )
            result = paired_difference(diff, level=confidence)
            rows.append({"effect": ":".join(effect), "contrast": contrast, **_pick(result)})
    return pd.DataFrame(rows, columns=list(CONTRAST_COLUMNS))


def _pick(result: Mapping[str, Any]) -> dict[str, Any]:
    return {key: result[key] for key in CONTRAST_COLUMNS if key in result}


def simple_effects(
    data: pd.DataFrame,
    *,
    dv: str,
    within: Sequence[str],
    subject: str,
    levels: Mapping[str, Sequence[str]],
    confidence: float = 0.95,
) -> pd.DataFrame:
    """Each factor's paired comparisons at each level of the other factor.

    Returns
    -------
    pandas.DataFrame
        One row per comparison: ``effect`` (the factor compared), ``at`` (a dict: the other
        factor and its level; empty for a one-factor design), ``contrast`` (``"on - off"``),
        ``n``, ``mean_diff``, ``ci_low``, ``ci_high`` (uncorrected), ``t``, ``df``, ``p``,
        ``p_holm`` (Holm within the family of one factor at one level of the other: equal to
        ``p`` for a two-level factor), ``d_z``.
    """
    within = list(within)
    wide = _wide(data, dv=dv, within=within, subject=subject)
    rows = []
    for factor in within:
        others = [f for f in within if f != factor]
        factor_levels = [str(v) for v in levels[factor]]
        if len(factor_levels) == 2:
            pairs = [ordered_pair(factor_levels)]
        else:
            pairs = list(itertools.combinations(factor_levels, 2))
        other_cells = (
            [dict(zip(others, combo, strict=True))
             for combo in itertools.product(*(list(map(str, levels[f])) for f in others))]
            if others
            else [{}]
        )  # fmt: skip
        for at in other_cells:
            family: list[dict[str, Any]] = []
            p_values: list[float] = []
            for high, low in pairs:
                diff = _cell(wide, within, {**at, factor: high}) - _cell(
                    wide, within, {**at, factor: low}
                )
                result = paired_difference(diff, level=confidence)
                p_values.append(result["p"])
                family.append(
                    {
                        "effect": factor,
                        "at": dict(at),
                        "contrast": f"{high} - {low}",
                        **{k: result[k] for k in ("n", "mean_diff", "ci_low", "ci_high", "t",
                                                   "df", "p", "d_z")},
                    }
                )  # fmt: skip
            holm = adjust_p(p_values, "holm")
            for row, adjusted in zip(family, holm, strict=True):
                row["p_holm"] = float(adjusted)
            rows.extend(family)
    return pd.DataFrame(rows, columns=list(SIMPLE_COLUMNS))

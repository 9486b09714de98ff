"""Corrections of p values for testing the same effect on several measures.

The study tests each effect (rotation, slide, their interaction) once per measure (warmth,
likeability): a family of as many tests as measures. Holm (1979) controls the familywise error
like Bonferroni and is never less powerful, so it is the default; ``"none"`` keeps the
uncorrected p. Both equal R's ``p.adjust(p, method = "holm" | "bonferroni")``; a NaN p (an
undefined test) stays NaN and does not count in the family.
"""

from __future__ import annotations

from collections.abc import Sequence
from enum import StrEnum

import numpy as np


class Correction(StrEnum):
    """How p values are corrected across the measures, per effect."""

    HOLM = "holm"
    BONFERRONI = "bonferroni"
    NONE = "none"


def adjust_p(p_values: Sequence[float] | np.ndarray, method: Correction | str) -> np.ndarray:
    """Adjusted p values, in the order given.

    Examples
    --------
    >>> adjust_p([0.0463, 0.847], "holm").round(3).tolist()
    [0.093, 0.847]
    >>> adjust_p([0.01, 0.02, 0.03], "bonferroni").round(2).tolist()
    [0.03, 0.06, 0.09]
    """
    method = Correction(method)
    p = np.asarray(p_values, dtype=float)
    result = np.full(p.shape, np.nan)
    finite = np.isfinite(p)
    values = p[finite]
    m = values.size
    if m == 0:
        return result
    if method is Correction.NONE:
        adjusted = values.copy()
    elif method is Correction.BONFERRONI:
        adjusted = np.minimum(1.0, values * m)
    else:
        order = np.argsort(values, kind="stable")
        scaled = values[order] * (m - np.arange(m))
        stepped = np.minimum(1.0, np.maximum.accumulate(scaled))
        adjusted = np.empty(m)
        adjusted[order] = stepped
    result[finite] = adjusted
    return result

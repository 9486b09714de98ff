"""JSON has no NaN or infinity: the one place that turns them into null before encoding.

Used by every sender of JSON that may carry an undefined float - the CLI's ``--json``, the robot
link's messages, the MCAP export's JSON channels - so each encodes with ``allow_nan=False``.
"""

from __future__ import annotations

import math
from typing import Any


def json_safe(value: Any) -> Any:
    """``value`` with every non-finite float (in dicts, lists and tuples too) replaced by None."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    return value

"""Protocol files written before factors mapped their levels to robot parameters.

Until the design became data, the app knew one design by name: factors ``rotation`` and
``slide`` with levels ``on``/``off`` switched the planner's rotation and slide. Studies created
then keep that protocol text in the database (its SHA-256 is what their results cite), so their
text is read with the mapping the app used to apply. This is the only place the old names
remain; a protocol with any ``[factors.robot]`` table is read as written.
"""

from __future__ import annotations

from typing import Any

# The switches of the first protocol format (paper Sec. 5.2.3) and the planner keys they set.
_FORMAT_1_SWITCHES = {
    "rotation": "planner.rotation_enabled",
    "slide": "planner.slide_enabled",
}


def upgrade_format_1(raw: dict[str, Any]) -> dict[str, Any]:
    """``raw`` with the old rotation/slide switches as robot overrides, else ``raw`` itself."""
    factors = raw.get("factors")
    if not isinstance(factors, list) or not all(isinstance(f, dict) for f in factors):
        return raw
    if any("robot" in factor for factor in factors):
        return raw
    ids = sorted(str(factor.get("id")) for factor in factors)
    if ids != sorted(_FORMAT_1_SWITCHES):
        return raw
    if any(sorted(factor.get("levels") or []) != ["off", "on"] for factor in factors):
        return raw
    upgraded = []
    for factor in factors:
        key = _FORMAT_1_SWITCHES[str(factor["id"])]
        upgraded.append({**factor, "robot": {"on": {key: True}, "off": {key: False}}})
    return {**raw, "factors": upgraded}

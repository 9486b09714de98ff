"""Blind mode: what the experimenter's pages and the API leave out when conditions are hidden.

In blind mode the experimenter sees "Session 2 of 4" and never the condition: no labels such
as ``R+S-``, no factor levels, no orders written as labels, no planner phase or rotation
state that would tell the condition (``slide`` vs ``wait``), and no flag text that describes
the expected behaviour ("rotation on but the robot turned only 20 deg"). Sensing problems,
connection losses and the experimenter's own stop reasons stay visible.

``is_blind`` is the one place that decides whether a request, a page or a WebSocket is blind
(the study's ``STUDY_APP_BLIND_MODE`` or the login's switch); every page, JSON route, the live
WebSocket and the exports ask it. Telemetry for a blind viewer is built from an allowlist
(``BLIND_SAMPLE_FIELDS``): a field added to the telemetry later stays hidden until somebody
decides it tells nothing about the condition.
"""

from __future__ import annotations

import json
import re
from typing import Any

from starlette.requests import HTTPConnection

HIDDEN = "hidden (blind mode)"
CONDITION_PROBLEM = "the robot's behaviour did not match the session's condition (blind mode)"

# Words that describe the expected behaviour of a condition, and condition labels like R+S-.
_LEAK = re.compile(
    r"[RS][+-]|\b(rotat\w*|slid\w*|turn\w*|stood still|moving|moved|no slide|condition is)\b",
    re.IGNORECASE,
)
# Every planner phase of the avoidance differs in timing or name between conditions (slide vs
# wait, how long the step lasts): all of them are one neutral word.
_PHASE_IN_BLIND = {
    "approach": "crossing",
    "slow_down": "crossing",
    "step": "crossing",
    "slide": "crossing",
    "wait": "crossing",
    "yield": "crossing",
    "pass": "crossing",
    "return": "crossing",
}
_NEUTRAL_PHASE = "crossing"
_KNOWN_NEUTRAL_PHASES = frozenset({"idle", "free"})
# What a blind viewer gets of a telemetry sample: the sensing symptoms the experimenter must act
# on, nothing else. Positions, the people, the phase and the clock each tell the slide factor
# over a few samples (the robot stands still in a third of a crossing's samples for slide off,
# never for slide on), and heading, velocity, command, goal, rotation state and the crossing
# time tell rotation. The live view shows that a task runs, for how long, not where anybody
# is (tests/security/test_blind_classifier.py classifies the condition from what remains and
# stays at chance).
BLIND_SAMPLE_FIELDS = frozenset({"tracking_lost", "localisation_jump"})
# Fields of live messages other than the sample that a blind viewer may see.
BLIND_MESSAGE_FIELDS = frozenset({"type", "task_id", "session_id", "sample"})


def blind_forced(connection: HTTPConnection) -> bool:
    """True when the settings hide the conditions from everybody (a double-blind study)."""
    return bool(getattr(connection.app.state.settings, "blind_mode", False))


def is_blind(connection: HTTPConnection) -> bool:
    """True when this login (or the whole study) hides the conditions: pages, API, WebSocket."""
    if blind_forced(connection):
        return True
    return bool(connection.session.get("blind", False)) if "session" in connection.scope else False


_AUDIT_KEYS_HIDDEN = (
    "condition",
    "conditions",
    "order",
    "order_number",
    "order_slot",
    "condition_order",
    "levels",
    "reasons",
    "label",
)


def leaks(text: str) -> bool:
    """True when ``text`` would tell a blinded experimenter the condition."""
    return bool(_LEAK.search(text))


def reason(text: str | None, *, blind: bool) -> str | None:
    """A flag reason as a (blinded) experimenter may read it."""
    if text is None or not blind:
        return text
    parts = re.split(r"(?:;\s*|\n)", text)
    kept: list[str] = []
    for part in parts:
        if not part:
            continue
        shown = CONDITION_PROBLEM if leaks(part) else part
        prefix = re.match(r"^(task \d+: )", part)
        if prefix and shown == CONDITION_PROBLEM:
            shown = prefix.group(1) + CONDITION_PROBLEM
        if shown not in kept:
            kept.append(shown)
    return "; ".join(kept)


def phase(value: str | None, *, blind: bool) -> str | None:
    if value is None or not blind:
        return value
    if value in _KNOWN_NEUTRAL_PHASES:
        return value
    # A phase this table does not know yet is hidden too, not passed through.
    return _PHASE_IN_BLIND.get(value, _NEUTRAL_PHASE)


def sample(data: dict[str, Any], *, blind: bool) -> dict[str, Any]:
    """A telemetry sample for the live view; for a blind viewer only ``BLIND_SAMPLE_FIELDS``."""
    if not blind:
        return data
    return {k: v for k, v in data.items() if k in BLIND_SAMPLE_FIELDS}


def live_message(message: dict[str, Any], *, blind: bool) -> dict[str, Any]:
    """A live-view WebSocket message as this viewer may see it."""
    if not blind:
        return message
    if message.get("type") == "sample":
        out = {k: v for k, v in message.items() if k in BLIND_MESSAGE_FIELDS}
        out["sample"] = sample(message.get("sample") or {}, blind=True)
        return out
    return {k: v for k, v in message.items() if k not in ("condition", "phase", "goal")}


def audit_details(details: dict[str, Any], *, blind: bool) -> dict[str, Any]:
    if not blind:
        return details
    out: dict[str, Any] = {}
    for key, value in details.items():
        if key in _AUDIT_KEYS_HIDDEN:
            continue
        # Lists and objects too: a detail added later ("conditions": ["R+S+", ...]) is read
        # as text, and hidden when the text would tell.
        text = value if isinstance(value, str) else json.dumps(value, default=str)
        out[key] = HIDDEN if isinstance(value, str | list | dict) and leaks(text) else value
    return out


def metrics(data: dict[str, Any], *, blind: bool) -> dict[str, Any] | None:
    """Crossing metrics are descriptions of the behaviour: none of them in blind mode."""
    return None if blind else data

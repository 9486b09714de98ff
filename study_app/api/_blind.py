"""Blind mode: what the experimenter's pages and the API leave out when conditions are hidden.

In blind mode the experimenter sees "Session 2 of 4" and never the condition: no labels such
as ``speed=fast,rotation=on``, no factor levels or groups, no orders written as labels, no
planner phase or rotation state that would tell the condition (``slide`` vs ``wait``), and no
flag text that describes the expected behaviour ("rotation on but the robot turned only 20
deg", "cruise speed 0.41 m/s, expected 0.8"). Which words tell is the study's own: every
factor the protocol names, its levels, labels and the robot parameters its levels set
(`design_terms`), beside the words of the robot's behaviours. Sensing problems, connection
losses and the experimenter's own stop reasons stay visible.

``is_blind`` is the one place that decides whether a request, a page or a WebSocket is blind
(the study's ``STUDY_APP_BLIND_MODE`` or the login's switch); every page, JSON route, the live
WebSocket and the exports ask it. Telemetry for a blind viewer is built from an allowlist
(``BLIND_SAMPLE_FIELDS``): a field added to the telemetry later stays hidden until somebody
decides it tells nothing about the condition.
"""

from __future__ import annotations

import json
import re
from functools import lru_cache
from typing import TYPE_CHECKING, Any

from starlette.requests import HTTPConnection

if TYPE_CHECKING:
    from sqlmodel import Session

    from study_app.design.protocol import Protocol

HIDDEN = "hidden (blind mode)"
CONDITION_PROBLEM = "the robot's behaviour did not match the session's condition (blind mode)"

# Words that describe the robot's behaviours whatever the design, and the labels of studies
# created before labels were factor=level pairs (R+S-).
_LEAK = re.compile(
    r"[RS][+-]|\b(rotat\w*|slid\w*|turn\w*|stood still|moving|moved|no slide|condition is)\b",
    re.IGNORECASE,
)
# Parts of parameter names that say nothing about a condition by themselves.
_GENERIC_WORDS = frozenset(
    {
        "on",
        "off",
        "yes",
        "no",
        "true",
        "false",
        "start",
        "enabled",
        "max",
        "min",
        "m",
        "s",
        "mps",
        "deg",
        "hz",
        "rad",
        "radps",
        "mps2",
        "planner",
        "navigator",
        "perception",
        "body",
    }
)
NO_TERMS = re.compile(r"(?!x)x")  # matches nothing


def _spellings(name: str) -> set[str]:
    """``step_start_distance_m`` -> the name, its words joined by spaces, each telling word."""
    words = [w for w in re.split(r"[_.\s]+", name.lower()) if w]
    telling = [w for w in words if w not in _GENERIC_WORDS and not w.isdigit()]
    spellings = {name.lower(), " ".join(words), " ".join(telling)}
    spellings.update(w for w in telling if len(w) >= 3)
    return {s for s in spellings if s}


def terms_of(protocol: Protocol) -> re.Pattern[str]:
    """What tells a condition of ``protocol``: every factor's id and label, its levels and
    their labels, and the robot parameters its levels set."""
    terms: set[str] = set()
    for factor in protocol.factors:
        terms |= _spellings(factor.id)
        if factor.label:
            terms |= _spellings(factor.label)
        for level in factor.levels:
            if level.lower() not in _GENERIC_WORDS:
                terms |= _spellings(level)
        terms.update(text.lower() for text in factor.level_labels.values())
        for key in factor.robot_keys:
            terms |= _spellings(key) | _spellings(key.rsplit(".", 1)[-1])
    if not terms:
        return NO_TERMS
    alternatives = "|".join(re.escape(t) for t in sorted(terms, key=len, reverse=True))
    return re.compile(rf"\b({alternatives})\b", re.IGNORECASE)


@lru_cache(maxsize=16)
def _terms_of_text(text: str) -> re.Pattern[str]:
    from study_app.design.protocol import parse_protocol

    return terms_of(parse_protocol(text, source="database").protocol)


def design_terms(db: Session) -> re.Pattern[str]:
    """The telling words of the study the app serves (`terms_of` its protocol)."""
    from study_app.services.studies import current_study

    study = current_study(db=db)
    return NO_TERMS if study is None else _terms_of_text(study.protocol_text)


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
    "group",
    "group_levels",
    "conditions",
    "order",
    "order_number",
    "order_slot",
    "condition_order",
    "levels",
    "reasons",
    "label",
)


def terms_if(db: Session, blind: bool) -> re.Pattern[str]:
    """`design_terms` for a blind viewer; nothing to look up otherwise."""
    return design_terms(db) if blind else NO_TERMS


def leaks(text: str, terms: re.Pattern[str] = NO_TERMS) -> bool:
    """True when ``text`` would tell a blinded experimenter the condition; ``terms``: the
    study's telling words (`design_terms`)."""
    return bool(_LEAK.search(text) or terms.search(text))


def reason(text: str | None, *, blind: bool, terms: re.Pattern[str] = NO_TERMS) -> str | None:
    """A flag reason as a (blinded) experimenter may read it."""
    if text is None or not blind:
        return text
    parts = re.split(r"(?:;\s*|\n)", text)
    kept: list[str] = []
    for part in parts:
        if not part:
            continue
        shown = CONDITION_PROBLEM if leaks(part, terms) else part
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


def audit_details(
    details: dict[str, Any], *, blind: bool, terms: re.Pattern[str] = NO_TERMS
) -> dict[str, Any]:
    if not blind:
        return details
    out: dict[str, Any] = {}
    for key, value in details.items():
        if key in _AUDIT_KEYS_HIDDEN:
            continue
        # Lists and objects too: a detail added later ("conditions": ["R+S+", ...]) is read
        # as text, and hidden when the text would tell.
        text = value if isinstance(value, str) else json.dumps(value, default=str)
        out[key] = HIDDEN if isinstance(value, str | list | dict) and leaks(text, terms) else value
    return out


def metrics(data: dict[str, Any], *, blind: bool) -> dict[str, Any] | None:
    """Crossing metrics are descriptions of the behaviour: none of them in blind mode."""
    return None if blind else data

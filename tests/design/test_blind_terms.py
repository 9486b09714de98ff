"""Blind mode hides every factor the protocol names, with the example protocols' own words."""

from __future__ import annotations

import pytest

from study_app.api import _blind
from study_app.design import load_protocol
from study_app.resources import protocols_dir
from study_app.settings import DEFAULT_PROTOCOL_PATH

SPEED = load_protocol(protocols_dir() / "examples" / "speed_rotation.toml").protocol
BETWEEN = load_protocol(protocols_dir() / "examples" / "step_distance_between.toml").protocol
PAPER = load_protocol(DEFAULT_PROTOCOL_PATH).protocol


@pytest.mark.parametrize(
    ("protocol", "text"),
    [
        (SPEED, "task 2: cruise speed 0.41 m/s, expected 0.8 m/s"),
        (SPEED, "task 1: planner.cruise_speed_mps not seen in the telemetry"),
        (SPEED, "the fast robot was slow"),
        (SPEED, "speed=fast,rotation=on"),
        (SPEED, "Cruising speed differs"),
        (BETWEEN, "task 3: step started at 2.4 m, expected 4.0 m"),
        (BETWEEN, "step_distance=near"),
        (BETWEEN, "group far"),
        (BETWEEN, "steps aside when the person is 2.5 m away"),
        (PAPER, "rotation=on,slide=off"),
        (PAPER, "task 1: rotation on but the robot turned only 20 deg"),
    ],
)
def test_what_tells_the_condition_is_hidden(protocol: object, text: str) -> None:
    terms = _blind.terms_of(protocol)  # type: ignore[arg-type]
    assert _blind.leaks(text, terms)
    shown = _blind.reason(text, blind=True, terms=terms)
    assert shown is not None and _blind.CONDITION_PROBLEM in shown
    assert _blind.reason(text, blind=False, terms=terms) == text


@pytest.mark.parametrize("protocol", [SPEED, BETWEEN, PAPER])
@pytest.mark.parametrize(
    "text",
    [
        "task 2: people tracking lost for 1.4 s",
        "localisation jumped by 0.6 m",
        "robot disconnected during task 1",
        "stopped by the experimenter: participant felt unwell",
    ],
)
def test_sensing_and_the_experimenters_reasons_stay(protocol: object, text: str) -> None:
    terms = _blind.terms_of(protocol)  # type: ignore[arg-type]
    assert not _blind.leaks(text, terms)
    assert _blind.reason(text, blind=True, terms=terms) == text


def test_a_group_in_the_audit_log_is_hidden() -> None:
    terms = _blind.terms_of(BETWEEN)
    details = {"code": "P01", "group": "step_distance=far", "note": "near the shelf"}
    shown = _blind.audit_details(details, blind=True, terms=terms)
    assert "group" not in shown and shown["code"] == "P01"
    assert shown["note"] == _blind.HIDDEN  # "near" is a level name of this design

"""Protocol factors: kinds, levels mapped to robot parameters, checked at load with their line."""

from __future__ import annotations

import re

import pytest

from study_app.design import Design, ProtocolError, load_protocol, parse_protocol
from study_app.design.legacy import upgrade_format_1
from study_app.resources import protocols_dir
from study_app.settings import DEFAULT_PROTOCOL_PATH

EXAMPLES = sorted((protocols_dir() / "examples").glob("*.toml"))
SPEED = (protocols_dir() / "examples" / "speed_rotation.toml").read_text(encoding="utf-8")
PAPER = DEFAULT_PROTOCOL_PATH.read_text(encoding="utf-8")


def _line_of(text: str, needle: str) -> int:
    return next(n for n, line in enumerate(text.splitlines(), start=1) if needle in line)


def _refusal(text: str) -> str:
    with pytest.raises(ProtocolError) as caught:
        parse_protocol(text, source="lab.toml")
    return str(caught.value)


def test_examples_are_shipped_and_load() -> None:
    assert [p.name for p in EXAMPLES] == ["speed_rotation.toml", "step_distance_between.toml"]
    for path in EXAMPLES:
        protocol = load_protocol(path).protocol
        assert any(f.robot for f in protocol.factors)


def test_speed_levels_map_to_cruise_speed_in_every_condition() -> None:
    design = Design.from_protocol(parse_protocol(SPEED).protocol)
    assert [c.label for c in design.conditions] == [
        f"speed={s},rotation={r}" for s in ("slow", "normal", "fast") for r in ("on", "off")
    ]
    fast_off = design.condition("speed=fast,rotation=off")
    assert fast_off.overrides_dict() == {
        "planner.cruise_speed_mps": 0.8,
        "planner.rotation_enabled": False,
    }
    assert len(design.orders) == 6  # Williams over an even k: one square


def test_paper_factors_are_robot_overrides_and_nothing_else() -> None:
    design = Design.from_protocol(load_protocol(DEFAULT_PROTOCOL_PATH).protocol)
    assert {c.label: c.overrides_dict() for c in design.conditions} == {
        "rotation=on,slide=on": {"planner.rotation_enabled": True, "planner.slide_enabled": True},
        "rotation=on,slide=off": {"planner.rotation_enabled": True, "planner.slide_enabled": False},
        "rotation=off,slide=on": {"planner.rotation_enabled": False, "planner.slide_enabled": True},
        "rotation=off,slide=off": {
            "planner.rotation_enabled": False,
            "planner.slide_enabled": False,
        },
    }


def test_unknown_parameter_is_named_with_its_line() -> None:
    text = SPEED.replace(
        'fast = { "planner.cruise_speed_mps"', 'fast = { "planner.cruise_sped_mps"'
    )
    message = _refusal(text)
    line = _line_of(text, "planner.cruise_sped_mps")
    assert f"line {line}:" in message
    assert "planner.cruise_sped_mps" in message and "speed=fast" in message


def test_bad_value_is_named_with_its_line() -> None:
    text = SPEED.replace(
        'slow = { "planner.cruise_speed_mps" = 0.4 }',
        'slow = { "planner.cruise_speed_mps" = -0.4 }',
    )
    message = _refusal(text)
    assert f"line {_line_of(text, '= -0.4')}:" in message
    assert "planner.cruise_speed_mps" in message and "speed=slow" in message


def test_wrong_type_is_refused() -> None:
    text = PAPER.replace(
        'on = { "planner.rotation_enabled" = true }', 'on = { "planner.rotation_enabled" = "yes" }'
    )
    message = _refusal(text)
    assert "planner.rotation_enabled" in message
    line = _line_of(text, '= "yes"')
    assert f"line {line}:" in message


def test_two_factors_setting_the_same_parameter_are_refused() -> None:
    text = PAPER.replace('"planner.slide_enabled" = true', '"planner.rotation_enabled" = true')
    text = text.replace('"planner.slide_enabled" = false', '"planner.rotation_enabled" = false')
    message = _refusal(text)
    assert "'rotation' and 'slide' both set the robot's 'planner.rotation_enabled'" in message


def test_a_level_without_overrides_when_others_have_some_is_refused() -> None:
    text = SPEED.replace('normal = { "planner.cruise_speed_mps" = 0.6 }\n', "")
    message = _refusal(text)
    assert "['normal']" in message and "speed" in message
    robot_table = _line_of(text, "[factors.robot]")  # the speed factor's table
    assert f"line {robot_table}:" in message


def test_overrides_for_an_unknown_level_are_refused() -> None:
    text = SPEED.replace(
        'normal = { "planner.cruise_speed_mps" = 0.6 }',
        'normal = { "planner.cruise_speed_mps" = 0.6 }\nmedium = {}',
    )
    assert "unknown levels ['medium']" in _refusal(text)


def test_unquoted_dotted_keys_mean_the_same_parameter() -> None:
    text = SPEED.replace('"planner.cruise_speed_mps"', "planner.cruise_speed_mps")
    protocol = parse_protocol(text).protocol
    assert protocol.factors[0].robot["fast"] == {"planner.cruise_speed_mps": 0.8}


def test_empty_table_keeps_the_protocol_values() -> None:
    text = SPEED.replace('normal = { "planner.cruise_speed_mps" = 0.6 }', "normal = {}")
    design = Design.from_protocol(parse_protocol(text).protocol)
    assert design.condition("speed=normal,rotation=on").overrides_dict() == {
        "planner.rotation_enabled": True
    }


def test_a_design_needs_a_within_factor() -> None:
    text = re.sub(r'kind = "within"', 'kind = "between"', SPEED)
    assert "at least one within factor" in _refusal(text)


def test_level_names_cannot_break_condition_labels() -> None:
    text = SPEED.replace(
        'levels = ["slow", "normal", "fast"]', 'levels = ["slow", "nor,mal", "fast"]'
    )
    assert "may not be empty or hold ','" in _refusal(text)


def test_prediction_direction_must_name_the_factors_levels() -> None:
    text = SPEED.replace('direction = "slow > fast"', 'direction = "slow > quick"')
    assert "['quick'], not levels of 'speed'" in _refusal(text)


def test_protocols_from_before_the_mapping_still_load() -> None:
    # A study created before levels mapped to parameters stored this text; it must still run.
    old = re.sub(r"\[factors\.robot\][^\n]*\non = [^\n]*\noff = [^\n]*\n", "", PAPER)
    assert "[factors.robot]" not in old
    new_design = Design.from_protocol(parse_protocol(PAPER).protocol)
    old_design = Design.from_protocol(parse_protocol(old).protocol)
    assert old_design.conditions == new_design.conditions
    # ... and only that design: other factors without a mapping are read as written.
    raw = {"factors": [{"id": "speed", "levels": ["on", "off"]}]}
    assert upgrade_format_1(raw) is raw

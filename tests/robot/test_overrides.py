"""Parameter overrides (``robot/overrides.py``) and the robot Condition built on them."""

from __future__ import annotations

import math
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError, model_validator

from study_app.robot.controller import Controller
from study_app.robot.overrides import (
    OverrideError,
    apply_overrides,
    override_keys,
    validate_overrides,
)
from study_app.robot.params import DRIVE_SPEEDS, PlannerParams, RobotParams
from study_app.robot.types import Condition
from study_app.robot.world import World

KEYS = override_keys()
FLOAT_KEYS = sorted(k for k, spec in KEYS.items() if spec.kind == "float")


def test_the_keys_are_every_scalar_leaf_of_the_parameter_models() -> None:
    assert "planner.cruise_speed_mps" in KEYS and "perception.level" in KEYS
    assert KEYS["planner.rotation_enabled"].kind == "bool"
    assert KEYS["perception.level"].choices == ("lidar", "model", "ground_truth")
    assert "planner.yield_spot_back_m" not in KEYS  # a tuple: not a scalar override
    defaults = RobotParams()
    for key, spec in KEYS.items():
        section, name = key.split(".", 1)
        assert getattr(getattr(defaults, section), name) == spec.default, key
    # setting every key to its default changes nothing
    assert apply_overrides(defaults, {k: s.default for k, s in KEYS.items()}) == defaults


@pytest.mark.parametrize(
    ("overrides", "key", "words"),
    [
        ({"planner.cruise_sped_mps": 0.4}, "planner.cruise_sped_mps", "planner.cruise_speed_mps"),
        ({"cruise_speed_mps": 0.4}, "cruise_speed_mps", "did you mean planner.cruise_speed_mps"),
        ({"robot.planner.cruise_speed_mps": 0.4}, "robot.planner.cruise_speed_mps", "unknown"),
        ({"planner.cruise_speed_mps": -0.4}, "planner.cruise_speed_mps", "greater than 0"),
        ({"planner.cruise_speed_mps": "0.4"}, "planner.cruise_speed_mps", "valid number"),
        ({"planner.cruise_speed_mps": True}, "planner.cruise_speed_mps", "boolean"),
        ({"planner.cruise_speed_mps": math.inf}, "planner.cruise_speed_mps", "finite"),
        ({"planner.rotation_enabled": 1}, "planner.rotation_enabled", "true or false"),
        ({"planner.rotation_enabled": "yes"}, "planner.rotation_enabled", "true or false"),
        ({"planner.rotation_angle_deg": 120}, "planner.rotation_angle_deg", "less than or equal"),
        ({"perception.level": "radar"}, "perception.level", "'lidar', 'model'"),
        ({"perception.lidar_beams": 720.5}, "perception.lidar_beams", "integer"),
        ({"planner.yield_spot_back_m": 0.3}, "planner.yield_spot_back_m", "list parameter"),
        ({"planner": 0.3}, "planner", "whole section"),
        ({"planner.cruise_speed_mps": [0.4]}, "planner.cruise_speed_mps", "got list"),
    ],
)
def test_a_bad_override_is_refused_naming_its_key(
    overrides: dict[str, Any], key: str, words: str
) -> None:
    with pytest.raises(OverrideError) as caught:
        validate_overrides(overrides)
    assert caught.value.key == key
    assert words in caught.value.problem, caught.value.problem
    assert str(caught.value).startswith(f"{key}: ")


def test_values_are_normalised_and_sorted() -> None:
    got = validate_overrides({"planner.slide_enabled": False, "planner.cruise_speed_mps": 1})
    assert list(got) == ["planner.cruise_speed_mps", "planner.slide_enabled"]
    assert got["planner.cruise_speed_mps"] == 1.0 and isinstance(
        got["planner.cruise_speed_mps"], float
    )


class _CheckedParams(RobotParams):
    """A robot whose slide must not outrun its cruise (a cross-field check)."""

    @model_validator(mode="after")
    def _slide_not_faster(self) -> _CheckedParams:
        if self.planner.slide_speed_mps > self.planner.cruise_speed_mps:
            raise ValueError("slide_speed_mps must not exceed cruise_speed_mps")
        return self


def test_cross_field_validators_of_the_model_run() -> None:
    base = _CheckedParams()
    with pytest.raises(OverrideError) as caught:
        apply_overrides(base, {"planner.slide_speed_mps": 0.9})
    assert caught.value.key == "planner.slide_speed_mps"
    assert "must not exceed" in caught.value.problem
    ok = apply_overrides(base, {"planner.slide_speed_mps": 0.5})
    assert isinstance(ok, _CheckedParams) and ok.planner.slide_speed_mps == 0.5


@pytest.mark.parametrize(("section", "name"), DRIVE_SPEEDS)
def test_a_drive_speed_the_base_cannot_reach_is_refused_naming_both_limits(
    section: str, name: str
) -> None:
    """ "fast = 80" for 0.80 m/s would otherwise run, capped unseen, at the base's 1.5 m/s."""
    key = f"{section}.{name}"
    with pytest.raises(OverrideError) as caught:
        validate_overrides({key: 80.0})
    assert caught.value.key == key
    assert f"{key} = 80 m/s" in caught.value.problem
    assert "body.max_linear_speed_mps = 1.5 m/s" in caught.value.problem
    assert validate_overrides({key: 1.5}) == {key: 1.5}
    # a slower lab base lowers the limit for the robot's own defaults too
    with pytest.raises(ValidationError, match="max_linear_speed_mps = 0.2 m/s"):
        RobotParams.model_validate({"body": {"max_linear_speed_mps": 0.2}})


@settings(max_examples=150, deadline=None)
@given(
    key=st.sampled_from(FLOAT_KEYS),
    value=st.floats(allow_nan=False, allow_infinity=False, min_value=-1e3, max_value=1e3),
)
def test_a_float_override_is_refused_exactly_when_the_model_refuses_it(
    key: str, value: float
) -> None:
    # the oracle: the pydantic models themselves (the section's field constraints and the
    # whole model's cross-field checks), given the one value
    section, name = key.split(".", 1)
    try:
        RobotParams.model_validate({section: {name: value}})
        model_ok = True
    except ValidationError:
        model_ok = False
    try:
        params = apply_overrides(RobotParams(), {key: value})
    except OverrideError as error:
        assert not model_ok, error
        assert error.key == key
        return
    assert model_ok
    assert getattr(getattr(params, key.split(".")[0]), name) == value


def test_no_overrides_give_the_params_themselves() -> None:
    base = RobotParams()
    assert apply_overrides(base, {}) is base
    assert Condition().params(base) is base


def test_condition_equality_ignores_the_order_of_overrides() -> None:
    a = Condition("fast", (("planner.cruise_speed_mps", 0.8), ("planner.slide_enabled", False)))
    b = Condition("fast", (("planner.slide_enabled", False), ("planner.cruise_speed_mps", 0.8)))
    assert a == b and hash(a) == hash(b)
    assert Condition.from_dict(a.to_dict()) == a
    assert a.to_dict() == {
        "label": "fast",
        "overrides": {"planner.cruise_speed_mps": 0.8, "planner.slide_enabled": False},
    }
    assert a.params(RobotParams()).planner.cruise_speed_mps == 0.8
    assert a.rotation is True and a.slide is False


def test_a_bad_condition_is_refused_when_built() -> None:
    with pytest.raises(OverrideError, match="planner.cruise_speed_mps"):
        Condition("fast", (("planner.cruise_speed_mps", -1.0),))
    with pytest.raises(ValueError, match="twice"):
        Condition("x", (("planner.slide_enabled", False), ("planner.slide_enabled", True)))
    with pytest.raises(ValueError, match="label"):
        Condition(" ", ())


def test_the_papers_cells_and_their_older_json() -> None:
    cell = Condition.from_switches(rotation=False, slide=True)
    assert cell.label == "slide + no rotation"
    assert cell.override_map() == {"planner.rotation_enabled": False, "planner.slide_enabled": True}
    assert Condition.from_dict({"rotation": False, "slide": True}) == cell
    planner = cell.params(RobotParams()).planner
    assert (planner.rotation_enabled, planner.slide_enabled) == (False, True)


def test_the_controller_applies_each_condition_to_its_own_params(store: World) -> None:
    base = RobotParams(planner=PlannerParams(cruise_speed_mps=0.5))
    slow = Condition("slow", (("planner.cruise_speed_mps", 0.3), ("navigator.kp_angular", 1.5)))
    controller = Controller(world=store, params=base, condition=slow)
    assert controller.params.planner.cruise_speed_mps == 0.3
    assert controller.navigator.params.navigator.kp_angular == 1.5
    wide = Condition("wide angle", (("planner.rotation_angle_deg", 80.0),))
    turn_60_s = Controller(world=store, params=base, condition=Condition()).planner.turn_time_s
    controller.set_condition(wide)
    # the slow condition's overrides are gone: back to the robot's own params, plus 80 deg
    assert controller.params.planner.cruise_speed_mps == 0.5
    assert controller.safety.params.navigator.kp_angular == base.navigator.kp_angular
    assert controller.planner.params.planner.rotation_angle_deg == 80.0
    assert controller.planner.turn_time_s > turn_60_s
    controller.set_condition(Condition())
    assert controller.params == base

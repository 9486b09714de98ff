"""Regressions of the open-world defects of issue 21 (item 4): each as it was found, and the
class of fault behind it."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from study_app.cli.main import app
from study_app.robot.sim.scenario import ScenarioError, parse_scenario

PERSON = "[[people]]\nspeed_mps = 1.0\n"


@pytest.mark.parametrize("offset", [0.55, 0.7, -0.6])
def test_every_accepted_person_can_be_simulated(offset: float) -> None:
    # offset_m 0.5-0.7 once passed the file's validation and crashed when the run started:
    # the file now accepts exactly what makes a simulated person, and names the key
    with pytest.raises(ScenarioError, match=r"people\[0\]\.offset_m"):
        parse_scenario(f"[[people]]\noffset_m = {offset}\n")
    assert parse_scenario("[[people]]\noffset_m = 0.5\n").people[0].pedestrian_spec()


def test_a_bad_key_in_people_is_the_only_error_reported() -> None:
    with pytest.raises(ScenarioError) as caught:
        parse_scenario("[[people]]\nspeed = 1.0\n")
    message = str(caught.value)
    assert "people[0].speed: unknown key" in message
    assert "at least 1 item" not in message  # no spurious "people: too short"
    with pytest.raises(ScenarioError, match="people: required key is missing"):
        parse_scenario("seed = 1\n")


def simulate_json(*args: str) -> dict:
    result = CliRunner().invoke(app, ["simulate", "--json", *args])
    assert result.exit_code == 0, result.output
    return json.loads(result.output)


def test_flags_with_a_scenario_override_the_file() -> None:
    # --rotation, --slide, --seed were silently ignored with --scenario
    plain = simulate_json("--scenario", "two_people")
    assert plain["condition"] == {"rotation": True, "slide": True}
    overridden = simulate_json("--scenario", "two_people", "--rotation", "off", "--slide", "off")
    assert overridden["condition"] == {"rotation": False, "slide": False}
    other_seed = simulate_json("--scenario", "two_people", "--seed", "11")
    assert other_seed != plain


@pytest.mark.parametrize(
    ("flag", "value"),
    [("--human-speed", "1.0"), ("--human-side", "right"), ("--map", "senft2020_store")],
)
def test_flags_that_cannot_apply_to_a_scenario_are_refused(flag: str, value: str) -> None:
    result = CliRunner().invoke(app, ["simulate", "--scenario", "two_people", flag, value])
    assert result.exit_code == 2
    assert flag in result.output and "cannot apply" in result.output


def test_sensors_flag_for_a_crossing_and_a_scenario() -> None:
    crossing = simulate_json("--perception", "model", "--sensors", "pessimistic")
    assert crossing["moving_contacts"] == 0 and crossing["reached_goal"]
    nominal = simulate_json("--perception", "model")
    assert crossing != nominal  # the profile changed the run
    scenario = simulate_json("--scenario", "two_people", "--sensors", "pessimistic")
    assert scenario["moving_contacts"] == 0

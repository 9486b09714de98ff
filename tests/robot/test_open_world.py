"""Regressions of the open-world defects of issue 21 (item 4): each as it was found, and the
class of fault behind it."""

from __future__ import annotations

import json
import math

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
    assert plain["condition"]["overrides"] == {
        "planner.rotation_enabled": True,
        "planner.slide_enabled": True,
    }
    overridden = simulate_json("--scenario", "two_people", "--rotation", "off", "--slide", "off")
    assert overridden["condition"]["overrides"] == {
        "planner.rotation_enabled": False,
        "planner.slide_enabled": False,
    }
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


@pytest.mark.parametrize(
    ("rotation", "slide"), [("on", "on"), ("on", "off"), ("off", "on"), ("off", "off")]
)
def test_a_shopper_standing_on_the_goal_is_reported_and_waited_for_at_a_distance(
    rotation: str, slide: str
) -> None:
    # regression (issue 21): a shopper on the goal beyond the aisle counted as blocking the
    # aisle (wait, back out, loop the store) and the robot parked 10 cm from them
    from study_app.robot.contacts import body_gap_m
    from study_app.robot.sim.run import scenario_run, simulate

    for offset, stop_for in ((0.0, None), (0.1, None), (-0.1, 8.0)):
        text = (
            f'rotation = "{rotation}"\nslide = "{slide}"\nmax_s = 30\n[[people]]\n'
            f"speed_mps = 1.0\noffset_m = {offset}\nstop_after_m = 0.2\n"
            + ("" if stop_for is None else f"stop_for_s = {stop_for}\n")
        )
        result = simulate(scenario_run(parse_scenario(text)))
        m = result.metrics
        phases = {s.phase for s in result.samples}
        assert m.goal_occupied
        assert not phases & {"wait_standing", "back_out", "yield_outside", "blocked"}
        gaps = [
            body_gap_m(s.all_people()[0], s.robot_pose.x_m, s.robot_pose.y_m, 0.27)
            for s in result.samples
            if s.all_people()[0].behaviour == "stand"
        ]
        assert min(gaps) >= 0.45
        # once they leave, the robot goes on to its goal
        assert m.reached_goal == (stop_for is not None)
        assert m.moving_contacts == 0


FIVE_PEOPLE = """
[[people]]
offset_m = 0.1
speed_mps = 1.2
[[people]]
enter_s = 1.0
offset_m = -0.1
speed_mps = 1.0
[[people]]
enter_s = 2.0
from = "top"
offset_m = 0.1
speed_mps = 1.3
[[people]]
enter_s = 3.0
offset_m = 0.0
speed_mps = 1.4
[[people]]
enter_s = 4.0
from = "top"
offset_m = -0.12
speed_mps = 0.9
"""


@pytest.mark.parametrize(
    ("rotation", "slide"), [("on", "on"), ("on", "off"), ("off", "on"), ("off", "off")]
)
def test_five_people_from_both_ends_all_get_through(rotation: str, slide: str) -> None:
    # regression (issue 21, items 4 and 5): two people who stopped nose to nose each waited
    # behind the other for good; and the robot, arrived, stood in the aisle mouth that the
    # people behind it needed (pinned ~100 s)
    from study_app.robot.sim.run import scenario_run, simulate

    for seed in (0, 2):
        text = f'seed = {seed}\nrotation = "{rotation}"\nslide = "{slide}"\nmax_s = 90\n'
        m = simulate(scenario_run(parse_scenario(text + FIVE_PEOPLE))).metrics
        assert all(p.got_past for p in m.people), (seed, [p.got_past for p in m.people])
        assert m.reached_goal and not m.deadlock, seed
        assert m.moving_contacts == 0, seed


@pytest.mark.parametrize("speed", [0.35, 0.4])
@pytest.mark.parametrize(
    ("rotation", "slide"), [("on", "on"), ("on", "off"), ("off", "on"), ("off", "off")]
)
def test_a_slow_walker_is_not_taken_for_someone_standing(speed, rotation, slide) -> None:
    # regression (issue 21): a 0.3-0.4 m/s walker slows to ~0.2 m/s squeezing past, was taken
    # for a shopper standing, and the robot waited 10 s, backed out and looped the store
    from study_app.robot.sim.run import scenario_run, simulate

    text = (
        f'rotation = "{rotation}"\nslide = "{slide}"\nmax_s = 90\n[[people]]\n'
        f"speed_mps = {speed}\noffset_m = 0.1\n"
    )
    result = simulate(scenario_run(parse_scenario(text)))
    m = result.metrics
    phases = {s.phase for s in result.samples}
    assert "back_out" not in phases and "wait_standing" not in phases
    assert m.reached_goal and m.time_to_goal_s is not None and m.time_to_goal_s < 35.0
    if rotation == "on":
        assert m.rotation_timing == "in time"


@pytest.mark.parametrize(
    ("rotation", "slide"), [("on", "on"), ("on", "off"), ("off", "on"), ("off", "off")]
)
def test_a_0_3_mps_walker_squeezes_past_and_is_not_looped_round(rotation, slide) -> None:
    # regression (issue 21): the robot's social force held a 0.3 m/s walker still in front
    # of the robot at the wall, each waiting for the other; the robot then backed out and
    # looped the store (58 s)
    from study_app.robot.sim.run import scenario_run, simulate

    for offset in (0.1, 0.0):
        text = (
            f'rotation = "{rotation}"\nslide = "{slide}"\nmax_s = 90\n[[people]]\n'
            f"speed_mps = 0.3\noffset_m = {offset}\n"
        )
        result = simulate(scenario_run(parse_scenario(text)))
        m = result.metrics
        phases = {s.phase for s in result.samples}
        assert "back_out" not in phases and "yield_outside" not in phases, offset
        assert m.reached_goal and m.time_to_goal_s is not None and m.time_to_goal_s < 35.0
        assert m.contacts == 0 and all(p.got_past for p in m.people), offset


def test_a_robot_stuck_in_an_aisle_too_tight_for_it_says_so() -> None:
    # regression (issue 21): in a 0.60 m aisle the robot stalled 1.3 cm from a wall for 63 s
    # without reporting blocked. With the outer walls in routing's distance field, an aisle
    # the footprint and its wall clearance do not fit has no route: blocked at once, and
    # the robot does not set off; one it fits (0.62 m) is driven down its centre line
    from study_app.robot.sim.run import scenario_run, simulate

    text = "aisle_width_m = 0.6\nmax_s = 40\n[[people]]\nspeed_mps = 1.0\nenter_s = 30\n"
    result = simulate(scenario_run(parse_scenario(text)))
    m = result.metrics
    assert m.blocked and m.blocked_reason is not None
    assert "no route" in m.blocked_reason
    first = next(s.t_s for s in result.samples if s.phase == "blocked")
    assert first <= 0.5
    start = result.samples[0].robot_pose
    assert all(
        math.hypot(s.robot_pose.x_m - start.x_m, s.robot_pose.y_m - start.y_m) < 0.05
        for s in result.samples
    )
    text = text.replace("0.6", "0.62")
    m = simulate(scenario_run(parse_scenario(text))).metrics
    assert m.reached_goal and not m.blocked
    assert m.min_wall_clearance_m is not None and m.min_wall_clearance_m >= 0.02


@pytest.mark.parametrize("name", ["two_people", "three_people", "overtaking", "turning_back"])
def test_no_tracking_lost_without_a_fault_when_people_leave(name: str) -> None:
    # regression (issue 21): with model perception and no fault, tracking_lost_s read 5-20 s
    # in multi-person scenarios (a person leaving the scene latched the symptom)
    from study_app.robot.sim.run import scenario_run, simulate
    from study_app.robot.sim.scenario import load_scenario

    m = simulate(scenario_run(load_scenario(name))).metrics
    assert m.tracking_lost_s < 0.5


@pytest.mark.parametrize("width", [0.7, 0.8])
def test_backing_out_with_someone_behind_ends_with_everyone_through(width: float) -> None:
    # regression (issue 21): back_out reversed into a person behind the robot; with the
    # safety layer it stopped instead, and robot, walker ahead and person behind all waited
    # for good - the person behind (at most 2 m into the aisle) now steps back out of its way
    from study_app.robot.sim.run import scenario_run, simulate

    for seed, enter in ((0, 0.0), (1, 1.0), (2, 3.0)):
        text = (
            f"seed = {seed}\naisle_width_m = {width}\nmax_s = 90\n"
            "[[people]]\nspeed_mps = 1.0\noffset_m = 0.05\nenter_s = 2.0\n"
            f'[[people]]\nfrom = "top"\nspeed_mps = 0.8\nenter_s = {enter}\n'
        )
        m = simulate(scenario_run(parse_scenario(text))).metrics
        assert m.moving_contacts == 0, seed
        assert m.reached_goal and all(p.got_past for p in m.people), (seed, m.blocked_reason)

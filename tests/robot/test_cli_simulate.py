"""``study-app simulate``: exit codes, the --json keys, the plot and the animation."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from study_app.cli.main import app

ISSUE_KEYS = {
    "condition",
    "collision",
    "min_clearance_m",
    "step_start_distance_m",
    "step_side",
    "rotation_start_s",
    "rotation_start_t_cross_s",
    "crossing_s",
    "heading_at_crossing_deg",
    "max_heading_deg",
    "rotation_done_before_crossing_s",
    "robot_speed_at_crossing_mps",
    "slide_distance_m",
    "robot_stopped_s",
    "lateral_jitter_m",
    "returned_to_middle",
    "reached_goal",
    "time_to_goal_s",
    "person_min_speed_mps",
    "person_waited_s",
}

BASE = ["simulate", "--human-speed", "1.2", "--human-side", "left", "--seed", "1"]


def invoke(*args: str):
    return CliRunner().invoke(app, [*BASE, *args])


@pytest.mark.parametrize(("rotation", "slide"), [("on", "on"), ("off", "off")])
def test_json_has_every_key_of_the_issue(rotation: str, slide: str) -> None:
    result = invoke("--rotation", rotation, "--slide", slide, "--json")
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert set(data) >= ISSUE_KEYS
    assert data["condition"]["overrides"] == {
        "planner.rotation_enabled": rotation == "on",
        "planner.slide_enabled": slide == "on",
    }
    assert data["collision"] is False and data["reached_goal"] is True
    if rotation == "off":
        assert data["rotation_start_s"] is None and data["rotation_start_t_cross_s"] is None
    else:
        assert data["rotation_start_t_cross_s"] <= 1.8


def test_same_seed_same_json() -> None:
    assert invoke("--json").stdout == invoke("--json").stdout


def test_bad_input_exits_2_with_a_message() -> None:
    result = CliRunner().invoke(app, ["simulate", "--human-speed", "9"])
    assert result.exit_code == 2
    assert "--human-speed" in result.stderr
    result = CliRunner().invoke(app, ["simulate", "--human-side", "middle"])
    assert result.exit_code == 2
    result = invoke("--aisle", "middle")
    assert result.exit_code == 2 and "unknown aisle" in result.stderr
    result = invoke("--plot", "out.jpg")
    assert result.exit_code == 2 and ".png" in result.stderr
    result = invoke("--map", "/no/such/map.toml")
    assert result.exit_code == 2 and "not found" in result.stderr


def test_text_output_lists_the_metrics() -> None:
    result = invoke()
    assert result.exit_code == 0
    assert "crossing_s" in result.stdout and "min_clearance_m" in result.stdout


@pytest.mark.slow
def test_plot_and_animations_are_written(tmp_path) -> None:
    from PIL import Image

    png = tmp_path / "crossing.png"
    gif = tmp_path / "crossing.gif"
    html = tmp_path / "crossing.html"
    result = invoke("--plot", str(png), "--animate", str(gif), "--json")
    assert result.exit_code == 0, result.output
    json.loads(result.stdout)  # still exactly one JSON object
    with Image.open(png) as image:
        assert image.format == "PNG" and image.size[0] >= 1000
    with Image.open(gif) as image:
        assert image.format == "GIF" and image.n_frames > 20
    result = invoke("--animate", str(html))
    assert result.exit_code == 0
    assert "<script" in html.read_text(encoding="utf-8")


SCENARIO_KEYS = ISSUE_KEYS | {
    "collision",
    "min_clearance_m",
    "min_wall_clearance_m",
    "reached_goal",
    "time_to_goal_s",
    "blocked",
    "blocked_reason",
    "people",
    "path_length_m",
    "path_efficiency",
    "max_jerk_mps3",
    "min_time_to_collision_s",
    "personal_space_s",
    "intimate_space_s",
    "robot_speed_near_people_mps",
    "deadlock",
}


def test_scenario_file_json_has_every_key_and_one_entry_per_person(tmp_path) -> None:
    path = tmp_path / "two.toml"
    path.write_text(
        'aisle = "left"\nrotation = "on"\nslide = "off"\nseed = 3\nmax_s = 60\n'
        "[[people]]\noffset_m = 0.12\nspeed_mps = 1.2\n"
        "[[people]]\nenter_s = 1.5\noffset_m = 0.12\n",
        encoding="utf-8",
    )
    result = CliRunner().invoke(app, ["simulate", "--scenario", str(path), "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert set(data) >= SCENARIO_KEYS
    assert data["condition"]["overrides"] == {
        "planner.rotation_enabled": True,
        "planner.slide_enabled": False,
    }
    assert len(data["people"]) == 2
    for person in data["people"]:
        assert set(person) >= {"collision", "min_clearance_m", "got_past", "delay_s"}
        assert person["got_past"] is True and person["collision"] is False
    assert data["collision"] is False and data["reached_goal"] is True
    assert data["blocked"] is False and data["blocked_reason"] is None


def test_scenario_bad_keys_are_all_named(tmp_path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(
        'aisel = "left"\nrotation = "maybe"\n[[people]]\nspeed_mps = 9\nfrom = "side"\n'
        "colour = 'red'\n",
        encoding="utf-8",
    )
    result = CliRunner().invoke(app, ["simulate", "--scenario", str(path)])
    assert result.exit_code == 2
    for key in ("aisel", "rotation", "people[0].speed_mps", "people[0].from", "people[0].colour"):
        assert key in result.stderr, key
    assert "unknown key" in result.stderr
    missing = CliRunner().invoke(app, ["simulate", "--scenario", str(tmp_path / "none.toml")])
    assert missing.exit_code == 2 and "not found" in missing.stderr
    nobody = tmp_path / "nobody.toml"
    nobody.write_text('aisle = "left"\n', encoding="utf-8")
    result = CliRunner().invoke(app, ["simulate", "--scenario", str(nobody)])
    assert result.exit_code == 2 and "people" in result.stderr
    aisle = tmp_path / "aisle.toml"
    aisle.write_text('aisle = "middle"\n[[people]]\n', encoding="utf-8")
    result = CliRunner().invoke(app, ["simulate", "--scenario", str(aisle)])
    assert result.exit_code == 2 and "unknown aisle" in result.stderr


def test_bundled_scenarios_load_and_a_relative_map_resolves(tmp_path) -> None:
    from study_app.robot.sim.scenario import bundled_scenario_names, load_scenario, scenario_world
    from study_app.robot.world import bundled_map_names

    names = bundled_scenario_names()
    assert {"standing_shopper", "two_people", "narrow_corridor", "overtaking"} <= set(names)
    for name in names:
        assert load_scenario(name).scenario.people
    import shutil
    from importlib import resources

    source = resources.files("study_app.robot") / "maps" / f"{bundled_map_names()[0]}.toml"
    shutil.copy(str(source), tmp_path / "my_store.toml")
    (tmp_path / "s.toml").write_text('map = "my_store.toml"\n[[people]]\n', encoding="utf-8")
    world = scenario_world(load_scenario(tmp_path / "s.toml"))
    assert world.aisle("left").width_m == pytest.approx(0.95)


@pytest.mark.slow
def test_scenario_plot_and_animation(tmp_path) -> None:
    from PIL import Image

    png = tmp_path / "s.png"
    gif = tmp_path / "s.gif"
    result = CliRunner().invoke(
        app,
        ["simulate", "--scenario", "two_people", "--plot", str(png), "--animate", str(gif)],
    )
    assert result.exit_code == 0, result.output
    assert "people" not in result.stdout.split("person 1")[0] or "person 1" in result.stdout
    with Image.open(png) as image:
        assert image.format == "PNG" and image.size[0] >= 1000
    with Image.open(gif) as image:
        assert image.format == "GIF" and image.n_frames > 20

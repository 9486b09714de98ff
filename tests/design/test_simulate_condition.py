"""``study-app simulate --protocol FILE --condition LABEL``: the robot runs a design's condition."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from study_app.cli.main import app
from study_app.resources import protocols_dir

SPEED = str(protocols_dir() / "examples" / "speed_rotation.toml")
BETWEEN = str(protocols_dir() / "examples" / "step_distance_between.toml")


def _simulate(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(app, ["simulate", "--perception", "model", "--json", *args])
    return result.exit_code, result.stdout, result.stderr


def test_a_condition_runs_with_its_levels_overrides() -> None:
    code, out, err = _simulate("--protocol", SPEED, "--condition", "speed=slow,rotation=off")
    assert code == 0, err
    report = json.loads(out)
    assert report["condition"] == {
        "label": "speed=slow,rotation=off",
        "overrides": {"planner.cruise_speed_mps": 0.4, "planner.rotation_enabled": False},
    }
    assert report["rotation_start_s"] is None  # rotation off
    fast = json.loads(_simulate("--protocol", SPEED, "--condition", "rotation=off,speed=fast")[1])
    assert fast["condition"]["label"] == "speed=fast,rotation=off"  # protocol order
    assert fast["time_to_goal_s"] < report["time_to_goal_s"]  # 0.8 m/s against 0.4 m/s


def test_a_between_design_needs_the_group_and_bad_labels_are_named() -> None:
    code, _out, err = _simulate("--protocol", BETWEEN, "--condition", "rotation=on")
    assert code == 2 and "does not give step_distance (step_distance=far|near)" in err
    code, out, _err = _simulate(
        "--protocol", BETWEEN, "--condition", "step_distance=near,rotation=on"
    )
    assert code == 0
    assert json.loads(out)["condition"]["overrides"]["planner.step_start_distance_m"] == 2.5
    code, _out, err = _simulate("--protocol", SPEED, "--condition", "speed=quick,rotation=on")
    assert code == 2 and "'quick' is not a level of 'speed'" in err
    code, _out, err = _simulate("--protocol", SPEED, "--condition", "x=1", "--rotation", "off")
    assert code == 2 and "--rotation/--slide cannot apply" in err

"""Sensor faults of the LiDAR pipeline: what the robot then does, what the metrics and the
study app's condition check say; and ``study-app simulate`` with ``--perception lidar``."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from study_app.cli.main import app
from study_app.robot.condition_check import check_condition
from study_app.robot.perception import SensorFaults
from study_app.robot.sim.pedestrian import PedestrianSpec
from study_app.robot.sim.run import SimRun, simulate
from study_app.robot.types import Condition

LIDAR_KEYS = {
    "localisation_rmse_m",
    "localisation_heading_rmse_deg",
    "tracking_position_rmse_m",
    "tracking_velocity_rmse_mps",
}


def crossing(store, faults: SensorFaults | None, seed: int = 0):
    condition = Condition.from_switches(rotation=True, slide=True)
    result = simulate(
        SimRun(
            world=store,
            condition=condition,
            walker=PedestrianSpec(speed_mps=1.2),
            seed=seed,
            perception="lidar",
            faults=faults,
        )
    )
    check = check_condition(condition=condition, metrics=result.metrics, samples=result.samples)
    return result, check


def test_healthy_lidar_run_shows_the_condition_and_no_symptom(store) -> None:
    result, check = crossing(store, None)
    assert check.shown and check.sensing_ok, check.reasons
    assert result.metrics.tracking_lost_s == 0.0


@pytest.mark.parametrize("seed", [0, 1])
def test_heavy_beam_dropout_is_seen_by_the_check(store, seed) -> None:
    result, check = crossing(store, SensorFaults(beam_dropout_probability=0.97), seed)
    assert result.metrics.tracking_lost_s > 1.0
    assert not check.sensing_ok
    assert any("lost track of the person" in r for r in check.reasons)
    assert "beam_dropout" in check.details["faults_injected"]


def test_heavy_beam_dropout_can_make_the_robot_miss_its_rotation(store) -> None:
    # with 3% of the beams the person is seen late and patchily: the turn mostly does not
    # happen (which seeds miss it moves with the walker's and the tracker's models: 3 of
    # these 4 in issue 21), and the condition check says so every time
    missed = 0
    for seed in (0, 1, 2, 3):
        result, check = crossing(store, SensorFaults(beam_dropout_probability=0.97), seed=seed)
        heading = result.metrics.heading_at_crossing_deg
        if heading is not None and heading >= 50.0:
            continue
        missed += 1
        assert not check.shown
        if heading is not None:  # a crossing that happened without the turn
            assert any("turned only" in r for r in check.reasons), check.reasons
    assert missed >= 2


def test_frozen_scan_is_seen_as_lost_tracking(store) -> None:
    result, check = crossing(store, SensorFaults(scan_frozen_s=2.0))
    assert 1.0 < result.metrics.tracking_lost_s < 3.0
    assert any("lost track" in r for r in check.reasons)
    frozen = [s for s in result.samples if "scan_frozen" in s.faults_active]
    assert 15 <= len(frozen) <= 25  # 2 s at 10 Hz
    # the localisation dead-reckons through it
    assert all(s.localisation.distance_to(s.robot_pose) < 0.1 for s in frozen)


def test_heavy_slip_is_a_localisation_jump_for_the_check(store) -> None:
    result, check = crossing(store, SensorFaults(odometry_slip_m=1.0))
    assert result.metrics.localisation_jumps >= 1
    assert not check.sensing_ok
    assert any("localisation jumped" in r for r in check.reasons)


def test_late_scans_are_matched_where_they_were_taken(store) -> None:
    result, check = crossing(store, SensorFaults(scan_delay_s=0.3))
    errors = [s.localisation.distance_to(s.robot_pose) for s in result.samples]
    assert max(errors) < 0.08  # without compensation 0.3 s at 0.6 m/s would be 18 cm
    assert check.shown


def test_a_shopper_hiding_the_person_is_seen_by_the_tracker(store) -> None:
    result, check = crossing(store, SensorFaults(occlusion_s=2.5), seed=1)
    assert any("occlusion" in s.faults_active for s in result.samples)
    # someone else appeared in front of the person: two tracks at once for a while
    assert max(len(s.people) for s in result.samples) >= 2
    assert result.metrics.tracking_lost_s > 0.5
    assert not check.sensing_ok


def invoke(*args: str):
    return CliRunner().invoke(app, ["simulate", "--seed", "1", *args])


def test_cli_lidar_json_has_the_accuracy_keys() -> None:
    result = invoke("--perception", "lidar", "--json")
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert set(data) >= LIDAR_KEYS
    assert data["perception"] == "lidar"
    assert data["localisation_rmse_m"] < 0.03
    assert data["tracking_position_rmse_m"] < 0.08
    assert "localisation_converged_s" not in data


def test_cli_default_is_lidar_and_model_has_no_accuracy_keys() -> None:
    default = json.loads(invoke("--json").stdout)
    assert default["perception"] == "lidar"
    model = json.loads(invoke("--perception", "model", "--json").stdout)
    assert model["perception"] == "model"
    assert not LIDAR_KEYS & set(model)


def test_cli_unknown_initial_pose_reports_convergence() -> None:
    result = invoke("--perception", "lidar", "--initial-pose", "unknown", "--json")
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["localisation_converged_s"] is not None
    assert data["localisation_converged_s"] <= 5.0


def test_cli_sensor_fault_reaches_the_run() -> None:
    result = invoke("--sensor-fault", "dropout:0.97", "--json")
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["tracking_lost_s"] > 1.0


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--sensor-fault", "smoke"], "unknown sensor fault"),
        (["--sensor-fault", "delay:soon"], "not a number"),
        (["--sensor-fault", "dropout:2"], "out of range"),
        (["--perception", "model", "--sensor-fault", "frozen"], "need --perception lidar"),
        (["--perception", "model", "--initial-pose", "unknown"], "needs --perception lidar"),
    ],
)
def test_cli_bad_fault_or_level_is_exit_2_naming_the_problem(args, message) -> None:
    result = invoke(*args)
    assert result.exit_code == 2
    assert message in result.output


@pytest.mark.slow
def test_cli_plot_writes_estimate_vs_truth_and_animation_with_scan(tmp_path) -> None:
    png = tmp_path / "run.png"
    gif = tmp_path / "run.gif"
    result = invoke("--perception", "lidar", "--plot", str(png), "--animate", str(gif))
    assert result.exit_code == 0, result.output
    beliefs = tmp_path / "run-perception.png"
    assert png.stat().st_size > 10_000 and beliefs.stat().st_size > 10_000
    assert gif.stat().st_size > 10_000
    assert str(beliefs) in result.output

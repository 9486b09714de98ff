"""Honest sensors: range finders with noise, age and dropout, the [sensors] profile, and the
crossing's properties under the pessimistic profile (issue 21, item 3)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from pydantic import ValidationError

from study_app.robot.navigator import Contact
from study_app.robot.params import RobotParams
from study_app.robot.perception.evaluation import perception_accuracy
from study_app.robot.sim.base import BaseParams
from study_app.robot.sim.pedestrian import PedestrianSpec
from study_app.robot.sim.range_finders import RangeFinderParams, SimulatedRangeFinders
from study_app.robot.sim.run import SimRun, simulate
from study_app.robot.sim.scenario import ScenarioError, parse_scenario
from study_app.robot.sim.sensor_profile import SensorProfile, apply_sensor_profile
from study_app.robot.types import Condition

CONDITIONS = [
    Condition.from_switches(rotation=r, slide=s) for r in (True, False) for s in (True, False)
]


def readings(params: RangeFinderParams, gaps: list[float], seed: int = 0) -> list[list[float]]:
    finders = SimulatedRangeFinders(params=params, dt_s=0.1, rng=np.random.default_rng(seed))
    return [[c.clearance_m for c in finders.read((Contact(g, 1.0, 0.0),))] for g in gaps]


def test_exact_by_default() -> None:
    gaps = [0.30, 0.25, 0.20]
    assert readings(RangeFinderParams(), gaps) == [[g] for g in gaps]


def test_noise_has_the_stated_spread() -> None:
    out = readings(RangeFinderParams(noise_m=0.01), [0.2] * 4000)
    values = np.array([r[0] for r in out])
    assert values.mean() == pytest.approx(0.2, abs=0.001)
    assert values.std() == pytest.approx(0.01, rel=0.05)


def test_age_delivers_the_gap_of_that_long_ago() -> None:
    gaps = [1.0 - 0.1 * k for k in range(8)]  # closing 0.1 m per tick
    out = readings(RangeFinderParams(age_s=0.2), gaps)
    assert [r[0] for r in out[2:]] == pytest.approx(gaps[:-2])


def test_dropout_loses_that_share_of_readings() -> None:
    out = readings(RangeFinderParams(dropout=0.2), [0.3] * 5000)
    lost = sum(1 for r in out if not r) / len(out)
    assert lost == pytest.approx(0.2, abs=0.02)


def test_pessimistic_profile_values_and_single_overrides() -> None:
    pessimistic = SensorProfile(profile="pessimistic")
    assert pessimistic.value("range_noise_m") == 0.01
    assert pessimistic.value("range_age_s") == 0.1
    assert pessimistic.value("base_latency_s") == 0.15
    assert pessimistic.value("localisation_error_m") == 0.03
    assert SensorProfile(profile="pessimistic", range_noise_m=0.02).value("range_noise_m") == 0.02
    assert SensorProfile(range_age_s=0.3).value("range_age_s") == 0.3
    assert SensorProfile().value("range_noise_m") is None


def test_the_robot_is_told_what_a_lab_would_measure() -> None:
    params, base = RobotParams(), BaseParams()
    setup = apply_sensor_profile(SensorProfile(profile="pessimistic"), params=params, base=base)
    assert setup.base.latency_s == 0.15
    extra = 0.15 - base.latency_s
    assert setup.params.navigator.base_lag_s == pytest.approx(params.navigator.base_lag_s + extra)
    assert setup.params.safety.sensor_age_s == 0.1
    assert setup.range_finders == RangeFinderParams(noise_m=0.01, age_s=0.1)
    assert setup.localisation_error_m == 0.03
    braking = apply_sensor_profile(SensorProfile(braking_decel_mps2=0.5), params=params, base=base)
    assert braking.params.body.max_linear_accel_mps2 == 0.5
    unchanged = apply_sensor_profile(None, params=params, base=base)
    assert (unchanged.params, unchanged.base) == (params, base)


def test_sensors_table_in_a_scenario_file_and_its_errors() -> None:
    text = '[sensors]\nprofile = "pessimistic"\nrange_dropout = 0.05\n[[people]]\nspeed_mps = 1.0\n'
    scenario = parse_scenario(text)
    assert scenario.sensors.profile == "pessimistic"
    assert scenario.sensors.value("range_dropout") == 0.05
    with pytest.raises(ScenarioError, match="profile"):
        parse_scenario('[sensors]\nprofile = "rosy"\n[[people]]\nspeed_mps = 1.0\n')
    with pytest.raises(ScenarioError, match="range_noise"):
        parse_scenario("[sensors]\nrange_noise = 0.01\n[[people]]\nspeed_mps = 1.0\n")
    with pytest.raises(ValidationError):
        SensorProfile(base_latency_s=-0.1)


@pytest.mark.slow
@pytest.mark.parametrize(
    "condition", CONDITIONS, ids=lambda c: f"rot{int(c.rotation)}-slide{int(c.slide)}"
)
def test_pessimistic_crossing_keeps_its_properties(condition) -> None:
    """Nobody touched, the shelf 2 cm off at least, the turn 50-70 degrees at the crossing,
    the tracker's velocity within 0.10 m/s RMS - with the LiDAR pipeline, 1 cm range noise,
    0.1 s old readings, 0.15 s base latency and 3 cm extra localisation error."""
    profile = SensorProfile(profile="pessimistic")
    for speed, side, seed in itertools.product((0.8, 1.6), ("left", "right", "same"), (0,)):
        run = SimRun(
            condition=condition,
            walker=PedestrianSpec(speed_mps=speed, side=side),
            seed=seed,
            perception="lidar",
            sensors=profile,
        )
        result = simulate(run)
        m = result.metrics
        label = (speed, side, seed)
        assert not m.collision and m.contacts == 0, label
        # the tracker's velocity bound holds here too (180 such runs, 0.8-1.6 m/s x seeds
        # 0-4: worst 0.095 m/s RMS)
        accuracy = perception_accuracy(result.samples, world=result.world)
        velocity_rms = accuracy.tracking_velocity_rmse_mps
        assert velocity_rms is not None and velocity_rms <= 0.10, (label, velocity_rms)
        assert m.min_wall_clearance_m is not None and m.min_wall_clearance_m >= 0.02, label
        if condition.rotation:
            assert m.heading_at_crossing_deg is not None, label
            assert 50.0 <= m.heading_at_crossing_deg <= 70.0, label
        assert m.reached_goal, label

"""Monte Carlo localisation on the simulated LiDAR: accuracy, global convergence, recovery."""

from __future__ import annotations

import math

import numpy as np
import pytest

from study_app.robot.params import PerceptionParams, RobotParams
from study_app.robot.perception import LikelihoodField, MonteCarloLocalisation, OdometryDelta
from study_app.robot.perception.evaluation import perception_accuracy
from study_app.robot.sim.pedestrian import PedestrianSpec
from study_app.robot.sim.run import SimRun, simulate
from study_app.robot.sim.sensors import SimulatedLidarSensing
from study_app.robot.types import Condition, PersonState, Pose

SEEDS = (0, 1, 2)


def drive_down_the_aisle(store, seed: int, *, known: bool = True):
    """A scripted drive down the left aisle at 0.6 m/s with a wobble; a person walks up."""
    start = Pose(0.475, 7.9, -math.pi / 2)
    sensing = SimulatedLidarSensing(
        world=store,
        params=RobotParams(),
        seed=np.random.SeedSequence(seed),
        start_pose=start,
        known_start=known,
    )
    errors, headings, out = [], [], []
    for k in range(110):
        t = 0.1 * k
        truth = Pose(
            0.475 + 0.1 * math.sin(0.8 * t),
            7.9 - 0.6 * t,
            -math.pi / 2 + 0.15 * math.sin(0.5 * t),
        )
        person_y = 0.9 + 1.0 * t
        people = []
        if person_y < truth.y_m - 0.6:
            people = [PersonState(0.7, person_y, math.pi / 2, 0.0, 1.0)]
        sensed = sensing.sense(t_s=t, truth=truth, people=people)
        out.append((t, truth, sensed.pose))
        if store.aisle_containing(truth.x_m, truth.y_m) is not None:
            errors.append(sensed.pose.distance_to(truth))
            headings.append(math.degrees(abs(sensed.pose.theta_rad - truth.theta_rad)))
    return np.array(errors), np.array(headings), out


@pytest.mark.parametrize("seed", SEEDS)
def test_pose_held_to_3_cm_and_1_degree_rms_in_the_aisle(store, seed: int) -> None:
    errors, headings, _ = drive_down_the_aisle(store, seed)
    assert len(errors) > 80
    assert np.sqrt(np.mean(errors**2)) < 0.03
    assert np.sqrt(np.mean(headings**2)) < 1.0
    assert errors.max() < 0.08


@pytest.mark.parametrize("seed", SEEDS)
def test_a_lost_robot_localises_itself_within_5_s(store, seed: int) -> None:
    result = simulate(
        SimRun(
            world=store,
            condition=Condition(),
            walker=PedestrianSpec(speed_mps=1.2),
            seed=seed,
            perception="lidar",
            initial_pose="unknown",
        )
    )
    accuracy = perception_accuracy(result.samples, world=store)
    assert accuracy.localisation_converged_s is not None
    assert accuracy.localisation_converged_s <= 5.0
    assert accuracy.localisation_rmse_m is not None and accuracy.localisation_rmse_m < 0.03
    m = result.metrics
    assert not m.collision and m.reached_goal


def test_global_initialisation_spreads_particles_over_the_free_space(store, field) -> None:
    params = PerceptionParams()
    mcl = MonteCarloLocalisation(field=field, params=params, rng=np.random.default_rng(0))
    mcl.set_unknown()
    p = mcl.particles
    assert len(p) == params.mcl_max_particles
    # everywhere in the store's free space: both aisles and both corridors, no shelf
    assert all(store.is_free(x, y) for x, y in p[:500, :2])
    assert (p[:, 0] < 0.95).mean() > 0.1 and (p[:, 0] > 2.95).mean() > 0.1
    assert (p[:, 1] > 7.5).mean() > 0.1 and (p[:, 1] < 1.5).mean() > 0.1
    assert np.std(np.cos(p[:, 2])) > 0.6  # every heading


def test_kld_uses_few_particles_when_sure_and_many_when_not(store, field) -> None:
    params = PerceptionParams()
    sensing = SimulatedLidarSensing(
        world=store,
        params=RobotParams(perception=params),
        seed=np.random.SeedSequence(3),
        start_pose=Pose(0.475, 7.9, -math.pi / 2),
        known_start=False,
    )
    counts = []
    for k in range(30):
        sensing.sense(t_s=0.1 * k, truth=Pose(0.475, 7.9, -math.pi / 2), people=[])
        counts.append(len(sensing.perception.mcl.particles))
    assert counts[0] > 2 * params.mcl_particles  # uncertain: more particles
    assert counts[-1] == params.mcl_particles  # one tight cloud: the floor


def test_recovers_after_heavy_wheel_slip(store) -> None:
    from study_app.robot.perception import SensorFaults

    result = simulate(
        SimRun(
            world=store,
            condition=Condition(),
            walker=PedestrianSpec(speed_mps=1.2),
            seed=0,
            perception="lidar",
            faults=SensorFaults(odometry_slip_m=1.0),
        )
    )
    errors = [s.localisation.distance_to(s.robot_pose) for s in result.samples if s.localisation]
    assert max(errors) > 0.5  # the slip threw the estimate off ...
    assert errors[-1] < 0.05  # ... and the filter found the robot again
    assert result.metrics.localisation_jumps >= 1  # the visible symptom
    assert not result.metrics.collision


def test_odometry_only_when_no_scan_arrives(field) -> None:
    mcl = MonteCarloLocalisation(
        field=field, params=PerceptionParams(), rng=np.random.default_rng(0)
    )
    mcl.set_pose(Pose(0.475, 4.0, -math.pi / 2))
    est = mcl.update(scan=None, odom=OdometryDelta(0.5, 0.0, 0.0))
    assert (est.pose.x_m, est.pose.y_m) == pytest.approx((0.475, 3.5), abs=0.02)


def test_field_from_a_plain_occupancy_grid() -> None:
    occupied = np.zeros((50, 50), dtype=bool)
    occupied[0, :] = occupied[-1, :] = occupied[:, 0] = occupied[:, -1] = True
    f = LikelihoodField.from_occupancy(
        occupied=occupied, resolution_m=0.1, origin_x_m=-2.5, origin_y_m=-2.5
    )
    # the wall cells span x in [-2.5, -2.4]: their inner edge is 0.5 m from x = -1.9
    assert f.distance_at(np.array([-1.9]), np.array([0.0]))[0] == pytest.approx(0.5, abs=0.051)
    assert f.distance_at(np.array([10.0]), np.array([0.0]))[0] == f.max_distance_m
    with pytest.raises(ValueError, match="no occupied cell"):
        LikelihoodField.from_occupancy(
            occupied=np.zeros((3, 3), bool), resolution_m=0.1, origin_x_m=0, origin_y_m=0
        )

"""The scan types and the simulated sensors: ray casting, odometry error, faults."""

from __future__ import annotations

import math

import numpy as np
import pytest

from study_app.robot.perception import LaserScan, OdometryDelta, SensorMount
from study_app.robot.perception.faults import parse_sensor_faults
from study_app.robot.sim.sensors import SimulatedLidar, WheelOdometry
from study_app.robot.types import PersonState, Pose


def lidar(store, *, noise_m: float = 0.0, beams: int = 720, mount=None) -> SimulatedLidar:
    return SimulatedLidar(
        world=store,
        beams=beams,
        range_m=30.0,
        noise_m=noise_m,
        mount=mount or SensorMount(),
        rng=np.random.default_rng(0),
    )


def beam(scan: LaserScan, angle_rad: float) -> float:
    i = int(round((angle_rad - scan.angle_min_rad) / scan.angle_increment_rad)) % len(scan.ranges_m)
    return float(scan.ranges_m[i])


def test_scan_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="non-empty"):
        LaserScan(ranges_m=np.array([]), angle_min_rad=0.0, angle_increment_rad=0.1)
    with pytest.raises(ValueError, match="angle_increment_rad"):
        LaserScan(ranges_m=np.ones(3), angle_min_rad=0.0, angle_increment_rad=0.0)


def test_odometry_delta_between_and_apply_round_trip() -> None:
    a = Pose(1.0, 2.0, 0.3)
    b = Pose(1.4, 2.5, 0.9)
    delta = OdometryDelta.between(a, b)
    back = delta.apply(a)
    assert (back.x_m, back.y_m, back.theta_rad) == pytest.approx((b.x_m, b.y_m, b.theta_rad))
    # body frame: moving along the robot's own heading is pure forward motion
    fwd = OdometryDelta.between(Pose(0, 0, math.pi / 2), Pose(0, 1, math.pi / 2))
    assert (fwd.dx_m, fwd.dy_m) == pytest.approx((1.0, 0.0))


def test_lidar_ranges_match_the_walls_exactly(store) -> None:
    scan = lidar(store).scan(robot=Pose(0.475, 4.5, -math.pi / 2), people=[], t_s=0.0)
    assert len(scan.ranges_m) == 720
    assert math.degrees(scan.angle_increment_rad) == pytest.approx(0.5)
    # facing south in the left aisle: the shelf face is to the robot's left (east)
    assert beam(scan, math.pi / 2) == pytest.approx(0.475, abs=1e-6)
    assert beam(scan, -math.pi / 2) == pytest.approx(0.475, abs=1e-6)
    assert beam(scan, 0.0) == pytest.approx(4.5, abs=1e-6)  # the south wall
    assert beam(scan, math.pi) == pytest.approx(4.5, abs=1e-6)  # the north wall


def test_lidar_sees_a_body_ellipse_and_it_hides_the_wall_behind(store) -> None:
    robot = Pose(0.475, 4.5, -math.pi / 2)
    person = PersonState(x_m=0.475, y_m=2.5, heading_rad=math.pi / 2, vx_mps=0, vy_mps=0)
    scan = lidar(store).scan(robot=robot, people=[person], t_s=0.0)
    # chest 0.25 m deep: the front is 0.125 m before the centre
    assert beam(scan, 0.0) == pytest.approx(2.0 - 0.125, abs=1e-6)
    turned = PersonState(
        x_m=0.475,
        y_m=2.5,
        heading_rad=math.pi / 2,
        vx_mps=0,
        vy_mps=0,
        shoulder_turn_rad=math.pi / 2,
    )
    scan = lidar(store).scan(robot=robot, people=[turned], t_s=0.0)
    assert beam(scan, 0.0) == pytest.approx(2.0 - 0.225, abs=1e-6)  # side on: half the breadth
    # a second person straight behind the first is not seen at all (occlusion)
    hidden = PersonState(x_m=0.475, y_m=1.9, heading_rad=math.pi / 2, vx_mps=0, vy_mps=0)
    both = lidar(store).scan(robot=robot, people=[person, hidden], t_s=0.0)
    alone = lidar(store).scan(robot=robot, people=[person], t_s=0.0)
    assert np.array_equal(both.ranges_m, alone.ranges_m)


def test_lidar_noise_dropout_and_mount(store) -> None:
    robot = Pose(0.475, 4.5, -math.pi / 2)
    exact = lidar(store).scan(robot=robot, people=[], t_s=0.0)
    noisy = lidar(store, noise_m=0.015).scan(robot=robot, people=[], t_s=0.0)
    assert np.std(noisy.ranges_m - exact.ranges_m) == pytest.approx(0.015, rel=0.15)
    dropped = lidar(store).scan(robot=robot, people=[], t_s=0.0, dropout_probability=0.5)
    assert 0.4 < np.mean(~dropped.valid) < 0.6
    # a LiDAR 10 cm ahead of the centre (facing south) is 10 cm closer to the south wall
    ahead = lidar(store, mount=SensorMount(0.1, 0.0, 0.0)).scan(robot=robot, people=[], t_s=0.0)
    assert beam(ahead, 0.0) == pytest.approx(4.4, abs=1e-6)


def test_odometry_error_grows_with_the_distance_driven() -> None:
    def spread(distance_m: float) -> float:
        odo = WheelOdometry(
            translation_noise=0.02,
            rotation_noise=0.02,
            drift_rad_per_m=0.005,
            scale_error=0.0,
            rng=np.random.default_rng(1),
        )
        errors = [
            odo.measure(Pose(0, 0, 0), Pose(distance_m, 0, 0)).dx_m - distance_m
            for _ in range(2000)
        ]
        return float(np.std(errors))

    assert spread(0.0) == 0.0  # standing still: no error at all
    assert spread(0.1) == pytest.approx(0.002, rel=0.1)
    assert spread(0.4) == pytest.approx(4 * spread(0.1), rel=0.1)


def test_sensor_fault_specs_parse_and_bad_ones_are_named() -> None:
    faults = parse_sensor_faults(["frozen:2.5", "dropout", "slip:0.4"])
    assert faults is not None
    assert faults.scan_frozen_s == 2.5
    assert faults.beam_dropout_probability == 0.3  # the default level
    assert faults.odometry_slip_m == 0.4
    assert faults.lidar_faults and faults.any
    assert parse_sensor_faults([]) is None
    with pytest.raises(ValueError, match="unknown sensor fault 'smoke'.*dropout"):
        parse_sensor_faults(["smoke"])
    with pytest.raises(ValueError, match="'x' is not a number"):
        parse_sensor_faults(["delay:x"])
    with pytest.raises(ValueError, match="dropout"):
        parse_sensor_faults(["dropout:1.5"])

"""People tracking from the simulated scan: accuracy, identity through an occlusion, no ghosts."""

from __future__ import annotations

import math

import numpy as np
import pytest

from study_app.robot.params import PerceptionParams, RobotParams
from study_app.robot.perception import LaserScan, ScanPeopleTracker
from study_app.robot.perception.scan_tracker import cluster_points, detect_people
from study_app.robot.sim.sensors import SimulatedLidarSensing
from study_app.robot.sim.simulator import StoreSimulation
from study_app.robot.types import PersonState, Pose

SEEDS = (0, 1, 2)


def sensing(store, seed: int, start: Pose) -> SimulatedLidarSensing:
    return SimulatedLidarSensing(
        world=store, params=RobotParams(), seed=np.random.SeedSequence(seed), start_pose=start
    )


def nearest(people, x: float, y: float, within_m: float = 0.5):
    best = min(people, key=lambda p: math.hypot(p.x_m - x, p.y_m - y), default=None)
    if best is None or math.hypot(best.x_m - x, best.y_m - y) > within_m:
        return None
    return best


@pytest.mark.parametrize("seed", SEEDS)
def test_a_person_walking_the_aisle_is_tracked_to_5_cm_and_0_1_mps(store, seed: int) -> None:
    rng = np.random.default_rng(seed)
    robot = Pose(0.475, 7.9, -math.pi / 2)  # waiting at the top of the aisle
    s = sensing(store, seed, robot)
    speed = float(rng.uniform(0.9, 1.4))
    pos_err, vel_err = [], []
    for k in range(80):
        t = 0.1 * k
        y = 0.9 + speed * t
        if y > 7.2:
            break
        # a walker sways a little from side to side with each step
        x = 0.55 + 0.02 * math.sin(2 * math.pi * 0.9 * t)
        vx = 0.02 * 2 * math.pi * 0.9 * math.cos(2 * math.pi * 0.9 * t)
        person = PersonState(x, y, math.pi / 2, vx, speed)
        out = s.sense(t_s=t, truth=robot, people=[person])
        if store.aisle_containing(x, y) is None:
            continue
        track = nearest(out.people, x, y)
        assert track is not None, f"lost the person at t = {t:.1f} s"
        pos_err.append(math.hypot(track.x_m - x, track.y_m - y))
        vel_err.append(math.hypot(track.vx_mps - vx, track.vy_mps - speed))
    assert len(pos_err) > 30
    assert np.sqrt(np.mean(np.square(pos_err))) < 0.05
    assert np.sqrt(np.mean(np.square(vel_err))) < 0.1


def test_identity_is_kept_through_a_1_s_occlusion(store) -> None:
    # the robot stands in the bottom corridor facing north; a shopper stands 0.45 m in front
    # of it and the person walks past behind the shopper: hidden for about 1 s
    robot = Pose(1.95, 0.3, math.pi / 2)
    s = sensing(store, 5, robot)
    shopper = PersonState(1.95, 0.75, -math.pi / 2, 0.0, 0.0)
    ids, hidden_ticks = [], 0
    for k in range(60):
        t = 0.1 * k
        person = PersonState(0.4 + 0.65 * t, 1.2, 0.0, 0.65, 0.0)
        if person.x_m > 3.5:
            break
        out = s.sense(t_s=t, truth=robot, people=[shopper, person])
        if not s.perception.tracker.last_detections or all(
            math.hypot(d.x_m - person.x_m, d.y_m - person.y_m) > 0.3
            for d in s.perception.tracker.last_detections
        ):
            hidden_ticks += 1
        track = nearest(out.people, person.x_m, person.y_m)
        if track is not None:
            ids.append(track.track_id)
    assert hidden_ticks >= 8  # the person really was out of sight for ~1 s
    assert len(set(ids)) == 1, f"the person changed identity: {sorted(set(ids))}"
    assert len(ids) > 35  # and was reported (coasting) all along
    shopper_track = nearest(out.people, shopper.x_m, shopper.y_m, within_m=0.3)
    assert shopper_track is not None and shopper_track.track_id != ids[0]


@pytest.mark.slow
def test_no_ghost_tracks_from_shelves_and_walls(store) -> None:
    """Driving round the whole store with nobody in it, the tracker reports nobody."""
    sim = StoreSimulation(world=store, seed=4, perception="lidar")
    ghosts = 0
    for goal in ("bottom_of_right_aisle", "top_of_right_aisle", "bottom_of_left_aisle"):
        sim.go_to(goal)
        for _ in range(400):
            if not sim.busy:
                break
            sample = sim.step()
            ghosts += len(sample.people)
            assert sample.localisation is not None
            assert sample.localisation.distance_to(sample.robot_pose) < 0.06
    assert sim.t_s > 20.0  # a real drive, through both aisles and corridors
    assert ghosts == 0


def test_clusters_of_shelf_edge_size_are_not_people() -> None:
    params = PerceptionParams()
    sensor = Pose(0.0, 0.0, 0.0)
    # a thin 4 cm sliver (a shelf edge left by a slightly wrong pose) and a 40 cm body arc
    sliver = np.column_stack((np.full(3, 3.0), np.linspace(0.0, 0.04, 3)))
    arc = np.column_stack((3.0 - 0.1 * np.cos(np.linspace(-1.2, 1.2, 9)), np.linspace(1.0, 1.4, 9)))
    points = np.vstack((sliver, arc))
    beams = np.concatenate((np.arange(3), 100 + np.arange(9)))
    groups = cluster_points(points, beams, 720, params.scan_cluster_gap_m)
    assert len(groups) == 2
    people = detect_people(points, groups, sensor, params)
    assert len(people) == 1
    # the centre is pushed beyond the visible arc, away from the sensor
    assert people[0].x_m > 3.0


def test_a_frozen_scan_is_not_taken_as_new(store, field) -> None:
    tracker = ScanPeopleTracker(params=PerceptionParams())
    scan = LaserScan(
        ranges_m=np.full(720, np.inf),
        angle_min_rad=-math.pi,
        angle_increment_rad=2 * math.pi / 720,
        t_s=1.0,
    )
    tracker.update(scan=scan, sensor=Pose(0.475, 4.0), field=field)
    from study_app.robot.perception import LidarPerception, OdometryDelta

    perception = LidarPerception(field=field, params=PerceptionParams())
    perception.set_pose(Pose(0.475, 4.0, -math.pi / 2))
    first = perception.update(scan, OdometryDelta(), 1.0)
    again = perception.update(scan, OdometryDelta(), 1.1)
    assert not first.scan_stale and again.scan_stale


def test_a_scan_between_two_odometry_readings_is_matched_at_its_instant(field) -> None:
    """Turning at 1 rad/s with odometry every 0.1 s, a scan stamped 0.05 s after a reading is
    matched half-way to the next one (0.05 rad), not at the reading before it (0.1 rad off)."""
    from study_app.robot.perception import LidarPerception, OdometryDelta

    perception = LidarPerception(field=field, params=PerceptionParams())
    perception.set_pose(Pose(0.475, 4.0, 0.0))
    for k in range(4):  # odometry at 0.0, 0.1, 0.2, 0.3 s, each 0.1 rad and 5 cm further
        delta = OdometryDelta(0.05, 0.0, 0.1) if k else OdometryDelta()
        perception.update(None, delta, 0.1 * k)
    offset = perception._offset_since(0.15, 0.3)
    assert offset is not None
    # back from 0.3 s to 0.15 s: 0.15 rad of turn, not 0.2 (the reading at 0.1 s)
    assert offset.dtheta_rad == pytest.approx(-0.15, abs=1e-9)
    before_first = perception._offset_since(-1.0, 0.3)
    assert before_first is not None and before_first.dtheta_rad == pytest.approx(-0.3, abs=1e-9)

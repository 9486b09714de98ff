"""The stepping simulation API the study app wraps, and sensor-fault injection."""

from __future__ import annotations

import json

import pytest

from study_app.robot.metrics import crossing_metrics
from study_app.robot.params import RobotParams
from study_app.robot.perception import SensorFaults
from study_app.robot.sim.pedestrian import PedestrianSpec
from study_app.robot.sim.run import SimRun, simulate
from study_app.robot.sim.simulator import StoreSimulation
from study_app.robot.types import Condition, TelemetrySample


def run_until_idle(sim: StoreSimulation, max_ticks: int = 1200) -> int:
    ticks = 0
    while sim.busy and ticks < max_ticks:
        sim.step()
        ticks += 1
    return ticks


def test_go_to_routes_around_the_shelves_to_a_place(store) -> None:
    sim = StoreSimulation(world=store, seed=1)
    sim.place_robot("bottom_of_left_aisle")
    sim.go_to("top_of_right_aisle")
    assert sim.busy
    ticks = run_until_idle(sim)
    assert not sim.busy and ticks < 600
    goal = store.place("top_of_right_aisle").pose
    assert sim.robot_pose.distance_to(goal) < 0.08
    assert min(s.clearance_wall_m for s in sim.samples) > 0.03
    assert all(s.person_truth is None for s in sim.samples)


def test_task_api_busy_done_and_samples(store) -> None:
    sim = StoreSimulation(world=store, seed=2)
    sim.set_condition(Condition.from_switches(rotation=True, slide=False))
    assert sim.task_samples() == [] and not sim.task_done
    sim.start_task(aisle="left", pedestrian=PedestrianSpec(speed_mps=1.0, side="right"))
    assert sim.busy and not sim.task_done
    first = sim.step()
    assert isinstance(first, TelemetrySample) and first.person_truth is not None
    run_until_idle(sim)
    assert sim.task_done and not sim.busy
    samples = sim.task_samples()
    assert samples[0] == first
    assert [round(b.t_s - a.t_s, 6) for a, b in zip(samples, samples[1:], strict=False)] == [
        0.1
    ] * (len(samples) - 1)
    metrics = crossing_metrics(samples, world=store, aisle="left", condition=sim.condition)
    assert metrics.reached_goal and not metrics.collision
    # every sample streams as JSON and comes back equal
    for sample in samples[::10]:
        assert TelemetrySample.from_dict(json.loads(json.dumps(sample.to_dict()))) == sample


def test_start_task_needs_the_robot_at_the_top_of_that_aisle(store) -> None:
    sim = StoreSimulation(world=store, seed=0)  # waits at the top of the left aisle
    with pytest.raises(ValueError, match="top of aisle 'right'"):
        sim.start_task(aisle="right", pedestrian=PedestrianSpec())
    with pytest.raises(ValueError, match="unknown aisle"):
        sim.start_task(aisle="middle", pedestrian=PedestrianSpec())
    sim.start_task(aisle="left", pedestrian=PedestrianSpec())
    with pytest.raises(ValueError, match="busy"):
        sim.start_task(aisle="left", pedestrian=PedestrianSpec())
    with pytest.raises(ValueError, match="task is running"):
        sim.go_to("top_of_right_aisle")
    sim.stop()
    assert sim.task_done and not sim.busy


def test_a_study_session_of_three_tasks(store) -> None:
    """Tasks 1-3 of a session: left, right, left, the robot moving to the other aisle between."""
    sim = StoreSimulation(world=store, seed=5)
    sim.set_condition(Condition.from_switches(rotation=True, slide=True))
    for aisle in ("left", "right", "left"):
        sim.go_to(f"top_of_{aisle}_aisle")
        run_until_idle(sim)
        sim.start_task(aisle=aisle, pedestrian=PedestrianSpec(side="left"))
        run_until_idle(sim)
        m = crossing_metrics(sim.task_samples(), world=store, aisle=aisle, condition=sim.condition)
        assert m.reached_goal and not m.collision and m.rotation_start_s is not None


def test_same_seed_same_run_other_seed_other_run(store) -> None:
    kwargs = {
        "world": store,
        "condition": Condition.from_switches(rotation=True, slide=True),
        "walker": PedestrianSpec(speed_mps=1.3),
    }
    a = simulate(SimRun(seed=11, **kwargs))
    b = simulate(SimRun(seed=11, **kwargs))
    c = simulate(SimRun(seed=12, **kwargs))
    assert a.samples == b.samples and a.metrics == b.metrics
    assert a.samples != c.samples


def test_tracking_dropout_is_visible_in_telemetry(store) -> None:
    result = simulate(
        SimRun(
            world=store,
            condition=Condition.from_switches(rotation=True, slide=True),
            walker=PedestrianSpec(),
            seed=0,
            faults=SensorFaults(tracking_dropout_s=1.5),
        )
    )
    lost = [s for s in result.samples if s.tracking_lost]
    assert lost and all("tracking_dropout" in s.faults_active for s in lost[:5])
    assert result.metrics.tracking_lost_s >= 1.0
    assert not result.metrics.collision


@pytest.mark.parametrize("direction", ["centre", "wall"])
def test_localisation_jump_is_flagged_and_the_robot_does_not_hit_anything(
    store, direction: str
) -> None:
    result = simulate(
        SimRun(
            world=store,
            condition=Condition.from_switches(rotation=False, slide=True),
            walker=PedestrianSpec(),
            seed=0,
            faults=SensorFaults(localisation_jump_m=0.3, localisation_jump_direction=direction),
        )
    )
    m = result.metrics
    assert m.localisation_jumps >= 1
    assert any(s.localisation_jump for s in result.samples)
    assert not m.collision
    # the contact guard stops it outside the safety layer's wall margin
    assert m.min_wall_clearance_m is not None
    assert m.min_wall_clearance_m >= RobotParams().safety.wall_margin_m


def test_healthy_run_shows_no_fault_symptoms(store) -> None:
    m = simulate(
        SimRun(world=store, condition=Condition(), walker=PedestrianSpec(), seed=3)
    ).metrics
    assert m.tracking_lost_s == 0.0 and m.localisation_jumps == 0

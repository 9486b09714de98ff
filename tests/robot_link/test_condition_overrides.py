"""Revision 3 of the robot protocol: a condition is a label plus parameter overrides.

The wire's two condition forms, the app refusing what an older robot cannot take, our robot
applying (or refusing) overrides, and the condition check seeing each parameter it can.
"""

from __future__ import annotations

import json
from dataclasses import replace

import pytest

from study_app.robot.condition_check import check_condition
from study_app.robot.link import messages as m
from study_app.robot.link.client import InProcessRobot, RemoteRobot
from study_app.robot.link.interface import RobotError, RobotEvent, TaskSpec
from study_app.robot.params import RobotParams
from study_app.robot.types import Condition, TelemetrySample
from study_app.robot.world import load_world
from tests.robot_link._harness import measured_metrics, next_event, run
from tests.robot_link.independent_robot import IndependentRobot

WORLD = load_world("senft2020_store")
# a lab's condition: slower, a smaller turn, and a gain the telemetry cannot show
SLOW_SMALL_TURN = Condition(
    "speed=slow,turn=45",
    (
        ("planner.cruise_speed_mps", 0.45),
        ("planner.rotation_angle_deg", 45.0),
        ("navigator.kp_angular", 1.8),
    ),
)


def _configure(condition: dict[str, object]) -> str:
    return json.dumps({"type": "configure", "id": 7, "condition": condition})


def test_both_forms_of_the_condition_parse_to_a_condition() -> None:
    switches = m.parse_command(_configure({"rotation": False, "slide": True}))
    assert switches.condition.to_condition() == Condition.from_switches(rotation=False)
    body = m.condition_wire(SLOW_SMALL_TURN)
    assert body == {"label": "speed=slow,turn=45", "overrides": SLOW_SMALL_TURN.override_map()}
    parsed = m.parse_command(_configure(body)).condition
    assert parsed.to_condition() == SLOW_SMALL_TURN and parsed.wire() == body


@pytest.mark.parametrize(
    ("condition", "words"),
    [
        ({"rotation": True}, "field 'slide' is required"),
        ({"rotation": True, "slide": True, "label": "x", "overrides": {}}, "not both"),
        ({"label": "x"}, "field 'overrides' is required"),
        ({"label": "x", "overrides": {"planner.cruise_sped_mps": 0.4}}, "planner.cruise_sped_mps"),
        ({"label": "x", "overrides": {"planner.cruise_speed_mps": 0}}, "greater than 0"),
        ({"label": "x", "overrides": {"planner.slide_enabled": "no"}}, "true or false"),
        ({"label": "", "overrides": {}}, "label"),
    ],
)
def test_a_bad_condition_is_refused_naming_the_problem(
    condition: dict[str, object], words: str
) -> None:
    with pytest.raises(m.MessageError, match="configure: field 'condition") as caught:
        m.parse_command(_configure(condition))
    assert words in str(caught.value)


def test_an_older_robot_gets_the_switches_or_a_refusal() -> None:
    paper = Condition.from_switches(rotation=True, slide=False)
    assert m.condition_wire(paper, revision=2) == {"rotation": True, "slide": False}
    # a switch the condition leaves alone is on (the robot's default)
    only_rotation = Condition("rotation=off", (("planner.rotation_enabled", False),))
    assert m.condition_wire(only_rotation, revision=1) == {"rotation": False, "slide": True}
    with pytest.raises(ValueError, match="revision 2") as caught:
        m.condition_wire(SLOW_SMALL_TURN, revision=2)
    assert "planner.cruise_speed_mps, planner.rotation_angle_deg" in str(caught.value)


def test_the_app_refuses_to_send_overrides_to_a_revision_1_robot() -> None:
    robot_side = IndependentRobot().start()  # written from the document; no protocol_revision

    async def body() -> None:
        robot = RemoteRobot(robot_side.url)
        await robot.connect()
        try:
            assert robot.robot_revision == 1
            with pytest.raises(RobotError, match="revision 1") as caught:
                await robot.configure(SLOW_SMALL_TURN)
            assert "planner.cruise_speed_mps" in str(caught.value)
            assert "configure" not in robot_side.commands  # refused before it was sent
            paper = Condition.from_switches(rotation=False, slide=True)
            reply = await robot.configure(paper)
            assert reply["condition"] == {"rotation": False, "slide": True}
        finally:
            await robot.close()

    try:
        run(body())
    finally:
        robot_side.stop()


def _one_task(robot: InProcessRobot, condition: Condition) -> list[TelemetrySample]:
    async def body() -> list[TelemetrySample]:
        await robot.connect()
        events = robot.events()
        try:
            reply = await robot.configure(condition)
            assert reply["condition"] == m.condition_wire(condition)
            await robot.go_to("top_of_left_aisle")
            await next_event(events, "arrived", timeout_s=10)
            await robot.start_task(
                TaskSpec(
                    task_ref="t1",
                    aisle="left",
                    robot_waits_at="top_of_left_aisle",
                    pedestrian={"speed_mps": 1.2, "side": "left"},
                )
            )
            seen: list[RobotEvent] = []
            await next_event(events, "task_done", timeout_s=20, keep=seen)
            return [
                TelemetrySample.from_dict(e.payload["sample"])
                for e in seen
                if e.kind == "telemetry"
            ]
        finally:
            await robot.close()

    result: list[TelemetrySample] = run(body())
    return result


def test_our_robot_runs_the_overrides_and_the_check_sees_them() -> None:
    robot = InProcessRobot(world=WORLD, params=RobotParams(), realtime=False)
    samples = _one_task(robot, SLOW_SMALL_TURN)
    metrics = measured_metrics(samples, aisle="left", condition=SLOW_SMALL_TURN)
    check = check_condition(condition=SLOW_SMALL_TURN, metrics=metrics, samples=samples)
    assert check.shown, check.reasons
    assert check.details["cruise_speed_mps"] == pytest.approx(0.45, abs=0.02)
    assert 40.0 < check.details["turned_before_crossing_deg"] < 50.0
    assert check.unchecked == {"navigator.kp_angular": "not visible in the telemetry"}
    # the same telemetry claimed as another lab condition is flagged, parameter by parameter
    claimed = Condition(
        "speed=fast,turn=80",
        (("planner.cruise_speed_mps", 0.8), ("planner.rotation_angle_deg", 80.0)),
    )
    wrong = check_condition(condition=claimed, metrics=metrics, samples=samples)
    assert not wrong.shown
    text = " | ".join(wrong.reasons)
    assert "cruise speed was to be 0.80 m/s but the robot cruised at 0.45 m/s" in text
    assert "turned only 45 deg" in text and "needs at least 67 deg" in text


def test_a_parameter_the_running_simulator_built_once_is_refused_and_nothing_changes() -> None:
    robot = InProcessRobot(world=WORLD, params=RobotParams(), realtime=False)
    wider = Condition("wide robot", (("body.footprint_radius_m", 0.3),))

    async def body() -> None:
        await robot.connect()
        try:
            paper = Condition.from_switches(rotation=True, slide=False)
            await robot.configure(paper)
            with pytest.raises(RobotError, match="body.footprint_radius_m"):
                await robot.configure(wider)
            state = await robot.heartbeat()
            assert state["state"]["condition"] == m.condition_wire(paper)
        finally:
            await robot.close()

    run(body())


def test_the_step_distance_is_checked_and_said_unseen_when_the_person_appeared_inside_it() -> None:
    from study_app.robot.sim.pedestrian import PedestrianSpec
    from study_app.robot.sim.run import SimRun, simulate

    late_step = Condition("step=3m", (("planner.step_start_distance_m", 3.0),))
    result = simulate(
        SimRun(
            condition=late_step, walker=PedestrianSpec(speed_mps=1.2), seed=4, perception="model"
        )
    )
    check = check_condition(condition=late_step, metrics=result.metrics, samples=result.samples)
    assert check.shown, check.reasons
    assert 2.6 <= check.details["step_start_distance_m"] <= 3.15
    claimed = Condition("step=5m", (("planner.step_start_distance_m", 5.0),))
    wrong = check_condition(condition=claimed, metrics=result.metrics, samples=result.samples)
    assert any("step was to start 5.00 m" in r and "too late" in r for r in wrong.reasons)
    early = Condition("step=2m", (("planner.step_start_distance_m", 2.0),))
    wrong = check_condition(condition=early, metrics=result.metrics, samples=result.samples)
    assert any("too early" in r for r in wrong.reasons)
    # a robot that first saw the person 0.5 s before its step (4 m away at most) cannot
    # show a 5 m step distance: said unseen, not failed
    t0_s = result.samples[0].t_s
    step_s = t0_s + (result.metrics.step_start_s or 0.0)
    late = [s if s.t_s >= step_s - 0.5 else replace(s, people=()) for s in result.samples]
    unseen = check_condition(condition=claimed, metrics=result.metrics, samples=late)
    assert "first saw the person" in unseen.unchecked["planner.step_start_distance_m"]
    assert not any("step was to start" in r for r in unseen.reasons)

"""`InProcessRobot`: the simulated robot inside the app, fast and in real time."""

from __future__ import annotations

import asyncio
import time

import pytest

from study_app.robot.condition_check import check_condition
from study_app.robot.link.client import InProcessRobot, RemoteRobot, make_robot_client
from study_app.robot.link.interface import RobotError, RobotEvent, TaskSpec
from study_app.robot.params import RobotParams
from study_app.robot.types import Condition, TelemetrySample
from study_app.robot.world import load_world
from tests.robot_link._harness import measured_metrics, next_event, run

WORLD = load_world("senft2020_store")
SESSION = [
    ("left", "top_of_left_aisle"),
    ("right", "top_of_right_aisle"),
    ("left", "top_of_left_aisle"),
]


def _robot(**kwargs: object) -> InProcessRobot:
    return InProcessRobot(world=WORLD, params=RobotParams(), **kwargs)  # type: ignore[arg-type]


def test_a_whole_session_of_three_tasks_as_fast_as_possible() -> None:
    async def body() -> None:
        robot = _robot(realtime=False)
        await robot.connect()
        events = robot.events()
        condition = Condition.from_switches(rotation=False, slide=True)
        started = time.monotonic()
        try:
            await robot.configure(condition)
            for number, (aisle, place) in enumerate(SESSION, start=1):
                await robot.go_to(place)
                arrived = await next_event(events, "arrived", timeout_s=10)
                assert arrived.payload["place"] == place
                task = TaskSpec(
                    task_ref=f"t{number}",
                    aisle=aisle,
                    robot_waits_at=place,
                    pedestrian={"speed_mps": 1.3, "side": "left"},
                )
                await robot.start_task(task)
                seen: list[RobotEvent] = []
                done = await next_event(events, "task_done", timeout_s=10, keep=seen)
                # heartbeats (once a second of wall time) may come in between on a busy machine
                seen = [e for e in seen if e.kind != "heartbeat"]
                kinds = [e.kind for e in seen]
                assert kinds[0] == "task_started" and set(kinds[1:]) == {"telemetry"}
                samples = [TelemetrySample.from_dict(e.payload["sample"]) for e in seen[1:]]
                assert all(e.payload["task_ref"] == task.task_ref for e in seen[1:])
                assert len(samples) == done.payload["samples"]
                assert done.payload["metrics"] is None  # the app measures the crossing
                metrics = measured_metrics(samples, aisle=aisle, condition=condition)
                check = check_condition(condition=condition, metrics=metrics, samples=samples)
                assert check.shown, (number, check.reasons)
            state = (await robot.heartbeat())["state"]
            assert state["tasks_done"] == 3 and not state["busy"]
        finally:
            await robot.close()
        # three tasks of ~15 simulated seconds each, far faster than real time
        assert time.monotonic() - started < 10

    run(body(), timeout_s=30)


def test_commands_are_refused_with_the_reason() -> None:
    async def body() -> None:
        robot = _robot(realtime=False)
        with pytest.raises(RobotError, match="call connect"):
            await robot.go_to("top_of_left_aisle")
        await robot.connect()
        events = robot.events()
        task = TaskSpec(task_ref="t1", aisle="left", robot_waits_at="top_of_left_aisle")
        try:
            with pytest.raises(RobotError, match="no condition is set; send configure first"):
                await robot.start_task(task)
            with pytest.raises(RobotError, match="unknown place 'cashier'"):
                await robot.go_to("cashier")
            await robot.configure(Condition())
            with pytest.raises(RobotError, match="unknown aisle 'middle'"):
                await robot.start_task(TaskSpec(task_ref="x", aisle="middle", robot_waits_at="p"))
            with pytest.raises(RobotError, match="send go_to 'top_of_right_aisle' first"):
                await robot.start_task(
                    TaskSpec(task_ref="x", aisle="right", robot_waits_at="top_of_right_aisle")
                )
            with pytest.raises(RobotError, match="faults: 'tracking_dropout_s'"):
                await robot.start_task(
                    TaskSpec(
                        task_ref="x",
                        aisle="left",
                        robot_waits_at="top_of_left_aisle",
                        faults={"tracking_dropout_s": -1},
                    )
                )
            await robot.start_task(task)
            with pytest.raises(RobotError, match="busy: task 't1' is running"):
                await robot.go_to("top_of_right_aisle")
            with pytest.raises(RobotError, match="cannot change the condition while task 't1'"):
                await robot.configure(Condition.from_switches(rotation=False))
            assert (await robot.configure(Condition()))["unchanged"] is True
            # stop abandons the task; the robot takes commands again
            reply = await robot.stop()
            assert reply["was"] == "task" and reply["task_ref"] == "t1"
            stopped = await next_event(events, "stopped", timeout_s=5)
            assert stopped.payload["task_ref"] == "t1"
            await robot.go_to("top_of_left_aisle")
            # any drive was planned with its condition: a change waits for the robot to stop
            with pytest.raises(RobotError, match="while the robot is going to 'top_of_left_aisle'"):
                await robot.configure(Condition.from_switches(rotation=False))
            assert (await robot.configure(Condition()))["unchanged"] is True
            await next_event(events, "arrived", timeout_s=10)
            await robot.start_task(
                TaskSpec(task_ref="t2", aisle="left", robot_waits_at="top_of_left_aisle")
            )
            done = await next_event(events, "task_done", timeout_s=10)
            assert done.payload["task_ref"] == "t2"
        finally:
            await robot.close()

    run(body(), timeout_s=30)


def test_real_time_runs_at_10_hz_and_heartbeats_come() -> None:
    async def body() -> None:
        robot = _robot(realtime=True, heartbeat_interval_s=0.25)
        await robot.connect()
        events = robot.events()
        try:
            await robot.go_to("top_of_right_aisle")
            await next_event(events, "telemetry", timeout_s=2)
            start = time.monotonic()
            ticks = 0
            beats: list[RobotEvent] = []
            while time.monotonic() - start < 1.5:
                event = await asyncio.wait_for(anext(events), 2)
                if event.kind == "telemetry":
                    ticks += 1
                elif event.kind == "heartbeat":
                    beats.append(event)
            assert 12 <= ticks <= 17  # 15 ticks in 1.5 s at 10 Hz
            assert len(beats) >= 4
            assert beats[-1].payload["activity"] == "going_to"
            assert beats[-1].payload["goal_place"] == "top_of_right_aisle"
            await robot.stop()
        finally:
            await robot.close()
        assert not robot.connected

    run(body(), timeout_s=20)


def test_make_robot_client_picks_remote_only_with_a_url() -> None:
    local = make_robot_client(robot_url=None, world=WORLD, params=RobotParams(), realtime=False)
    assert isinstance(local, InProcessRobot)
    remote = make_robot_client(robot_url="ws://127.0.0.1:8765", world=WORLD, params=RobotParams())
    assert isinstance(remote, RemoteRobot) and remote.url == "ws://127.0.0.1:8765"
    with pytest.raises(ValueError, match="ws://"):
        RemoteRobot("http://127.0.0.1:8765")


def test_remote_robot_says_clearly_when_nothing_listens() -> None:
    async def body() -> None:
        robot = RemoteRobot("ws://127.0.0.1:9")
        with pytest.raises(
            RobotError, match="cannot reach the robot controller at ws://127.0.0.1:9"
        ):
            await robot.connect()
        await robot.close()

    run(body(), timeout_s=20)

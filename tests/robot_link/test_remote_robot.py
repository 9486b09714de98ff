"""`RemoteRobot` against the real ``study-app robot`` process: a task end to end, bad
messages, one client at a time, and dropped links (killed server, frozen server, dead network).
"""

from __future__ import annotations

import asyncio
import json
import signal
import time
from collections.abc import Callable
from typing import Any

import pytest
from websockets.asyncio.client import connect

from study_app.robot.condition_check import check_condition
from study_app.robot.link.client import RemoteRobot
from study_app.robot.link.interface import RobotError, RobotEvent, TaskSpec
from study_app.robot.link.messages import condition_wire
from study_app.robot.types import Condition, TelemetrySample
from tests.robot_link._harness import (
    FlakyProxy,
    RobotServerProcess,
    measured_metrics,
    next_event,
    run,
)

R_ON_S_OFF = Condition.from_switches(rotation=True, slide=False)
LEFT_TASK = TaskSpec(
    task_ref="session-1/task-1",
    aisle="left",
    robot_waits_at="top_of_left_aisle",
    pedestrian={"speed_mps": 1.25, "side": "left"},
)


async def _prepare_task(
    robot: RemoteRobot, events: Any, condition: Condition, *, round_trip: bool = False
) -> None:
    """configure -> go_to the top of the left aisle (by the right one) -> arrived."""
    reply = await robot.configure(condition)
    assert reply["ok"] and reply["condition"] == condition_wire(condition)
    await next_event(events, "condition_set", timeout_s=5)
    # The robot starts at the top of the left aisle; the round trip goes by the right one.
    places = ("top_of_right_aisle", "top_of_left_aisle") if round_trip else ("top_of_left_aisle",)
    for place in places:
        assert (await robot.go_to(place))["place"] == place
        arrived = await next_event(events, "arrived", timeout_s=20)
        assert arrived.payload["place"] == place


def _samples_of(events: list[RobotEvent], task_ref: str) -> list[TelemetrySample]:
    return [
        TelemetrySample.from_dict(e.payload["sample"])
        for e in events
        if e.kind == "telemetry" and e.payload["task_ref"] == task_ref
    ]


@pytest.mark.slow
@pytest.mark.timeout(60)
def test_a_task_end_to_end_over_the_wire(fast_server: RobotServerProcess) -> None:
    async def body() -> None:
        robot = RemoteRobot(fast_server.url)
        await robot.connect()
        assert robot.connected
        assert robot.hello["protocol_version"] == 1
        events = robot.events()
        try:
            await _prepare_task(robot, events, R_ON_S_OFF, round_trip=True)
            reply = await robot.start_task(LEFT_TASK)
            assert reply["task_ref"] == LEFT_TASK.task_ref
            seen: list[RobotEvent] = []
            started = await next_event(events, "task_started", timeout_s=5, keep=seen)
            assert started.payload["condition"] == R_ON_S_OFF.to_dict()
            done = await next_event(events, "task_done", timeout_s=30, keep=seen)
            samples = _samples_of(seen, LEFT_TASK.task_ref)
            # every tick of the task arrived, in order, 0.1 s apart
            assert len(samples) == done.payload["samples"] > 50
            gaps = {round(b.t_s - a.t_s, 3) for a, b in zip(samples, samples[1:], strict=False)}
            assert gaps == {0.1}
            assert done.payload["metrics"] is None  # the app measures the crossing
            metrics = measured_metrics(samples, aisle=LEFT_TASK.aisle, condition=R_ON_S_OFF)
            check = check_condition(condition=R_ON_S_OFF, metrics=metrics, samples=samples)
            assert check.shown, check.reasons
            # a heartbeat event comes once a second, and heartbeat() reports the state
            beat = await next_event(events, "heartbeat", timeout_s=3)
            assert beat.payload["condition"] == condition_wire(R_ON_S_OFF)
            state = (await robot.heartbeat())["state"]
            assert state["tasks_done"] == 1 and state["busy"] is False
            assert state["connection"]["first_commands"][:2] == ["resume", "configure"]
        finally:
            await robot.close()
        assert not robot.connected
        with pytest.raises(RobotError, match="not connected"):
            await robot.go_to("top_of_left_aisle")

    run(body(), timeout_s=50)


async def _raw_exchange(ws: Any, message: Any) -> dict[str, Any]:
    await ws.send(message if isinstance(message, str) else json.dumps(message))
    while True:
        reply = json.loads(await asyncio.wait_for(ws.recv(), 5))
        if reply["type"] == "ack":
            return reply


@pytest.mark.timeout(60)
def test_bad_messages_get_error_replies_naming_the_problem(
    fast_server: RobotServerProcess,
) -> None:
    async def body() -> None:
        # A connection must start with hello ...
        async with connect(fast_server.url, proxy=None) as ws:
            reply = await _raw_exchange(ws, {"type": "heartbeat", "id": 1})
            assert not reply["ok"] and "first message must be 'hello'" in reply["error"]
            await asyncio.wait_for(ws.wait_closed(), 5)
        # ... of the right protocol version.
        async with connect(fast_server.url, proxy=None) as ws:
            hello = {"type": "hello", "id": 1, "protocol_version": 99, "client_id": "raw"}
            reply = await _raw_exchange(ws, hello)
            assert not reply["ok"] and "protocol version 99 is not supported" in reply["error"]
            await asyncio.wait_for(ws.wait_closed(), 5)

        async with connect(fast_server.url, proxy=None) as ws:
            hello = {"type": "hello", "id": "h", "protocol_version": 1, "client_id": "raw"}
            reply = await _raw_exchange(ws, hello)
            assert reply["ok"] and reply["id"] == "h"
            assert "top_of_left_aisle" in reply["places"] and reply["aisles"] == ["left", "right"]
            bad: list[tuple[Any, Any, str]] = [
                ("{not json", None, "not valid JSON"),
                ("[]", None, "must be a JSON object"),
                ({"type": "teleport", "id": 2}, 2, "unknown command type 'teleport'"),
                ({"type": "go_to", "id": 3}, 3, "field 'place' is required"),
                ({"type": "go_to", "id": 4, "place": "kitchen"}, 4, "unknown place 'kitchen'"),
                (
                    {"type": "configure", "id": 5, "condition": {"rotation": 1, "slide": True}},
                    5,
                    "condition.rotation",
                ),
                (
                    {"type": "start_task", "id": 6, "task_ref": "t", "aisle": "left",
                     "robot_waits_at": "top_of_left_aisle"},
                    6,
                    "no condition is set; send configure first",
                ),
                ({"type": "hello", "id": 7, "protocol_version": 1, "client_id": "raw"}, 7,
                 "already said hello"),
            ]  # fmt: skip
            for message, message_id, words in bad:
                reply = await _raw_exchange(ws, message)
                assert reply["ok"] is False, message
                assert reply["id"] == message_id
                assert words in reply["error"], (words, reply["error"])
            # semantic refusals after a valid configure
            configure = {
                "type": "configure",
                "id": 8,
                "condition": {"rotation": True, "slide": True},
            }
            assert (await _raw_exchange(ws, configure))["ok"]
            task = {"type": "start_task", "id": 9, "task_ref": "t", "aisle": "right",
                    "robot_waits_at": "top_of_right_aisle"}  # fmt: skip
            reply = await _raw_exchange(ws, task)
            assert not reply["ok"] and "send go_to 'top_of_right_aisle' first" in reply["error"]
            task = {"type": "start_task", "id": 10, "task_ref": "t", "aisle": "left",
                    "robot_waits_at": "top_of_left_aisle",
                    "pedestrian": {"speed_mps": 9}}  # fmt: skip
            reply = await _raw_exchange(ws, task)
            assert not reply["ok"] and reply["error"].startswith("start_task: pedestrian:")
            assert "speed_mps" in reply["error"]
            # the connection survived all of it
            reply = await _raw_exchange(ws, {"type": "heartbeat", "id": 11})
            assert reply["ok"] and reply["state"]["condition"] == {"rotation": True, "slide": True}

    run(body(), timeout_s=40)


@pytest.mark.slow
@pytest.mark.timeout(60)
def test_one_client_at_a_time(fast_server: RobotServerProcess) -> None:
    async def body() -> None:
        first = RemoteRobot(fast_server.url, client_name="first dashboard")
        await first.connect()
        second = RemoteRobot(fast_server.url)
        with pytest.raises(RobotError, match=r"another client \(first dashboard\) is connected"):
            await second.connect()
        assert (await first.heartbeat())["ok"]
        await first.close()
        await second.connect()  # free again once the first has gone
        await second.close()
        # A client that said hello and then went silent is dropped after 3 s.
        async with connect(fast_server.url, proxy=None) as ws:
            hello = {"type": "hello", "id": 1, "protocol_version": 1, "client_id": "mute"}
            assert (await _raw_exchange(ws, hello))["ok"]
            third = RemoteRobot(fast_server.url)
            with pytest.raises(RobotError, match="one client at a time"):
                await third.connect()
            await asyncio.sleep(3.5)
            await third.connect()
            state = (await third.heartbeat())["state"]
            assert state["connection"]["client_id"] == third.client_id
            await third.close()

    run(body(), timeout_s=40)


async def _lost_within(
    events: Any, started: float, *, limit_s: float, keep: list[RobotEvent] | None = None
) -> RobotEvent:
    """The ``connection_lost`` event, within ``limit_s`` of ``started``. Events before it go to
    ``keep``: samples already on their way when the link broke arrive before it (the client
    will not ask for them again), and a test counting a task's samples must count them."""
    lost = await next_event(events, "connection_lost", timeout_s=limit_s + 3, keep=keep)
    took_s = time.monotonic() - started
    assert took_s <= limit_s, f"connection_lost after {took_s:.2f} s"
    return lost


@pytest.mark.slow
@pytest.mark.timeout(90)
def test_killed_controller_mid_task_then_restarted_gets_the_condition_first(
    robot_server_factory: Callable[..., RobotServerProcess],
) -> None:
    server = robot_server_factory(fast=False)

    async def body() -> None:
        robot = RemoteRobot(server.url)
        await robot.connect()
        events = robot.events()
        try:
            await _prepare_task(robot, events, R_ON_S_OFF)
            await robot.start_task(LEFT_TASK)
            for _ in range(5):
                await next_event(events, "telemetry", timeout_s=5)
            killed = time.monotonic()
            server.kill()
            lost = await _lost_within(events, killed, limit_s=2.0)
            assert lost.payload["task_ref"] == LEFT_TASK.task_ref  # the task to flag
            assert not robot.connected
            with pytest.raises(RobotError, match="not connected"):
                await robot.go_to("top_of_left_aisle")
            server.restart()
            restored = await next_event(events, "connection_restored", timeout_s=15)
            assert restored.payload["condition_resent"] == condition_wire(R_ON_S_OFF)
            assert restored.payload["controller_restarted"] is True
            assert robot.connected
            state = (await robot.heartbeat())["state"]
            # the new controller heard the condition before anything else
            assert state["connection"]["first_commands"][0] == "configure"
            assert state["condition"] == condition_wire(R_ON_S_OFF)
            assert state["tasks_done"] == 0 and state["activity"] == "idle"
        finally:
            await robot.close()

    run(body(), timeout_s=80)


@pytest.mark.slow
@pytest.mark.timeout(90)
def test_frozen_controller_is_noticed_within_2_s(
    robot_server_factory: Callable[..., RobotServerProcess],
) -> None:
    server = robot_server_factory(fast=True)

    async def body() -> None:
        robot = RemoteRobot(server.url)
        await robot.connect()
        events = robot.events()
        try:
            await robot.configure(Condition.from_switches(rotation=False, slide=True))
            await next_event(events, "heartbeat", timeout_s=3)
            frozen = time.monotonic()
            server.signal(signal.SIGSTOP)
            lost = await _lost_within(events, frozen, limit_s=2.0)
            assert "no message from the controller" in lost.payload["reason"]
            await asyncio.sleep(0.5)
            server.signal(signal.SIGCONT)
            restored = await next_event(events, "connection_restored", timeout_s=15)
            assert restored.payload["controller_restarted"] is False
            assert restored.payload["condition_resent"] == condition_wire(
                Condition.from_switches(rotation=False, slide=True)
            )
            assert (await robot.heartbeat())["state"]["connection"]["first_commands"][:2] == [
                "configure",
                "resume",
            ]
        finally:
            await robot.close()

    run(body(), timeout_s=80)


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_dead_network_mid_task_the_task_runs_on_and_its_events_are_replayed(
    robot_server_factory: Callable[..., RobotServerProcess],
) -> None:
    server = robot_server_factory(fast=False)

    async def body() -> None:
        proxy = await FlakyProxy(server.port or 0).start()
        robot = RemoteRobot(proxy.url)
        await robot.connect()
        events = robot.events()
        seen: list[RobotEvent] = []
        try:
            await _prepare_task(robot, events, R_ON_S_OFF)
            await robot.start_task(LEFT_TASK)
            await next_event(events, "task_started", timeout_s=5, keep=seen)
            for _ in range(10):
                seen.append(await next_event(events, "telemetry", timeout_s=5))
            # A few samples arrive (and wait in the client's queue) before the network dies,
            # as on a loaded machine: they count as much as those before and after.
            await asyncio.sleep(0.35)
            dropped = time.monotonic()
            proxy.black_hole()  # packets vanish, nobody closes anything
            lost = await _lost_within(events, dropped, limit_s=2.0, keep=seen)
            assert lost.payload["task_ref"] == LEFT_TASK.task_ref
            restored = await next_event(events, "connection_restored", timeout_s=15, keep=seen)
            assert restored.payload["condition_resent"] == condition_wire(R_ON_S_OFF)
            assert restored.payload["controller_restarted"] is False
            # the task went on while the link was down; its events come after the reconnection
            done = await next_event(events, "task_done", timeout_s=40, keep=seen)
            assert done.payload["task_ref"] == LEFT_TASK.task_ref
            samples = _samples_of(seen, LEFT_TASK.task_ref)
            assert len(samples) == done.payload["samples"]
            gaps = {round(b.t_s - a.t_s, 3) for a, b in zip(samples, samples[1:], strict=False)}
            assert gaps == {0.1}, "telemetry lost or duplicated across the reconnection"
            state = (await robot.heartbeat())["state"]
            assert state["connection"]["number"] == 2
            assert state["connection"]["first_commands"][:2] == ["configure", "resume"]
            assert proxy.connections == 2
        finally:
            await robot.close()
            await proxy.close()

    run(body(), timeout_s=110)


@pytest.mark.slow
@pytest.mark.timeout(60)
def test_a_condition_the_controller_refuses_on_reconnect_is_reported_not_retried(
    robot_server_factory: Callable[..., RobotServerProcess],
) -> None:
    """While the link was down the app asked for another condition; the controller is still
    running the task of the old one, so it refuses - the client connects anyway and says so."""
    server = robot_server_factory(fast=False)

    async def body() -> None:
        proxy = await FlakyProxy(server.port or 0).start()
        robot = RemoteRobot(proxy.url)
        await robot.connect()
        events = robot.events()
        try:
            await _prepare_task(robot, events, R_ON_S_OFF)
            await robot.start_task(LEFT_TASK)
            await next_event(events, "telemetry", timeout_s=5)
            proxy.cut()
            await next_event(events, "connection_lost", timeout_s=3)
            wanted = Condition.from_switches(rotation=False, slide=False)
            with pytest.raises(RobotError, match="not connected"):
                await robot.configure(wanted)
            assert robot.condition == wanted  # remembered for the reconnection
            restored = await next_event(events, "connection_restored", timeout_s=15)
            assert restored.payload["condition_resent"] is None
            assert "cannot change the condition while task" in restored.payload["condition_error"]
            assert robot.connected
            state = (await robot.heartbeat())["state"]
            assert state["condition"] == condition_wire(R_ON_S_OFF) and state["activity"] == "task"
            await robot.stop()
            assert (await robot.configure(wanted))["condition"] == condition_wire(wanted)
        finally:
            await robot.close()
            await proxy.close()

    run(body(), timeout_s=50)


@pytest.mark.timeout(60)
def test_a_refused_client_keeps_trying_and_connects_when_the_first_leaves(
    fast_server: RobotServerProcess,
) -> None:
    from study_app.robot.link.client import RemoteTiming

    async def body() -> None:
        first = RemoteRobot(fast_server.url, client_name="first app")
        await first.connect()
        second = RemoteRobot(fast_server.url, timing=RemoteTiming(reconnect_max_delay_s=0.5))
        events = second.events()
        with pytest.raises(RobotError, match="one client at a time"):
            await second.connect()
        await asyncio.sleep(1.0)
        assert not second.connected  # still refused while the first is there
        await first.close()
        restored = await next_event(events, "connection_restored", timeout_s=10)
        assert restored.payload["first_contact"] is True
        assert restored.payload["instance_id"] == second.instance_id
        assert second.connected and (await second.heartbeat())["ok"]
        await second.close()

    run(body(), timeout_s=50)


@pytest.mark.timeout(60)
def test_a_robot_started_after_the_client_is_connected_with_back_off(
    robot_server_factory: Callable[..., RobotServerProcess],
) -> None:
    from tests.robot_link._harness import free_port

    port = free_port()

    async def body() -> None:
        robot = RemoteRobot(f"ws://127.0.0.1:{port}")
        events = robot.events()
        with pytest.raises(RobotError, match="cannot reach"):
            await robot.connect()
        await asyncio.to_thread(robot_server_factory, fast=True, port=port)
        restored = await next_event(events, "connection_restored", timeout_s=15)
        assert restored.payload["first_contact"] is True
        await robot.configure(R_ON_S_OFF)  # and it works
        await robot.close()

    run(body(), timeout_s=50)

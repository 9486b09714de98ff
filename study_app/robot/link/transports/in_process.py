"""`InProcessRobot`: the simulated store robot inside the app's event loop.

The simulator behind a `CommandController` (`simulated_controller`, also what ``study-app
robot`` serves) runs in the app's own loop, in real time for the dashboard's live view or as
fast as possible (``realtime=False``) for rehearsals and tests. Commands go through the same
parsing, and events through the same edge checks (``link.edge.EventEdge``), as a remote
robot's.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator
from typing import Any

from study_app.json_values import json_safe
from study_app.robot.link import messages as m
from study_app.robot.link.command_controller import CommandController, ControllerConfig
from study_app.robot.link.edge import EventEdge
from study_app.robot.link.interface import Heartbeat, RobotClient, RobotError, RobotEvent, TaskSpec
from study_app.robot.link.transports.common import (
    CLOSED,
    CommandRefusedError,
    check_configure_ack,
    configure_body,
    event_stream,
)
from study_app.robot.params import RobotParams
from study_app.robot.types import Condition
from study_app.robot.world import World


def simulated_controller(
    *, world: World, params: RobotParams, seed: int = 0, config: ControllerConfig | None = None
) -> CommandController:
    """The simulated store robot, commanded by protocol messages (``seed``: sensor noise and
    pedestrians)."""
    from study_app.robot.sim.simulator import StoreSimulation

    return CommandController(
        backend=StoreSimulation(world=world, params=params, seed=seed),
        world=world,
        params=params,
        kind="simulated",
        config=config,
    )


class InProcessRobot(RobotClient):
    """The simulated robot, inside the app's event loop.

    Parameters
    ----------
    world, params
        The store and the robot's parameters (the protocol's ``[robot]`` section).
    realtime
        True (default): 10 Hz in wall-clock time, for the live view. False: as fast as possible.
    seed
        Seed of the simulation.
    heartbeat_interval_s
        How often a ``heartbeat`` event with the controller's state is emitted.
    """

    def __init__(
        self,
        *,
        world: World,
        params: RobotParams,
        realtime: bool = True,
        seed: int = 0,
        heartbeat_interval_s: float = 1.0,
        config: ControllerConfig | None = None,
    ) -> None:
        if heartbeat_interval_s <= 0:
            raise ValueError("heartbeat_interval_s must be > 0")
        self._config = config or ControllerConfig(realtime=realtime)
        self._world = world
        self._params = params
        self._seed = seed
        self._heartbeat_interval_s = heartbeat_interval_s
        self._controller: CommandController | None = None
        self._events: asyncio.Queue[Any] = asyncio.Queue()
        self._heartbeats: asyncio.Task[None] | None = None
        self._next_id = 0
        self._closed = False
        self._edge = EventEdge()

    @property
    def instance_id(self) -> str | None:
        return None if self._controller is None else self._controller.instance_id

    @property
    def controller(self) -> CommandController | None:
        """The simulated controller (for tests and the rehearsal), once connected."""
        return self._controller

    @property
    def connected(self) -> bool:
        return self._controller is not None and not self._closed

    def _on_event(self, message: dict[str, Any]) -> None:
        # The same checks as for a remote robot: the app never sees an unchecked event.
        payload = json_safe(message["payload"])
        self._events.put_nowait(self._edge.admit(message["kind"], payload, message["seq"]))

    async def connect(self) -> None:
        if self._closed:
            raise RobotError("the robot client is closed")
        if self._controller is not None:
            return
        controller = simulated_controller(
            world=self._world, params=self._params, seed=self._seed, config=self._config
        )
        controller.subscribe(self._on_event)
        await controller.start()
        self._controller = controller
        self._heartbeats = asyncio.get_running_loop().create_task(self._heartbeat_loop())

    async def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._heartbeats is not None:
            self._heartbeats.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._heartbeats
        if self._controller is not None:
            self._controller.unsubscribe(self._on_event)
            await self._controller.close()
        self._events.put_nowait(CLOSED)

    async def _heartbeat_loop(self) -> None:
        while True:
            await asyncio.sleep(self._heartbeat_interval_s)
            if self._controller is not None:
                self._events.put_nowait(Heartbeat(state=self._controller.state()))

    def _command(self, message_type: str, **fields: Any) -> dict[str, Any]:
        if not self.connected or self._controller is None:
            raise RobotError("the simulated robot is not running; call connect() first")
        self._next_id += 1
        command = m.parse_command(
            m.encode(m.command_message(message_type, self._next_id, **fields))
        )
        reply = self._controller.handle(command)
        if not reply["ok"]:
            raise CommandRefusedError(str(reply["error"]))
        return reply

    async def configure(self, condition: Condition) -> dict[str, Any]:
        body = configure_body(condition, revision=m.PROTOCOL_REVISION)
        reply = self._command("configure", condition=body)
        check_configure_ack(condition, reply, body)
        return reply

    async def go_to(self, place: str) -> dict[str, Any]:
        return self._command("go_to", place=place)

    async def start_task(self, task: TaskSpec) -> dict[str, Any]:
        return self._command("start_task", **task.to_dict())

    async def stop(self) -> dict[str, Any]:
        return self._command("stop")

    async def heartbeat(self) -> dict[str, Any]:
        return self._command("heartbeat")

    def events(self) -> AsyncIterator[RobotEvent]:
        return event_stream(self._events)

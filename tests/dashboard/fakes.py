"""A robot the test drives by hand: it acknowledges commands and emits what the test says."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from typing import Any

from study_app.robot.link.edge import event_from_dict
from study_app.robot.link.interface import RobotClient, RobotError, RobotEvent, TaskSpec
from study_app.robot.link.messages import condition_wire
from study_app.robot.types import Condition

_CLOSED = object()


class ManualRobot(RobotClient):
    """Records commands; events are pushed from the test's thread with `emit`."""

    def __init__(self) -> None:
        self.commands: list[tuple[str, Any]] = []
        self.is_connected = True
        self.refuse: str | None = None
        self._queue: asyncio.Queue[Any] | None = None
        self._loop: asyncio.AbstractEventLoop | None = None

    @property
    def connected(self) -> bool:
        return self.is_connected

    async def connect(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._queue = asyncio.Queue()

    async def close(self) -> None:
        if self._queue is not None:
            self._queue.put_nowait(_CLOSED)

    def _ack(self, kind: str, arg: Any = None) -> dict[str, Any]:
        if not self.is_connected:
            raise RobotError("not connected")
        if self.refuse:
            raise RobotError(self.refuse)
        self.commands.append((kind, arg))
        return {"ok": True, "kind": kind}

    async def configure(self, condition: Condition) -> dict[str, Any]:
        return self._ack("configure", condition_wire(condition))

    async def go_to(self, place: str) -> dict[str, Any]:
        return self._ack("go_to", place)

    async def start_task(self, task: TaskSpec) -> dict[str, Any]:
        return self._ack("start_task", task.to_dict())

    async def stop(self) -> dict[str, Any]:
        return self._ack("stop")

    async def heartbeat(self) -> dict[str, Any]:
        return self._ack("heartbeat")

    async def _events(self) -> AsyncIterator[RobotEvent]:
        assert self._queue is not None
        while True:
            item = await self._queue.get()
            if item is _CLOSED:
                return
            yield item

    def events(self) -> AsyncIterator[RobotEvent]:
        return self._events()

    def emit(self, kind: str, payload: dict[str, Any]) -> None:
        """Push an event into the app's loop (call from the test's thread)."""
        assert self._loop is not None and self._queue is not None
        event = event_from_dict(kind, payload)  # typed, through the link's edge checks
        self._loop.call_soon_threadsafe(self._queue.put_nowait, event)

    def cross(self, task_ref: str, *, aisle: str = "left", rotation: bool, slide: bool) -> None:
        """Do the task as a real robot would: a simulated crossing's telemetry, then task_done
        (the app measures the crossing from that telemetry; it refuses a task_done without)."""
        from study_app.robot.sim.pedestrian import PedestrianSpec
        from study_app.robot.sim.run import SimRun, simulate

        result = simulate(
            SimRun(
                condition=Condition.from_switches(rotation=rotation, slide=slide),
                walker=PedestrianSpec(),
                aisle=aisle,
                perception="model",
            )
        )
        for sample in result.samples:
            self.emit(
                "telemetry",
                {"task_ref": task_ref, "activity": "task", "sample": sample.to_dict()},
            )
        self.emit(
            "task_done", {"task_ref": task_ref, "metrics": None, "samples": len(result.samples)}
        )

    def last(self, kind: str) -> Any:
        return [arg for k, arg in self.commands if k == kind][-1]

    def configured(self) -> Condition:
        """The condition of the last ``configure`` the app sent (read back from its wire form)."""
        return Condition.from_dict(self.last("configure"))

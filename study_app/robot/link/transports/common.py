"""What both transports share: a refused command, the configure check, the event stream."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from typing import Any

from study_app.robot.link.interface import RobotError, RobotEvent
from study_app.robot.link.messages import condition_wire
from study_app.robot.types import Condition

# Put on an event queue when the client closes: the stream ends there.
CLOSED = object()


class CommandRefusedError(RobotError):
    """The controller answered a command with ``ok: false`` (the message says why)."""


def check_configure_ack(condition: Condition, reply: dict[str, Any]) -> None:
    """The ack of ``configure`` must echo the condition that was sent (a robot that runs
    another condition would silently spoil the session)."""
    echoed = reply.get("condition")
    sent = condition_wire(condition)
    if echoed != sent:
        raise CommandRefusedError(
            f"configure: the robot acknowledged the condition {echoed!r} but {sent!r} was sent"
        )


async def event_stream(queue: asyncio.Queue[Any]) -> AsyncIterator[RobotEvent]:
    """The events put on ``queue`` until `CLOSED`."""
    while True:
        item = await queue.get()
        if item is CLOSED:
            return
        yield item

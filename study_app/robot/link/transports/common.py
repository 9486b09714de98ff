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


def configure_body(condition: Condition, *, revision: int) -> dict[str, Any]:
    """What ``configure`` sends a robot of protocol ``revision`` for ``condition``; a
    condition it cannot take is refused here, before anything is sent, naming the robot's
    revision and the parameters."""
    try:
        return condition_wire(condition, revision=revision)
    except ValueError as exc:
        raise CommandRefusedError(f"configure: {exc}") from None


def check_configure_ack(condition: Condition, reply: dict[str, Any], sent: dict[str, Any]) -> None:
    """The ack of ``configure`` must echo the condition that was sent (``sent``, the wire
    form of ``condition``): a robot that runs another condition would silently spoil the
    session."""
    echoed = reply.get("condition")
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

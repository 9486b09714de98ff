"""The one small protocol the study app speaks to a robot controller.

Two implementations live beside it (``client.py``): the simulated robot inside the app (the
default) and a remote controller reached over a WebSocket (``study-app robot --port 8765``, and
any lab's real robot behind the same JSON messages, see ``docs/robot-protocol.md``).

Commands are coroutines that return the controller's acknowledgement (a JSON-able dict) or raise
`RobotError`; what happens afterwards arrives as `RobotEvent`s on ``events()``: ``arrived`` when
a ``go_to`` is done, ``telemetry`` at 10 Hz while a task runs, ``task_done`` with the task's
crossing metrics, ``heartbeat`` once a second, and ``connection_lost`` / ``connection_restored``
from the client itself when the link drops and comes back (the client re-sends the condition on
reconnect before anything else).
"""

from __future__ import annotations

import abc
from collections.abc import AsyncIterator
from dataclasses import dataclass, field
from typing import Any, Literal

from study_app.robot.types import Condition

EventKind = Literal[
    "condition_set",
    "arrived",
    "task_started",
    "telemetry",
    "task_done",
    "stopped",
    "heartbeat",
    "fault",
    "connection_lost",
    "connection_restored",
]


class RobotError(RuntimeError):
    """A command the controller refused or could not acknowledge in time."""


@dataclass(frozen=True)
class TaskSpec:
    """What the controller needs to run one shopping task's crossing."""

    task_ref: str  # the app's id for the task, echoed back in every event of that task
    aisle: str
    robot_waits_at: str
    # Simulation only: how the simulated person walks (PedestrianSpec fields) and which sensor
    # faults to inject; a real robot ignores both.
    pedestrian: dict[str, Any] | None = None
    faults: dict[str, Any] | None = None
    seed: int | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "task_ref": self.task_ref,
            "aisle": self.aisle,
            "robot_waits_at": self.robot_waits_at,
            "pedestrian": self.pedestrian,
            "faults": self.faults,
            "seed": self.seed,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TaskSpec:
        return cls(
            task_ref=str(data["task_ref"]),
            aisle=str(data["aisle"]),
            robot_waits_at=str(data["robot_waits_at"]),
            pedestrian=data.get("pedestrian"),
            faults=data.get("faults"),
            seed=data.get("seed"),
        )


@dataclass(frozen=True)
class RobotEvent:
    """Something the controller reports; ``payload`` is JSON-able."""

    kind: EventKind
    payload: dict[str, Any] = field(default_factory=dict)


class RobotClient(abc.ABC):
    """How the app commands a robot controller, simulated or remote."""

    @property
    @abc.abstractmethod
    def connected(self) -> bool:
        """True while commands can be sent."""

    @abc.abstractmethod
    async def connect(self) -> None:
        """Open the link (and keep reconnecting in the background after a drop)."""

    @abc.abstractmethod
    async def close(self) -> None:
        """Close the link; no more events."""

    @abc.abstractmethod
    async def configure(self, condition: Condition) -> dict[str, Any]:
        """Set the condition (rotation and slide switches) for the tasks that follow."""

    @abc.abstractmethod
    async def go_to(self, place: str) -> dict[str, Any]:
        """Send the robot to a named place; an ``arrived`` event follows."""

    @abc.abstractmethod
    async def start_task(self, task: TaskSpec) -> dict[str, Any]:
        """Start a task's crossing; ``telemetry`` events and one ``task_done`` follow."""

    @abc.abstractmethod
    async def stop(self) -> dict[str, Any]:
        """Stop the robot where it is and abandon the task in progress."""

    @abc.abstractmethod
    async def heartbeat(self) -> dict[str, Any]:
        """Ask the controller for its state (condition, busy, pose)."""

    @abc.abstractmethod
    def events(self) -> AsyncIterator[RobotEvent]:
        """The controller's events, in order; one consumer (the app's robot link)."""

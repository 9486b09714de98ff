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
from dataclasses import dataclass, field, fields
from typing import Any, ClassVar, Literal

from study_app.robot.types import Condition, Pose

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
    "message_refused",
    "events_missed",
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


class RobotEvent:
    """Something the controller (or the client about its link) reports: one of the typed
    events below. ``kind`` names it; ``payload`` is the JSON-able dict form (what goes into
    the audit log and what older consumers read)."""

    kind: ClassVar[EventKind]

    @property
    def payload(self) -> dict[str, Any]:
        return {f.name: _plain(getattr(self, f.name)) for f in fields(self)}  # type: ignore[arg-type]


def _plain(value: Any) -> Any:
    if isinstance(value, Condition | Pose):
        return value.to_dict()
    return value


@dataclass(frozen=True)
class ConditionSet(RobotEvent):
    """The controller applied a condition (after ``configure``)."""

    kind: ClassVar[EventKind] = "condition_set"
    condition: Condition
    label: str = ""


@dataclass(frozen=True)
class Arrived(RobotEvent):
    """A ``go_to`` is done: the robot stands at ``place``."""

    kind: ClassVar[EventKind] = "arrived"
    place: str
    pose: Pose | None = None


@dataclass(frozen=True)
class TaskStarted(RobotEvent):
    kind: ClassVar[EventKind] = "task_started"
    task_ref: str
    aisle: str
    condition: Condition


@dataclass(frozen=True)
class Telemetry(RobotEvent):
    """One 10 Hz sample; ``sample`` is the validated ``TelemetrySample`` dict (JSON-able)."""

    kind: ClassVar[EventKind] = "telemetry"
    task_ref: str | None
    activity: str
    sample: dict[str, Any]


@dataclass(frozen=True)
class TaskDone(RobotEvent):
    """A task is over. ``samples`` is the number of telemetry samples the robot says it sent;
    ``metrics`` the crossing metrics to store (the robot's, or the app's own computed from the
    stored telemetry when the robot sent none or only some: then ``robot_metrics`` keeps what
    the robot sent and ``metrics_source`` is ``"app"``)."""

    kind: ClassVar[EventKind] = "task_done"
    task_ref: str
    metrics: dict[str, Any] | None = None
    samples: int | None = None
    aisle: str | None = None
    condition: Condition | None = None
    duration_s: float | None = None
    robot_metrics: dict[str, Any] | None = None
    metrics_source: str = "robot"
    # Set by the app's link when the report came after the link dropped during the task and
    # was found genuine: lost_for_s, samples_before_drop, samples_after_drop, instance_id.
    late: dict[str, Any] | None = None


@dataclass(frozen=True)
class Stopped(RobotEvent):
    kind: ClassVar[EventKind] = "stopped"
    was: str
    task_ref: str | None = None
    reason: str = ""


@dataclass(frozen=True)
class Fault(RobotEvent):
    """The controller abandoned what it was doing; ``task_ref`` is the task it concerns
    (None: whatever was running)."""

    kind: ClassVar[EventKind] = "fault"
    message: str
    task_ref: str | None = None


@dataclass(frozen=True)
class Heartbeat(RobotEvent):
    """The controller's state, once a second (made by the client from the heartbeat reply)."""

    kind: ClassVar[EventKind] = "heartbeat"
    state: dict[str, Any] = field(default_factory=dict)

    @property
    def payload(self) -> dict[str, Any]:
        return dict(self.state)


@dataclass(frozen=True)
class ConnectionLost(RobotEvent):
    kind: ClassVar[EventKind] = "connection_lost"
    url: str
    reason: str
    task_ref: str | None = None
    silent_s: float | None = None


@dataclass(frozen=True)
class ConnectionRestored(RobotEvent):
    """The link is (back) up. ``first_contact``: the first connection of a client that could
    not reach the controller when it started. ``controller_restarted``: another controller
    process (``instance_id`` differs from ``previous_instance_id``) - restarted, or swapped."""

    kind: ClassVar[EventKind] = "connection_restored"
    url: str
    condition_resent: dict[str, Any] | None = None
    condition_error: str | None = None
    downtime_s: float | None = None
    controller_restarted: bool = False
    state: dict[str, Any] | None = None
    instance_id: str | None = None
    previous_instance_id: str | None = None
    first_contact: bool = False


@dataclass(frozen=True)
class MessageRefused(RobotEvent):
    """A message from the controller that broke the protocol, refused at the edge (never
    stored); ``message_kind`` and ``seq`` when they could be read."""

    kind: ClassVar[EventKind] = "message_refused"
    reason: str
    message_kind: str | None = None
    seq: int | None = None
    task_ref: str | None = None


@dataclass(frozen=True)
class EventsMissed(RobotEvent):
    """Events the controller numbered but could not deliver, even after a ``resume``."""

    kind: ClassVar[EventKind] = "events_missed"
    after_seq: int
    count: int
    task_ref: str | None = None


class RobotClient(abc.ABC):
    """How the app commands a robot controller, simulated or remote."""

    @property
    @abc.abstractmethod
    def connected(self) -> bool:
        """True while commands can be sent."""

    @property
    def instance_id(self) -> str | None:
        """The identity of the controller process connected (None: unknown)."""
        return None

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

"""The app's edge of the robot link: every event from a controller is checked here before the
app sees it (``docs/robot-protocol.md``, "What the app checks").

`EventEdge.admit` validates an event's payload against the model of its kind (finite numbers in
plausible ranges, known enums, required fields), checks that telemetry time ``t_s`` increases,
and returns a typed `RobotEvent` - or a `MessageRefused` naming the problem, so nothing invalid
is ever stored. Both clients (in-process and remote) use one edge per controller instance.
"""

from __future__ import annotations

from dataclasses import fields
from typing import Any

from study_app.robot.link import messages as m
from study_app.robot.link.interface import (
    Arrived,
    ConditionSet,
    ConnectionLost,
    ConnectionRestored,
    EventsMissed,
    Fault,
    Heartbeat,
    MessageRefused,
    RobotEvent,
    Stopped,
    TaskDone,
    TaskStarted,
    Telemetry,
)
from study_app.robot.types import Condition, Pose


def _condition(body: m.ConditionBody | None) -> Condition | None:
    return None if body is None else body.to_condition()


def _pose(body: m.PoseBody | None) -> Pose | None:
    return None if body is None else Pose(body.x_m, body.y_m, body.theta_rad)


def typed_event(kind: str, payload: Any) -> RobotEvent:
    """The typed event of a validated payload model (``messages.PAYLOAD_MODELS``)."""
    if kind == "telemetry":
        return Telemetry(
            task_ref=payload.task_ref,
            activity=payload.activity,
            sample=payload.sample.model_dump(mode="json"),
        )
    if kind == "task_done":
        metrics = payload.metrics
        return TaskDone(
            task_ref=payload.task_ref,
            metrics=None
            if metrics is None
            else metrics.model_dump(mode="json", exclude_unset=True),
            samples=payload.samples,
            aisle=payload.aisle,
            condition=_condition(payload.condition),
            duration_s=payload.duration_s,
        )
    if kind == "arrived":
        return Arrived(place=payload.place, pose=_pose(payload.pose))
    if kind == "task_started":
        return TaskStarted(
            task_ref=payload.task_ref,
            aisle=payload.aisle,
            condition=payload.condition.to_condition(),
        )
    if kind == "condition_set":
        return ConditionSet(condition=payload.condition.to_condition(), label=payload.label)
    if kind == "stopped":
        return Stopped(was=payload.was, task_ref=payload.task_ref, reason=payload.reason)
    if kind == "fault":
        return Fault(message=payload.message, task_ref=payload.task_ref)
    raise ValueError(f"unknown event kind {kind!r}")


def _readable_ref(payload: Any) -> str | None:
    ref = payload.get("task_ref") if isinstance(payload, dict) else None
    return ref if isinstance(ref, str) and 0 < len(ref) <= 200 else None


class EventEdge:
    """Checks the events of one controller instance (see the module docstring)."""

    def __init__(self) -> None:
        self._last_t_s: float | None = None

    def reset(self) -> None:
        """A new controller instance: its clock may start again."""
        self._last_t_s = None

    def admit(self, kind: str, payload: Any, seq: int | None = None) -> RobotEvent:
        where = kind if seq is None else f"{kind} #{seq}"
        if not isinstance(payload, dict):
            return MessageRefused(
                reason=f"{where}: the payload must be a JSON object",
                message_kind=kind,
                seq=seq,
            )
        try:
            model = m.parse_payload(kind, payload)
        except m.MessageError as exc:
            return MessageRefused(
                reason=f"{where}: {exc}",
                message_kind=kind,
                seq=seq,
                task_ref=_readable_ref(payload),
            )
        if kind == "telemetry":
            t_s = model.sample.t_s
            if self._last_t_s is not None and t_s <= self._last_t_s:
                return MessageRefused(
                    reason=(
                        f"{where}: sample.t_s went from {self._last_t_s:g} to {t_s:g} s; "
                        "it must increase from one sample to the next"
                    ),
                    message_kind=kind,
                    seq=seq,
                    task_ref=model.task_ref,
                )
            self._last_t_s = t_s
        return typed_event(kind, model)


_CLIENT_EVENTS: dict[str, type[RobotEvent]] = {
    "connection_lost": ConnectionLost,
    "connection_restored": ConnectionRestored,
    "message_refused": MessageRefused,
    "events_missed": EventsMissed,
}


def event_from_dict(kind: str, payload: dict[str, Any]) -> RobotEvent:
    """A typed event from its kind and dict form (test robots, replays): controller kinds go
    through the edge's checks; the client's own kinds take the fields they know."""
    if kind == "heartbeat":
        return Heartbeat(state=dict(payload))
    if kind in _CLIENT_EVENTS:
        cls = _CLIENT_EVENTS[kind]
        known = {f.name for f in fields(cls)}  # type: ignore[arg-type]
        values = {k: v for k, v in payload.items() if k in known}
        if cls is ConnectionLost:
            values.setdefault("url", "")
            values.setdefault("reason", "")
        elif cls is ConnectionRestored:
            values.setdefault("url", "")
        return cls(**values)
    return EventEdge().admit(kind, payload)

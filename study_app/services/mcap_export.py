"""A stored task's telemetry as an MCAP file (Foxglove, ``ros2 bag info``, the ``mcap`` CLI).

One file per task, JSON-encoded messages with JSON schemas, log times = the task's start plus
each sample's ``t_s``. Channels (map frame, metres, radians):

| topic | schema | what |
|---|---|---|
| ``/study_app/robot_pose`` | ``foxglove.PoseInFrame`` | the robot (simulation: truth) |
| ``/study_app/localisation`` | ``foxglove.PoseInFrame`` | the robot's own pose estimate |
| ``/cmd_vel`` | ``study_app.Twist`` | the velocity command, body frame (as geometry_msgs/Twist) |
| ``/study_app/people`` | ``foxglove.SceneUpdate`` | tracked people as cylinders (3D panel) |
| ``/study_app/person_truth`` | ``study_app.PersonState`` | the simulated person, where known |
| ``/study_app/phase`` | ``study_app.Phase`` | planner phase, rotation state, step side, t_cross |
| ``/study_app/telemetry`` | ``study_app.TelemetrySample`` | the whole stored sample |
| ``/scan`` | ``foxglove.LaserScan`` | the scan, where the robot recorded one with the sample |
| ``/study_app/commands`` | ``study_app.RobotCommand`` | commands sent to the robot for this task |
| ``/study_app/metrics`` | ``study_app.CrossingMetrics`` | the crossing metrics, once, at the end |

The metadata record ``study_app.task`` names the study, session, task, aisle and condition.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import IO, Any

from sqlmodel import Session, col, select

from study_app.models import (
    CrossingMetrics,
    Participant,
    RobotCommand,
    StudySession,
    Task,
    TelemetrySample,
)


class TaskNotFoundError(LookupError):
    """No task with that id."""


@dataclass(frozen=True, slots=True)
class McapSummary:
    """What a written file holds."""

    task_id: int
    messages: int
    samples: int
    topics: tuple[str, ...]
    start_ns: int
    end_ns: int


def _schema(title: str, properties: dict[str, Any] | None = None) -> bytes:
    body: dict[str, Any] = {"title": title, "type": "object"}
    if properties:
        body["properties"] = properties
    return json.dumps(body).encode()


_NUMBER = {"type": "number"}
_VEC3 = {"type": "object", "properties": {"x": _NUMBER, "y": _NUMBER, "z": _NUMBER}}
_TIME = {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}}
_POSE = {
    "type": "object",
    "properties": {
        "position": _VEC3,
        "orientation": {
            "type": "object",
            "properties": {"x": _NUMBER, "y": _NUMBER, "z": _NUMBER, "w": _NUMBER},
        },
    },
}
SCHEMAS: dict[str, bytes] = {
    "foxglove.PoseInFrame": _schema(
        "foxglove.PoseInFrame", {"timestamp": _TIME, "frame_id": {"type": "string"}, "pose": _POSE}
    ),
    "foxglove.SceneUpdate": _schema(
        "foxglove.SceneUpdate", {"deletions": {"type": "array"}, "entities": {"type": "array"}}
    ),
    "foxglove.LaserScan": _schema(
        "foxglove.LaserScan",
        {
            "timestamp": _TIME,
            "frame_id": {"type": "string"},
            "pose": _POSE,
            "start_angle": _NUMBER,
            "end_angle": _NUMBER,
            "ranges": {"type": "array", "items": _NUMBER},
            "intensities": {"type": "array", "items": _NUMBER},
        },
    ),
    "study_app.Twist": _schema("study_app.Twist", {"linear": _VEC3, "angular": _VEC3}),
    "study_app.PersonState": _schema("study_app.PersonState"),
    "study_app.Phase": _schema(
        "study_app.Phase",
        {
            "phase": {"type": "string"},
            "rotation_state": {"type": ["string", "null"]},
            "step_side": {"type": ["string", "null"]},
            "t_cross_s": {"type": ["number", "null"]},
        },
    ),
    "study_app.TelemetrySample": _schema("study_app.TelemetrySample"),
    "study_app.RobotCommand": _schema("study_app.RobotCommand"),
    "study_app.CrossingMetrics": _schema("study_app.CrossingMetrics"),
}
CHANNELS: dict[str, str] = {
    "/study_app/robot_pose": "foxglove.PoseInFrame",
    "/study_app/localisation": "foxglove.PoseInFrame",
    "/cmd_vel": "study_app.Twist",
    "/study_app/people": "foxglove.SceneUpdate",
    "/study_app/person_truth": "study_app.PersonState",
    "/study_app/phase": "study_app.Phase",
    "/study_app/telemetry": "study_app.TelemetrySample",
    "/scan": "foxglove.LaserScan",
    "/study_app/commands": "study_app.RobotCommand",
    "/study_app/metrics": "study_app.CrossingMetrics",
}


def _clean(value: Any) -> Any:
    """JSON has no NaN or infinity: null instead."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    return value


def _time(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _pose(pose: dict[str, Any], z_m: float = 0.0) -> dict[str, Any]:
    yaw = float(pose.get("theta_rad") or 0.0)
    return {
        "position": {"x": pose["x_m"], "y": pose["y_m"], "z": z_m},
        "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)},
    }


def _people_scene(people: list[dict[str, Any]], ns: int) -> dict[str, Any]:
    cylinders = [
        {
            "pose": _pose({"x_m": p["x_m"], "y_m": p["y_m"]}, 0.85),
            "size": {"x": 0.45, "y": 0.45, "z": 1.7},
            "bottom_scale": 1.0,
            "top_scale": 1.0,
            "color": {"r": 1.0, "g": 0.5, "b": 0.1, "a": 0.7},
        }
        for p in people
    ]
    entity = {
        "timestamp": _time(ns),
        "frame_id": "map",
        "id": "people",
        "lifetime": {"sec": 0, "nsec": 200_000_000},
        "frame_locked": False,
        "metadata": [],
        "arrows": [],
        "cubes": [],
        "spheres": [],
        "cylinders": cylinders,
        "lines": [],
        "triangles": [],
        "texts": [],
        "models": [],
    }
    return {"deletions": [], "entities": [entity]}


def _start_ns(task: Task) -> int:
    started = task.started_at
    if started is None:
        return 0
    if started.tzinfo is None:
        started = started.replace(tzinfo=UTC)
    return int(started.timestamp() * 1e9)


def _ns(dt: datetime | None) -> int | None:
    if dt is None:
        return None
    if dt.tzinfo is None:
        dt = dt.replace(tzinfo=UTC)
    return int(dt.timestamp() * 1e9)


def mcap_file_name(*, db: Session, task_id: int) -> str:
    """``<participant>-session<k>-task<n>.mcap`` (the participant's pseudonymous code)."""
    task = db.get(Task, task_id)
    if task is None:
        raise TaskNotFoundError(f"no task with id {task_id}")
    session = db.get(StudySession, task.session_id)
    participant = db.get(Participant, session.participant_id) if session else None
    code = participant.code if participant is not None else "participant"
    position = session.position if session is not None else 0
    return f"{code}-session{position}-task{task.number}.mcap"


def write_task_mcap(*, db: Session, task_id: int, out: IO[bytes]) -> McapSummary:
    """Write task ``task_id``'s telemetry, commands and metrics to ``out`` as MCAP.

    Raises `TaskNotFoundError` for an unknown task. A task without telemetry still gives a valid
    file (its commands and metadata).
    """
    from mcap.writer import CompressionType, Writer

    task = db.get(Task, task_id)
    if task is None:
        raise TaskNotFoundError(f"no task with id {task_id}")
    session = db.get(StudySession, task.session_id)
    rows = db.exec(
        select(TelemetrySample)
        .where(TelemetrySample.task_id == task_id)
        .order_by(col(TelemetrySample.t_s), col(TelemetrySample.id))
    ).all()
    commands = db.exec(
        select(RobotCommand)
        .where(RobotCommand.task_id == task_id)
        .order_by(col(RobotCommand.sent_at), col(RobotCommand.id))
    ).all()
    metrics = db.exec(select(CrossingMetrics).where(CrossingMetrics.task_id == task_id)).first()

    writer = Writer(out, compression=CompressionType.ZSTD)
    writer.start(profile="", library="study-app")
    schema_ids = {
        name: writer.register_schema(name=name, encoding="jsonschema", data=data)
        for name, data in SCHEMAS.items()
    }
    channel_ids = {
        topic: writer.register_channel(
            topic=topic, message_encoding="json", schema_id=schema_ids[schema]
        )
        for topic, schema in CHANNELS.items()
    }
    sequence = 0
    used: set[str] = set()
    first_ns = last_ns = start_ns = _start_ns(task)

    def emit(topic: str, ns: int, payload: dict[str, Any]) -> None:
        nonlocal sequence, first_ns, last_ns
        sequence += 1
        used.add(topic)
        first_ns = min(first_ns, ns)
        last_ns = max(last_ns, ns)
        writer.add_message(
            channel_id=channel_ids[topic],
            log_time=ns,
            publish_time=ns,
            sequence=sequence,
            data=json.dumps(_clean(payload), allow_nan=False).encode(),
        )

    for command in commands:
        ns = _ns(command.sent_at) or start_ns
        emit(
            "/study_app/commands",
            ns,
            {
                "kind": command.kind,
                "payload": command.payload,
                "ok": command.ok,
                "ack": command.ack,
            },
        )
    for row in rows:
        data = row.data
        ns = start_ns + int(round(row.t_s * 1e9))
        stamp = _time(ns)
        emit("/study_app/telemetry", ns, data)
        if data.get("robot_pose"):
            emit(
                "/study_app/robot_pose",
                ns,
                {"timestamp": stamp, "frame_id": "map", "pose": _pose(data["robot_pose"])},
            )
        if data.get("localisation"):
            emit(
                "/study_app/localisation",
                ns,
                {"timestamp": stamp, "frame_id": "map", "pose": _pose(data["localisation"])},
            )
        command_data = data.get("command")
        if command_data:
            emit(
                "/cmd_vel",
                ns,
                {
                    "linear": {"x": command_data["vx_mps"], "y": command_data["vy_mps"], "z": 0.0},
                    "angular": {"x": 0.0, "y": 0.0, "z": command_data["omega_radps"]},
                },
            )
        emit("/study_app/people", ns, _people_scene(list(data.get("people") or []), ns))
        if data.get("person_truth"):
            emit("/study_app/person_truth", ns, data["person_truth"])
        emit(
            "/study_app/phase",
            ns,
            {
                "phase": data.get("phase"),
                "rotation_state": data.get("rotation_state"),
                "step_side": data.get("step_side"),
                "t_cross_s": data.get("t_cross_s"),
            },
        )
        scan = data.get("scan")
        if isinstance(scan, dict) and scan.get("ranges_m"):
            ranges = list(scan["ranges_m"])
            start = float(scan.get("angle_min_rad", 0.0))
            step = float(scan.get("angle_increment_rad", 0.0))
            emit(
                "/scan",
                ns,
                {
                    "timestamp": stamp,
                    "frame_id": "base_laser",
                    "pose": _pose(data.get("robot_pose") or {"x_m": 0.0, "y_m": 0.0}),
                    "start_angle": start,
                    "end_angle": start + step * (len(ranges) - 1),
                    "ranges": ranges,
                    "intensities": [],
                },
            )
    if metrics is not None:
        emit("/study_app/metrics", last_ns, metrics.metrics)
    writer.add_metadata(
        "study_app.task",
        {
            "task_id": str(task_id),
            "task_number": str(task.number),
            "aisle": task.aisle,
            "status": task.status,
            "session_id": str(task.session_id),
            "session_position": str(session.position if session else ""),
            "condition": session.condition_label if session else "",
            "samples": str(len(rows)),
        },
    )
    writer.finish()
    return McapSummary(
        task_id=task_id,
        messages=sequence,
        samples=len(rows),
        topics=tuple(t for t in CHANNELS if t in used),
        start_ns=first_ns,
        end_ns=last_ns,
    )


def export_study_mcaps(
    *, db: Session, study_id: int, out_dir: Any
) -> list[tuple[str, McapSummary]]:
    """One ``.mcap`` per finished or failed task of the study in ``out_dir``; (name, summary)."""
    from pathlib import Path

    folder = Path(out_dir)
    folder.mkdir(parents=True, exist_ok=True)
    tasks = db.exec(
        select(Task)
        .join(StudySession, col(StudySession.id) == col(Task.session_id))
        .join(Participant, col(Participant.id) == col(StudySession.participant_id))
        .where(Participant.study_id == study_id)
        .order_by(col(Task.id))
    ).all()
    written = []
    for task in tasks:
        assert task.id is not None
        has_samples = db.exec(
            select(TelemetrySample.id).where(TelemetrySample.task_id == task.id).limit(1)
        ).first()
        if has_samples is None:
            continue
        name = mcap_file_name(db=db, task_id=task.id)
        path = folder / name
        partial = path.with_suffix(".mcap.part")
        try:
            with partial.open("wb") as handle:
                summary = write_task_mcap(db=db, task_id=task.id, out=handle)
            partial.replace(path)
        finally:
            partial.unlink(missing_ok=True)
        written.append((name, summary))
    return written

"""A stored task's telemetry as an MCAP file (``ros2 bag play``, Foxglove, the ``mcap`` CLI).

One file per task, log times = the task's start plus each sample's ``t_s``, messages in log
time order. Two encodings (`McapEncoding`):

- **ros2** (the default): ROS 2 messages, CDR-encoded with ``ros2msg`` schemas (the full
  concatenated ``.msg`` definitions, as rosbag2 writes them: ``ros2_msgdefs``), on the topics
  the robot's node uses. ``ros2 bag play`` replays it into RViz; Foxglove and ``mcap_ros2``
  decode it without ROS. Written by ``mcap-ros2-support`` (pure Python): no ROS needed.
- **json**: JSON messages with JSON schemas (``foxglove.*`` where Foxglove has one), for
  tools that read JSON.

ROS 2 channels (map frame, metres, radians; JSON strings where ROS has no message for it):

| topic | type | what |
|---|---|---|
| ``/amcl_pose`` | ``geometry_msgs/msg/PoseWithCovarianceStamped`` | the robot's own pose estimate |
| ``/study_app/robot_pose`` | ``geometry_msgs/msg/PoseStamped`` | the robot (simulation: truth) |
| ``/cmd_vel`` | ``geometry_msgs/msg/Twist`` | the velocity command, body frame |
| ``/study_app/people`` | ``geometry_msgs/msg/PoseArray`` | tracked people (facing their motion) |
| ``/study_app/markers`` | ``visualization_msgs/msg/MarkerArray`` | robot, goal, people |
| ``/study_app/state`` | ``std_msgs/msg/String`` | JSON: phase, rotation state, step side, ... |
| ``/scan`` | ``sensor_msgs/msg/LaserScan`` | the scan, where the robot stored one |
| ``/study_app/person_truth`` | ``std_msgs/msg/String`` | JSON: the simulated person, where known |
| ``/study_app/telemetry`` | ``std_msgs/msg/String`` | JSON: the whole stored sample |
| ``/study_app/commands`` | ``std_msgs/msg/String`` | JSON: commands sent for this task |
| ``/study_app/metrics`` | ``std_msgs/msg/String`` | JSON: the crossing metrics, once, at the end |

JSON channels (`CHANNELS`): the same content on ``/study_app/robot_pose`` and
``/study_app/localisation`` (``foxglove.PoseInFrame``), ``/cmd_vel`` (``study_app.Twist``),
``/study_app/people`` (``foxglove.SceneUpdate``), ``/study_app/phase``, ``/scan``
(``foxglove.LaserScan``), ``/study_app/person_truth``, ``/study_app/telemetry``,
``/study_app/commands``, ``/study_app/metrics``.

The metadata record ``study_app.task`` names the study, session, task, aisle and condition.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from datetime import UTC, datetime
from enum import StrEnum
from typing import IO, Any

from sqlmodel import Session, col, select

from study_app.json_values import json_safe
from study_app.models import (
    CrossingMetrics,
    Participant,
    RobotCommand,
    Study,
    StudySession,
    Task,
    TelemetrySample,
)
from study_app.robot.params import RobotParams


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


class McapEncoding(StrEnum):
    """How the messages of an exported ``.mcap`` are encoded."""

    ROS2 = "ros2"  # CDR + ros2msg schemas: ros2 bag play, RViz, Foxglove, mcap_ros2
    JSON = "json"  # JSON + JSON schemas: Foxglove, anything that reads JSON


DEFAULT_ENCODING = McapEncoding.ROS2

# topic -> ROS 2 type of the ros2 encoding (see the module docstring)
ROS2_CHANNELS: dict[str, str] = {
    "/amcl_pose": "geometry_msgs/msg/PoseWithCovarianceStamped",
    "/study_app/robot_pose": "geometry_msgs/msg/PoseStamped",
    "/cmd_vel": "geometry_msgs/msg/Twist",
    "/study_app/people": "geometry_msgs/msg/PoseArray",
    "/study_app/markers": "visualization_msgs/msg/MarkerArray",
    "/study_app/state": "std_msgs/msg/String",
    "/scan": "sensor_msgs/msg/LaserScan",
    "/study_app/person_truth": "std_msgs/msg/String",
    "/study_app/telemetry": "std_msgs/msg/String",
    "/study_app/commands": "std_msgs/msg/String",
    "/study_app/metrics": "std_msgs/msg/String",
}


@dataclass(frozen=True)
class _TaskRecord:
    """What the database holds about one task, for either encoding."""

    task: Task
    session: StudySession | None
    rows: list[TelemetrySample]
    commands: list[RobotCommand]
    metrics: dict[str, Any] | None
    robot: RobotParams
    start_ns: int

    def sample_ns(self, row: TelemetrySample) -> int:
        return self.start_ns + int(round(row.t_s * 1e9))

    def command_ns(self, command: RobotCommand) -> int:
        return _ns(command.sent_at) or self.start_ns

    @property
    def last_ns(self) -> int:
        times = [self.start_ns]
        times += [self.sample_ns(r) for r in self.rows]
        times += [self.command_ns(c) for c in self.commands]
        return max(times)


def _load(db: Session, task_id: int) -> _TaskRecord:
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
    return _TaskRecord(
        task=task,
        session=session,
        rows=list(rows),
        commands=list(commands),
        metrics=None if metrics is None else dict(metrics.metrics),
        robot=_robot_params(db, session),
        start_ns=_start_ns(task),
    )


def _robot_params(db: Session, session: StudySession | None) -> RobotParams:
    """The study protocol's robot (footprint, localisation noise), defaults without one."""
    from study_app.services.studies import protocol_of

    participant = db.get(Participant, session.participant_id) if session else None
    study = db.get(Study, participant.study_id) if participant else None
    if study is None:
        return RobotParams()
    return protocol_of(study).robot.params()


def write_task_mcap(
    *,
    db: Session,
    task_id: int,
    out: IO[bytes],
    encoding: McapEncoding = DEFAULT_ENCODING,
) -> McapSummary:
    """Write task ``task_id``'s telemetry, commands and metrics to ``out`` as MCAP.

    Raises `TaskNotFoundError` for an unknown task. A task without telemetry still gives a valid
    file (its commands and metadata).
    """
    record = _load(db, task_id)
    ros2 = encoding == McapEncoding.ROS2
    messages = _ros2_messages(record) if ros2 else _json_messages(record)
    # in log time order (commands interleaved with the samples); equal times keep their order
    messages.sort(key=lambda m: m[1])
    metadata = _metadata(record)
    if ros2:
        _write_ros2(out, messages, metadata)
        known: tuple[str, ...] = tuple(ROS2_CHANNELS)
    else:
        _write_json(out, messages, metadata)
        known = tuple(CHANNELS)
    used = {topic for topic, _, _ in messages}
    times = [ns for _, ns, _ in messages] or [record.start_ns]
    return McapSummary(
        task_id=task_id,
        messages=len(messages),
        samples=len(record.rows),
        topics=tuple(t for t in known if t in used),
        start_ns=min(times),
        end_ns=max(times),
    )


_Message = tuple[str, int, dict[str, Any]]  # topic, log time (ns), payload


def _metadata(record: _TaskRecord) -> dict[str, str]:
    task, session = record.task, record.session
    return {
        "task_id": str(task.id),
        "task_number": str(task.number),
        "aisle": task.aisle,
        "status": task.status,
        "session_id": str(task.session_id),
        "session_position": str(session.position if session else ""),
        "condition": session.condition_label if session else "",
        "samples": str(len(record.rows)),
    }


def _command_payload(command: RobotCommand) -> dict[str, Any]:
    return {"kind": command.kind, "payload": command.payload, "ok": command.ok, "ack": command.ack}


def _json_messages(record: _TaskRecord) -> list[_Message]:
    out: list[_Message] = []
    for command in record.commands:
        out.append(("/study_app/commands", record.command_ns(command), _command_payload(command)))
    for row in record.rows:
        data = row.data
        ns = record.sample_ns(row)
        stamp = _time(ns)
        out.append(("/study_app/telemetry", ns, data))
        if data.get("robot_pose"):
            pose = {"timestamp": stamp, "frame_id": "map", "pose": _pose(data["robot_pose"])}
            out.append(("/study_app/robot_pose", ns, pose))
        if data.get("localisation"):
            pose = {"timestamp": stamp, "frame_id": "map", "pose": _pose(data["localisation"])}
            out.append(("/study_app/localisation", ns, pose))
        command_data = data.get("command")
        if command_data:
            out.append(("/cmd_vel", ns, _twist(command_data)))
        out.append(("/study_app/people", ns, _people_scene(list(data.get("people") or []), ns)))
        if data.get("person_truth"):
            out.append(("/study_app/person_truth", ns, data["person_truth"]))
        out.append(("/study_app/phase", ns, _phase(data)))
        scan = _stored_scan(data)
        if scan is not None:
            ranges, start, step = scan
            out.append(
                (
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
            )
    if record.metrics is not None:
        out.append(("/study_app/metrics", record.last_ns, record.metrics))
    return out


def _twist(command: dict[str, Any]) -> dict[str, Any]:
    return {
        "linear": {"x": command["vx_mps"], "y": command["vy_mps"], "z": 0.0},
        "angular": {"x": 0.0, "y": 0.0, "z": command["omega_radps"]},
    }


def _phase(data: dict[str, Any]) -> dict[str, Any]:
    return {
        "phase": data.get("phase"),
        "rotation_state": data.get("rotation_state"),
        "step_side": data.get("step_side"),
        "t_cross_s": data.get("t_cross_s"),
    }


def _stored_scan(data: dict[str, Any]) -> tuple[list[float], float, float] | None:
    scan = data.get("scan")
    if not (isinstance(scan, dict) and scan.get("ranges_m")):
        return None
    ranges = [math.inf if r is None else float(r) for r in scan["ranges_m"]]
    return (
        ranges,
        float(scan.get("angle_min_rad", 0.0)),
        float(scan.get("angle_increment_rad", 0.0)),
    )


def _write_json(out: IO[bytes], messages: list[_Message], metadata: dict[str, str]) -> None:
    from mcap.writer import CompressionType, Writer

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
    for sequence, (topic, ns, payload) in enumerate(messages, start=1):
        writer.add_message(
            channel_id=channel_ids[topic],
            log_time=ns,
            publish_time=ns,
            sequence=sequence,
            data=json.dumps(json_safe(payload), allow_nan=False).encode(),
        )
    writer.add_metadata("study_app.task", metadata)
    writer.finish()


# ------------------------------------------------------------------------------ ROS 2 (CDR)
def _ros_time(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def _header(ns: int, frame_id: str = "map") -> dict[str, Any]:
    return {"stamp": _ros_time(ns), "frame_id": frame_id}


def _string(value: Any) -> dict[str, Any]:
    return {"data": json.dumps(json_safe(value), allow_nan=False)}


def _ros2_messages(record: _TaskRecord) -> list[_Message]:
    from study_app.robot.ros2.markers import LIFETIME_S, marker_specs
    from study_app.robot.types import PersonEstimate, Pose

    robot = record.robot
    radius_m = robot.body.footprint_radius_m
    position_var = robot.perception.localisation_noise_m**2
    heading_var = math.radians(robot.perception.localisation_heading_noise_deg) ** 2
    out: list[_Message] = []
    for command in record.commands:
        out.append(
            ("/study_app/commands", record.command_ns(command), _string(_command_payload(command)))
        )
    for row in record.rows:
        data = row.data
        ns = record.sample_ns(row)
        out.append(("/study_app/telemetry", ns, _string(data)))
        estimate = data.get("localisation") or data.get("robot_pose")
        if estimate:
            # as the node publishes /amcl_pose (AMCL's message: x, y, yaw variances)
            covariance = [0.0] * 36
            covariance[0] = covariance[7] = position_var
            covariance[35] = heading_var
            pose_cov = {"pose": _pose(estimate), "covariance": covariance}
            out.append(("/amcl_pose", ns, {"header": _header(ns), "pose": pose_cov}))
        if data.get("robot_pose"):
            out.append(
                (
                    "/study_app/robot_pose",
                    ns,
                    {"header": _header(ns), "pose": _pose(data["robot_pose"])},
                )
            )
        if data.get("command"):
            out.append(("/cmd_vel", ns, _twist(data["command"])))
        people = [PersonEstimate.from_dict(p) for p in data.get("people") or []]
        poses = [
            _pose(
                {
                    "x_m": p.x_m,
                    "y_m": p.y_m,
                    "theta_rad": math.atan2(p.vy_mps, p.vx_mps) if p.speed_mps > 0.05 else 0.0,
                }
            )
            for p in people
        ]
        out.append(("/study_app/people", ns, {"header": _header(ns), "poses": poses}))
        if estimate:
            goal = data.get("goal")
            specs = marker_specs(
                pose=Pose.from_dict(estimate),
                goal=None if not goal else Pose.from_dict(goal),
                people=people,
                footprint_radius_m=radius_m,
            )
            lifetime = {"sec": 0, "nanosec": int(LIFETIME_S * 1e9)}
            markers = [
                {
                    "header": _header(ns),
                    "ns": spec.ns,
                    "id": spec.ident,
                    "type": spec.kind,
                    "action": 0,  # ADD
                    "pose": _pose(spec.pose.to_dict(), spec.z_m),
                    "scale": dict(zip("xyz", spec.scale, strict=True)),
                    "color": dict(zip("rgba", spec.rgba, strict=True)),
                    "lifetime": lifetime,
                }
                for spec in specs
            ]
            out.append(("/study_app/markers", ns, {"markers": markers}))
        out.append(("/study_app/state", ns, _string(_state(data))))
        if data.get("person_truth"):
            out.append(("/study_app/person_truth", ns, _string(data["person_truth"])))
        scan = _stored_scan(data)
        if scan is not None:
            ranges, start, step = scan
            out.append(
                (
                    "/scan",
                    ns,
                    {
                        "header": _header(ns, "base_laser"),
                        "angle_min": start,
                        "angle_max": start + step * (len(ranges) - 1),
                        "angle_increment": step,
                        "range_min": 0.0,
                        "range_max": max((r for r in ranges if math.isfinite(r)), default=0.0),
                        "ranges": ranges,
                        "intensities": [],
                    },
                )
            )
    if record.metrics is not None:
        out.append(("/study_app/metrics", record.last_ns, _string(record.metrics)))
    return out


def _state(data: dict[str, Any]) -> dict[str, Any]:
    """The node's ``/study_app/state`` JSON, from a stored sample."""
    return {
        "t_s": data.get("t_s"),
        "activity": "task",
        **_phase(data),
        "pose": data.get("localisation") or data.get("robot_pose"),
        "goal": data.get("goal"),
        "command": data.get("command"),
        "people": list(data.get("people") or []),
        "tracking_lost": bool(data.get("tracking_lost")),
    }


def _write_ros2(out: IO[bytes], messages: list[_Message], metadata: dict[str, str]) -> None:
    from mcap_ros2.writer import Writer

    from study_app.services.ros2_msgdefs import full_definition

    writer = Writer(out)
    schemas = {
        type_name: writer.register_msgdef(type_name, full_definition(type_name))
        for type_name in sorted(set(ROS2_CHANNELS.values()))
    }
    for sequence, (topic, ns, payload) in enumerate(messages, start=1):
        writer.write_message(
            topic=topic,
            schema=schemas[ROS2_CHANNELS[topic]],
            message=payload,
            log_time=ns,
            publish_time=ns,
            sequence=sequence,
        )
    writer.add_metadata("study_app.task", metadata)
    writer.finish()


def export_study_mcaps(
    *, db: Session, study_id: int, out_dir: Any, encoding: McapEncoding = DEFAULT_ENCODING
) -> list[tuple[str, McapSummary]]:
    """One ``.mcap`` per task of the study that has telemetry, in ``out_dir``; (name, summary)."""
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
                summary = write_task_mcap(db=db, task_id=task.id, out=handle, encoding=encoding)
            partial.replace(path)
        finally:
            partial.unlink(missing_ok=True)
        written.append((name, summary))
    return written

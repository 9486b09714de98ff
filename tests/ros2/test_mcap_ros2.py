"""A task's MCAP file in ROS 2 messages (the default): CDR with rosbag2's ``ros2msg`` schemas,
read back with the ``mcap`` reader and ``mcap_ros2``'s decoder (no ROS), and - with the
``[ros2]`` extra - deserialised by rclpy into the real message classes."""

from __future__ import annotations

import io
import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from sqlmodel import Session, col, select

from study_app.models import TelemetrySample
from study_app.robot.params import RobotParams
from study_app.services import ros2_msgdefs
from study_app.services.mcap_export import ROS2_CHANNELS, McapEncoding, write_task_mcap
from study_app.settings import Settings
from tests.dashboard.conftest import (  # noqa: F401
    answer_questionnaire,
    enrol,
    fast_client,
    login,
    run_tasks,
    users,
)
from tests.robot_link._harness import study_app_command
from tests.ros2.test_mcap_export import finished_session  # noqa: F401

pytestmark = pytest.mark.slow

SEPARATOR = "\n" + "=" * 80 + "\nMSG: "


def _yaw(q: Any) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _stamp_ns(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _decode(data: bytes) -> dict[str, list[tuple[int, Any, bytes]]]:
    """topic -> [(log time, decoded message, raw CDR bytes)], checking every record's
    encodings and schema on the way; messages must come in log time order in the file."""
    reader = make_reader(io.BytesIO(data), decoder_factories=[DecoderFactory()])
    assert reader.get_header().profile == "ros2"
    # ros2 bag info/play read the message counts and times from the statistics record
    summary = reader.get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count > 0
    topics: dict[str, list[tuple[int, Any, bytes]]] = {}
    last = -1
    for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
        assert schema is not None and channel.message_encoding == "cdr"
        assert schema.encoding == "ros2msg"
        assert schema.name == ROS2_CHANNELS[channel.topic], channel.topic
        assert schema.data.decode() == ros2_msgdefs.full_definition(schema.name)
        assert message.log_time >= last, "messages out of log time order"
        last = message.log_time
        topics.setdefault(channel.topic, []).append((message.log_time, decoded, message.data))
    return topics


def _rows(database_url: str, task_id: int) -> list[TelemetrySample]:
    from study_app.db import make_engine

    engine = make_engine(database_url)
    with Session(engine) as db:
        rows = db.exec(
            select(TelemetrySample)
            .where(TelemetrySample.task_id == task_id)
            .order_by(col(TelemetrySample.t_s), col(TelemetrySample.id))
        ).all()
    engine.dispose()
    return list(rows)


def test_the_download_is_ros2_messages_that_decode_to_the_stored_values(
    finished_session: tuple[Any, dict[str, str], dict[str, Any]],  # noqa: F811
    app_settings: Settings,
) -> None:
    client, _headers, state = finished_session
    task = state["tasks"][0]
    response = client.get(f"/api/tasks/{task['id']}/telemetry.mcap")
    assert response.status_code == 200, response.text
    topics = _decode(response.content)
    rows = _rows(app_settings.database_url, task["id"])
    assert len(rows) == task["samples"] > 50

    per_sample = (
        "/amcl_pose",
        "/study_app/robot_pose",
        "/cmd_vel",
        "/study_app/people",
        "/study_app/markers",
        "/study_app/state",
        "/study_app/telemetry",
    )
    for topic in per_sample:
        assert len(topics[topic]) == len(rows), topic
    radius_m = RobotParams().body.footprint_radius_m
    tracked_somewhere = False
    for i, row in enumerate(rows):
        data = row.data
        ns = topics["/amcl_pose"][i][0]
        estimate = data["localisation"]
        amcl = topics["/amcl_pose"][i][1]
        assert _stamp_ns(amcl.header) == ns and amcl.header.frame_id == "map"
        assert amcl.pose.pose.position.x == pytest.approx(estimate["x_m"])
        assert amcl.pose.pose.position.y == pytest.approx(estimate["y_m"])
        assert _yaw(amcl.pose.pose.orientation) == pytest.approx(estimate["theta_rad"], abs=1e-9)
        assert len(amcl.pose.covariance) == 36 and amcl.pose.covariance[0] > 0
        truth = topics["/study_app/robot_pose"][i][1]
        assert truth.pose.position.x == pytest.approx(data["robot_pose"]["x_m"])
        assert _yaw(truth.pose.orientation) == pytest.approx(
            data["robot_pose"]["theta_rad"], abs=1e-9
        )
        twist = topics["/cmd_vel"][i][1]
        assert (twist.linear.x, twist.linear.y, twist.angular.z) == pytest.approx(
            (data["command"]["vx_mps"], data["command"]["vy_mps"], data["command"]["omega_radps"])
        )
        people = topics["/study_app/people"][i][1]
        assert [c for p in people.poses for c in (p.position.x, p.position.y)] == pytest.approx(
            [c for p in data["people"] for c in (p["x_m"], p["y_m"])]
        )
        tracked_somewhere |= bool(people.poses)
        markers = {(m.ns, m.id): m for m in topics["/study_app/markers"][i][1].markers}
        footprint = markers[("footprint", 0)]
        assert footprint.type == 3 and footprint.scale.x == pytest.approx(2 * radius_m)
        assert footprint.pose.position.x == pytest.approx(estimate["x_m"])
        assert {k for k in markers if k[0] == "people"} == {
            ("people", p["track_id"]) for p in data["people"]
        }
        assert (("goal", 0) in markers) == bool(data.get("goal"))
        state_json = json.loads(topics["/study_app/state"][i][1].data)
        assert state_json["phase"] == data["phase"]
        assert state_json["rotation_state"] == data.get("rotation_state")
        stored = json.loads(topics["/study_app/telemetry"][i][1].data)
        assert stored["t_s"] == data["t_s"] and stored["phase"] == data["phase"]
        assert stored["robot_pose"] == pytest.approx(data["robot_pose"])
    assert tracked_somewhere
    # samples 0.1 s apart, as stored
    times = [t for t, _, _ in topics["/cmd_vel"]]
    assert all(abs((b - a) / 1e9 - 0.1) < 1e-6 for a, b in zip(times, times[1:], strict=False))
    phases = {json.loads(m.data)["phase"] for _, m, _ in topics["/study_app/state"]}
    assert {"step", "slide"} <= phases or {"step", "wait"} <= phases
    commands = [json.loads(m.data) for _, m, _ in topics["/study_app/commands"]]
    assert "start_task" in [c["kind"] for c in commands]
    (metrics_time, metrics, _), *more = topics["/study_app/metrics"]
    assert not more and json.loads(metrics.data)["reached_goal"] is True
    assert metrics_time == max(t for entries in topics.values() for t, _, _ in entries)
    # the JSON encoding is still there on request
    as_json = client.get(f"/api/tasks/{task['id']}/telemetry.mcap", params={"encoding": "json"})
    assert as_json.status_code == 200
    reader = make_reader(io.BytesIO(as_json.content))
    assert {c.message_encoding for c in reader.get_summary().channels.values()} == {"json"}
    bad = client.get(f"/api/tasks/{task['id']}/telemetry.mcap", params={"encoding": "xml"})
    assert bad.status_code == 422


def test_a_stored_scan_comes_out_as_a_laser_scan(
    finished_session: tuple[Any, dict[str, str], dict[str, Any]],  # noqa: F811
    app_settings: Settings,
) -> None:
    from study_app.db import make_engine

    _client, _headers, state = finished_session
    task_id = state["tasks"][1]["id"]
    ranges = [1.0 + 0.01 * k for k in range(360)]
    ranges[7] = None  # type: ignore[call-overload] # no return (stored as null)
    engine = make_engine(app_settings.database_url)
    with Session(engine) as db:
        row = db.exec(select(TelemetrySample).where(TelemetrySample.task_id == task_id)).first()
        assert row is not None
        row.data = {
            **row.data,
            "scan": {"ranges_m": ranges, "angle_min_rad": -math.pi, "angle_increment_rad": 0.0175},
        }
        db.add(row)
        db.commit()
        buffer = io.BytesIO()
        summary = write_task_mcap(db=db, task_id=task_id, out=buffer)
    engine.dispose()
    assert "/scan" in summary.topics
    (_, scan, _), *more = _decode(buffer.getvalue())["/scan"]
    assert not more and scan.header.frame_id == "base_laser"
    assert scan.angle_min == pytest.approx(-math.pi)
    assert scan.angle_increment == pytest.approx(0.0175)
    assert len(scan.ranges) == 360 and math.isinf(scan.ranges[7])
    assert scan.ranges[100] == pytest.approx(2.0, abs=1e-6)  # float32


def test_export_writes_ros2_files_by_default_and_json_on_request(
    finished_session: tuple[Any, dict[str, str], dict[str, Any]],  # noqa: F811
    app_settings: Settings,
    tmp_path: Path,
) -> None:
    client, _headers, state = finished_session
    answer_questionnaire(app_settings.database_url, client, state["questionnaire"]["url"])
    env = {**os.environ, "STUDY_APP_DATABASE_URL": app_settings.database_url}
    sizes: dict[str, int] = {}
    for encoding in (None, "json"):
        out = tmp_path / (encoding or "default")
        extra = [] if encoding is None else ["--mcap-encoding", encoding]
        result = subprocess.run(
            [*study_app_command(), "export", "--out", str(out), "--mcap", *extra, "--json"],
            capture_output=True,
            text=True,
            env=env,
            timeout=120,
        )
        assert result.returncode == 0, result.stderr
        files = json.loads(result.stdout)["files"]
        path = Path(files["mcap/P01-session1-task1.mcap"])
        reader = make_reader(io.BytesIO(path.read_bytes()))
        wanted = "json" if encoding == "json" else "cdr"
        assert {c.message_encoding for c in reader.get_summary().channels.values()} == {wanted}
        sizes[encoding or "ros2"] = path.stat().st_size
    print(f"task 1 .mcap sizes: {sizes}")  # the report quotes them
    refused = subprocess.run(
        [*study_app_command(), "export", "--out", str(tmp_path / "x"), "--mcap",
         "--mcap-encoding", "cdr"],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )  # fmt: skip
    assert refused.returncode == 2 and "--mcap-encoding" in refused.stderr
    assert not (tmp_path / "x").exists()


def test_every_definition_names_each_dependency_once_after_its_delimiter() -> None:
    for type_name in set(ROS2_CHANNELS.values()):
        text = ros2_msgdefs.full_definition(type_name)
        parts = text.split(SEPARATOR)
        names = [p.split("\n", 1)[0] for p in parts[1:]]
        assert len(names) == len(set(names)), type_name
        # every type a field uses is defined in the text
        defined = {ros2_msgdefs.short_name(type_name), *names}
        for part in parts:
            body = part.split("\n", 1)[1] if part is not parts[0] else part
            package = (names[parts.index(part) - 1] if part is not parts[0] else type_name).split(
                "/"
            )[0]
            for line in body.splitlines():
                field_type = line.split()[0].split("[")[0] if line.strip() else ""
                if not field_type or field_type in ros2_msgdefs._PRIMITIVES or "=" in line:
                    continue
                full = field_type if "/" in field_type else f"{package}/{field_type}"
                assert full in defined, (type_name, full)
    marker_array = ros2_msgdefs.full_definition("visualization_msgs/msg/MarkerArray")
    # each definition keeps its final newline and the delimiter starts on a new line (rosbag2)
    assert marker_array.startswith("Marker[] markers\n" + SEPARATOR + "visualization_msgs/Marker\n")
    with pytest.raises(KeyError, match="nav_msgs/msg/Odometry"):
        ros2_msgdefs.full_definition("nav_msgs/msg/Odometry")


def _strip_comments(text: str) -> list[str]:
    lines = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            lines.append(" ".join(line.split()))
    return lines


@pytest.mark.ros2
def test_the_definitions_are_those_of_the_installed_ros2_packages() -> None:
    share = Path(sys.prefix) / "share"
    for name, text in ros2_msgdefs.DEFINITIONS.items():
        package, type_ = name.split("/")
        msg_file = share / package / "msg" / f"{type_}.msg"
        assert msg_file.is_file(), msg_file
        assert _strip_comments(text) == _strip_comments(msg_file.read_text()), name


@pytest.mark.ros2
def test_rclpy_deserialises_every_channel_into_the_real_message_class(
    finished_session: tuple[Any, dict[str, str], dict[str, Any]],  # noqa: F811
    app_settings: Settings,
) -> None:
    """The bytes are what ROS expects: rclpy's deserialize_message reads each channel's
    messages into the installed message class with the values mcap_ros2 decoded."""
    import importlib

    from rclpy.serialization import deserialize_message, serialize_message

    from study_app.db import make_engine

    _client, _headers, state = finished_session
    engine = make_engine(app_settings.database_url)
    with Session(engine) as db:
        buffer = io.BytesIO()
        write_task_mcap(
            db=db, task_id=state["tasks"][0]["id"], out=buffer, encoding=McapEncoding.ROS2
        )
    engine.dispose()
    topics = _decode(buffer.getvalue())
    assert set(topics) >= {"/amcl_pose", "/cmd_vel", "/study_app/markers", "/study_app/people"}
    for topic, entries in topics.items():
        package, _, type_ = ROS2_CHANNELS[topic].split("/")
        cls = getattr(importlib.import_module(f"{package}.msg"), type_)
        for _, decoded, raw in entries[:: max(1, len(entries) // 10)]:
            message = deserialize_message(raw, cls)
            # and back: rclpy lays the message out as we did (same size; only the alignment
            # padding may differ, which CDR leaves unspecified and Fast CDR does not clear)
            assert len(serialize_message(message)) == len(raw), topic
            if topic == "/amcl_pose":
                assert message.pose.pose.position.x == decoded.pose.pose.position.x
                assert list(message.pose.covariance) == list(decoded.pose.covariance)
            elif topic == "/cmd_vel":
                assert message.linear.x == decoded.linear.x
                assert message.angular.z == decoded.angular.z
            elif topic == "/study_app/markers":
                assert [(mk.ns, mk.id, mk.type) for mk in message.markers] == [
                    (mk.ns, mk.id, mk.type) for mk in decoded.markers
                ]
                assert all(mk.lifetime.nanosec == 500_000_000 for mk in message.markers)
            elif topic == "/study_app/people":
                assert [p.position.y for p in message.poses] == [
                    p.position.y for p in decoded.poses
                ]
            elif ROS2_CHANNELS[topic] == "std_msgs/msg/String":
                assert json.loads(message.data) == json.loads(decoded.data)

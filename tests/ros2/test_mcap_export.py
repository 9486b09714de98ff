"""Stored tasks as MCAP files in JSON messages (no ROS needed): the dashboard download and
``study-app export --mcap`` with the json encoding, read back with the ``mcap`` reader. The
ROS 2 encoding (the default) is ``test_mcap_ros2.py``."""

from __future__ import annotations

import io
import json
import os
import subprocess
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader
from sqlmodel import Session, col, select

from study_app.models import TelemetrySample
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

pytestmark = pytest.mark.slow


def _read(data: bytes) -> tuple[dict[str, list[tuple[int, Any]]], dict[str, dict[str, str]]]:
    reader = make_reader(io.BytesIO(data))
    topics: dict[str, list[tuple[int, Any]]] = {}
    for schema, channel, message in reader.iter_messages(log_time_order=True):
        assert channel.message_encoding == "json" and schema is not None
        assert schema.encoding == "jsonschema" and json.loads(schema.data)["title"] == schema.name
        topics.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data)))
    metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    return topics, metadata


@pytest.fixture
def finished_session(fast_client: Any) -> tuple[Any, dict[str, str], dict[str, Any]]:  # noqa: F811
    headers = login(fast_client, "alice")
    session_id = enrol(fast_client, headers, "P01")["sessions"][0]["id"]
    state = run_tasks(fast_client, headers, session_id)
    return fast_client, headers, state


def test_a_task_downloads_as_mcap_with_every_sample(
    finished_session: tuple[Any, dict[str, str], dict[str, Any]], app_settings: Settings
) -> None:
    client, _headers, state = finished_session
    task = state["tasks"][0]
    page = client.get(f"/sessions/{state['id']}")
    assert f"/api/tasks/{task['id']}/telemetry.mcap" in page.text

    response = client.get(f"/api/tasks/{task['id']}/telemetry.mcap", params={"encoding": "json"})
    assert response.status_code == 200, response.text
    assert response.headers["content-disposition"].endswith('-session1-task1.mcap"')
    topics, metadata = _read(response.content)

    from study_app.db import make_engine

    engine = make_engine(app_settings.database_url)
    with Session(engine) as db:
        rows = db.exec(
            select(TelemetrySample)
            .where(TelemetrySample.task_id == task["id"])
            .order_by(col(TelemetrySample.t_s))
        ).all()
    engine.dispose()
    assert len(rows) == task["samples"] > 50
    for topic in (
        "/study_app/telemetry",
        "/study_app/robot_pose",
        "/cmd_vel",
        "/study_app/people",
        "/study_app/phase",
    ):
        assert len(topics[topic]) == len(rows), topic
    assert len(topics["/study_app/metrics"]) == 1
    assert topics["/study_app/metrics"][0][1]["reached_goal"] is True
    assert "start_task" in [m["kind"] for _, m in topics["/study_app/commands"]]
    # samples 0.1 s apart in log time, the stored values unchanged
    times = [t for t, _ in topics["/study_app/robot_pose"]]
    assert all(abs((b - a) / 1e9 - 0.1) < 1e-6 for a, b in zip(times, times[1:], strict=False))
    middle = len(rows) // 2
    pose = topics["/study_app/robot_pose"][middle][1]
    assert pose["frame_id"] == "map"
    assert pose["pose"]["position"]["x"] == pytest.approx(rows[middle].data["robot_pose"]["x_m"])
    twist = topics["/cmd_vel"][middle][1]
    assert twist["linear"]["x"] == pytest.approx(rows[middle].data["command"]["vx_mps"])
    phases = {m["phase"] for _, m in topics["/study_app/phase"]}
    assert {"step", "slide"} <= phases or {"step", "wait"} <= phases
    people = [m for _, m in topics["/study_app/people"] if m["entities"][0]["cylinders"]]
    assert people
    assert metadata["study_app.task"]["aisle"] == task["aisle"]
    assert metadata["study_app.task"]["samples"] == str(len(rows))

    assert client.get("/api/tasks/999999/telemetry.mcap").status_code == 404


def test_blind_mode_refuses_the_download(
    finished_session: tuple[Any, dict[str, str], dict[str, Any]],
) -> None:
    client, headers, state = finished_session
    client.post("/api/auth/blind", json={"blind": True}, headers=headers)
    response = client.get(f"/api/tasks/{state['tasks'][0]['id']}/telemetry.mcap")
    assert response.status_code == 403
    assert "blind" in response.json()["detail"]


def test_export_writes_one_mcap_per_task(
    finished_session: tuple[Any, dict[str, str], dict[str, Any]],
    app_settings: Settings,
    tmp_path: Path,
) -> None:
    client, _headers, state = finished_session
    # the regular exports need the session's questionnaire
    answer_questionnaire(app_settings.database_url, client, state["questionnaire"]["url"])
    out = tmp_path / "out"
    result = subprocess.run(
        [
            *study_app_command(),
            "export",
            "--out",
            str(out),
            "--mcap",
            "--mcap-encoding",
            "json",
            "--json",
        ],
        capture_output=True,
        text=True,
        env={**os.environ, "STUDY_APP_DATABASE_URL": app_settings.database_url},
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    files = json.loads(result.stdout)["files"]
    names = sorted(n for n in files if n.startswith("mcap/"))
    assert names == [f"mcap/P01-session1-task{n}.mcap" for n in (1, 2, 3)]
    for name in names:
        topics, _ = _read(Path(files[name]).read_bytes())
        assert len(topics["/study_app/telemetry"]) > 50
    assert not list((out / "mcap").glob("*.part"))

    refused = subprocess.run(
        [
            *study_app_command(),
            "export",
            "--out",
            str(tmp_path / "x"),
            "--mcap",
            "--input",
            str(tmp_path / "none.csv"),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert refused.returncode == 2 and "--mcap" in refused.stderr
    assert not (tmp_path / "x").exists()

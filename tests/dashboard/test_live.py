"""The live view's data: the store map, the WebSocket stream, replays from stored telemetry."""

from __future__ import annotations

from typing import Any

from tests.dashboard.conftest import enrol, login, run_tasks


def test_the_world_has_walls_shelves_aisles_and_the_robot_footprint(fast_client: Any) -> None:
    login(fast_client, "bob")
    world = fast_client.get("/api/live/world").json()
    assert world["name"] == "senft2020_store"
    assert len(world["boundary"]["points"]) >= 3
    assert world["shelves"], "the central shelves are drawn"
    assert {a["name"] for a in world["aisles"]} == {"left", "right"}
    assert all(abs(a["width_m"] - 0.95) < 1e-9 for a in world["aisles"])
    assert world["robot_radius_m"] == 0.27


def test_the_websocket_streams_status_and_samples_while_a_task_runs(fast_client: Any) -> None:
    headers = login(fast_client, "alice")
    session_id = enrol(fast_client, headers, "P01")["sessions"][0]["id"]
    with fast_client.websocket_connect("/api/live/ws") as socket:
        first = socket.receive_json()
        assert first["type"] == "status" and first["state"] == "connected"
        fast_client.post(f"/api/sessions/{session_id}/start", headers=headers)
        kinds: set[str] = set()
        sample = None
        for _ in range(400):
            message = socket.receive_json()
            kinds.add(message["type"])
            if message["type"] == "sample":
                sample = message["sample"]
            if {"sample", "session", "status"} <= kinds:
                break
        assert {"sample", "session", "status"} <= kinds
        assert sample is not None
        assert {"robot_pose", "phase", "people"} <= set(sample)


def test_the_websocket_needs_a_login(fast_client: Any) -> None:
    import pytest
    from starlette.websockets import WebSocketDisconnect

    with pytest.raises(WebSocketDisconnect), fast_client.websocket_connect("/api/live/ws") as ws:
        ws.receive_json()


def test_the_last_crossing_replays_from_stored_telemetry(fast_client: Any) -> None:
    headers = login(fast_client, "alice")
    session_id = enrol(fast_client, headers, "P01")["sessions"][0]["id"]
    run_tasks(fast_client, headers, session_id)
    last = fast_client.get("/api/live/last-task").json()
    assert last["task_number"] == 3 and last["aisle"] == "left"
    telemetry = fast_client.get(f"/api/tasks/{last['task_id']}/telemetry").json()
    samples = telemetry["samples"]
    assert len(samples) > 50
    times = [s["t_task_s"] for s in samples]
    assert times == sorted(times) and times[0] == 0.0
    # 10 Hz: successive samples 0.1 s apart
    assert abs((times[-1] - times[0]) / (len(times) - 1) - 0.1) < 0.01
    assert any(s["people"] for s in samples), "the tracked person is in the replay"
    detail = fast_client.get(f"/api/tasks/{last['task_id']}").json()
    assert detail["metrics"]["reached_goal"] is True
    assert detail["check"]["shown"] is True
    page = fast_client.get("/live")
    assert f'data-task-id="{last["task_id"]}"' in page.text


def test_a_page_opened_after_a_task_does_not_show_its_last_sample_as_now(sqlite_url: str) -> None:
    """The previous session's last crossing stayed on the next session's live view: an old
    sample with no task running is not sent to a page that opens; a fresh one is."""
    import time

    from study_app.db import make_engine
    from study_app.services.robot_link import FRESH_SAMPLE_S, RobotLink
    from tests.dashboard.conftest import fast_robot

    engine = make_engine(sqlite_url)
    link = RobotLink(client=fast_robot(), engine=engine)
    link.last_sample = {"t_s": 12.3, "robot_pose": {"x_m": 1.0, "y_m": 2.0, "theta_rad": 0.0}}
    link._last_sample_at = time.monotonic() - FRESH_SAMPLE_S - 5
    stale = link.subscribe()
    assert [stale.get_nowait()["type"] for _ in range(stale.qsize())] == ["status"]
    link._last_sample_at = time.monotonic()
    fresh = link.subscribe()
    assert [fresh.get_nowait()["type"] for _ in range(fresh.qsize())] == ["status", "sample"]
    engine.dispose()

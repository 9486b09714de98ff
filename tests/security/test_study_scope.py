"""Ids in a path belong to the study the app serves: after a second study is loaded, the
first one's participants, sessions and tasks are 404s (api/scope.py), on both databases."""

from __future__ import annotations

from typing import Any

from sqlmodel import Session

from study_app.db import make_engine
from study_app.protocol import parse_protocol
from study_app.services.studies import ensure_study
from study_app.settings import DEFAULT_PROTOCOL_PATH
from tests.dashboard.conftest import enrol, run_tasks


def test_the_first_studys_rows_are_not_served_after_a_second_is_loaded(secured: Any) -> None:
    client, headers, url = secured
    old = enrol(client, headers, "P01")
    session_id, participant_id = old["sessions"][0]["id"], old["id"]
    run_tasks(client, headers, session_id)
    task_id = client.get(f"/api/sessions/{session_id}").json()["tasks"][0]["id"]
    paths = [
        f"/api/participants/{participant_id}",
        f"/api/sessions/{session_id}",
        f"/api/tasks/{task_id}",
        f"/api/tasks/{task_id}/telemetry",
        f"/sessions/{session_id}",
        f"/participants/{participant_id}",
    ]
    assert all(client.get(p).status_code == 200 for p in paths)  # served while it is current

    text = DEFAULT_PROTOCOL_PATH.read_text(encoding="utf-8")
    second = parse_protocol(
        text.replace('name = "senft2020"', 'name = "second-study"', 1), source="test"
    )
    engine = make_engine(url)
    with Session(engine) as db:
        ensure_study(db=db, loaded=second)
        db.commit()
    engine.dispose()

    for path in paths:
        response = client.get(path)
        assert response.status_code == 404, (path, response.text[:200])
    step = client.post(f"/api/sessions/{session_id}/abort", json={}, headers=headers)
    assert step.status_code == 404 and "no study session" in step.json()["detail"]
    note = client.put(
        f"/api/sessions/{session_id}/interview-note", json={"text": "x"}, headers=headers
    )
    assert note.status_code == 404
    # the served study works as ever, and its ids are its own
    new = enrol(client, headers, "P01")
    assert client.get(f"/api/participants/{new['id']}").status_code == 200

"""The audit log: filtered by participant, actor and action, paged instead of capped, exported
as CSV, in words (``P01 session 1``, not ``study_session 1``)."""

from __future__ import annotations

import csv
import io
from typing import Any

from sqlmodel import Session, select

from study_app.models import Study
from study_app.services import audit
from tests.dashboard.conftest import enrol, login, wait


def test_filter_page_and_export(fast_client: Any, app_db: Session) -> None:
    headers = login(fast_client, "alice")
    first = enrol(fast_client, headers, "P01")
    enrol(fast_client, headers, "P02")
    fast_client.post(f"/api/sessions/{first['sessions'][0]['id']}/start", headers=headers)
    study = app_db.exec(select(Study)).one()
    for n in range(230):  # more than two pages and more than the old cap of the page
        audit.record(
            db=app_db,
            actor="bob",
            action="note.test",
            target_type="robot",
            target_id=None,
            study_id=study.id,
            details={"n": n},
        )
    audit.record(
        db=app_db,
        actor="=cmd",
        action="note.test",
        target_type="robot",
        target_id=None,
        study_id=study.id,
        details={"reason": "=HYPERLINK(1)"},
    )
    app_db.commit()

    mine = fast_client.get("/api/audit", params={"participant": "P01"})
    assert {e["action"] for e in mine.json()} >= {
        "participant.enrol",
        "session.start",
        "robot.go_to",
    }
    assert all("P01" in e["target"] for e in mine.json()), [e["target"] for e in mine.json()]
    assert "P02" not in mine.text
    by_action = fast_client.get("/api/audit", params={"action": "session."}).json()
    assert {e["action"] for e in by_action} == {"session.start"}
    assert by_action[0]["target"] == "P01 session 1"
    by_actor = fast_client.get("/api/audit", params={"actor": "bob", "limit": 50, "offset": 200})
    assert by_actor.headers["X-Total-Count"] == "230"
    assert [e["details"]["n"] for e in by_actor.json()] == list(range(29, -1, -1))

    page = fast_client.get("/audit", params={"actor": "bob", "page": 3}).text
    assert "Events 201-230 of 230" in page and 'id="audit-newer"' in page
    assert 'id="audit-older"' not in page
    enrol_row = fast_client.get("/audit", params={"participant": "P01"}).text
    order = f"order {first['order_index'] + 1};"  # permuted blocks: P01's, not always 1
    assert order in enrol_row and "order_slot" not in enrol_row

    exported = fast_client.get("/api/audit.csv")
    assert exported.headers["content-type"].startswith("text/csv")
    rows = list(csv.DictReader(io.StringIO(exported.text)))
    assert len(rows) == int(fast_client.get("/api/audit").headers["X-Total-Count"])
    assert [r["action"] for r in rows[:2]] == ["study.create", "participant.enrol"], "oldest first"
    hostile = [r for r in rows if r["actor"].endswith("=cmd")]
    assert hostile and hostile[0]["actor"] == "'=cmd"
    only_p02 = list(
        csv.DictReader(
            io.StringIO(fast_client.get("/api/audit.csv", params={"participant": "P02"}).text)
        )
    )
    assert [r["target"] for r in only_p02] == ["P02"]


def test_a_new_participant_never_gets_a_deleted_ones_ids_or_events(fast_client: Any) -> None:
    """SQLite gave a deleted participant's id (and its sessions' ids) to the next one, so the
    filter listed the deleted participant's events under the new code. Ids are never given
    again now (AUTOINCREMENT on SQLite), and the filter still starts at the enrolment."""
    headers = login(fast_client, "alice")
    gone = enrol(fast_client, headers, "P01")
    fast_client.post(f"/api/sessions/{gone['sessions'][0]['id']}/start", headers=headers)
    deleted = fast_client.post(
        f"/api/participants/{gone['id']}/delete", json={"confirm_code": "P01"}, headers=headers
    )
    assert deleted.status_code == 200, deleted.text
    new = enrol(fast_client, headers, "P02")
    events = fast_client.get("/api/audit", params={"participant": "P02"}).json()
    assert [e["action"] for e in events] == ["participant.enrol"]
    assert all("P01" not in e["target"] for e in events)
    assert new["id"] != gone["id"]
    assert not {s["id"] for s in new["sessions"]} & {s["id"] for s in gone["sessions"]}
    assert fast_client.get(f"/api/participants/{gone['id']}").status_code == 404


def test_a_task_start_says_what_walker_was_sent_not_that_nobody_crossed(
    fast_client: Any, app_db: Session
) -> None:
    headers = login(fast_client, "alice")
    session_id = enrol(fast_client, headers, "P01")["sessions"][0]["id"]
    fast_client.post(f"/api/sessions/{session_id}/start", headers=headers)
    wait(fast_client, session_id, "start_task")
    fast_client.post(f"/api/sessions/{session_id}/tasks/1/start", headers=headers)
    events = fast_client.get("/api/audit", params={"action": "task.start"}).json()
    summaries = [e["summary"] for e in (events["events"] if isinstance(events, dict) else events)]
    assert summaries and all("no simulated pedestrian" not in s for s in summaries)
    assert any("simulator's default walker" in s for s in summaries)

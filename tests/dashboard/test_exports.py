"""The exports carry what a lab reports: demographics and consent, session dates and times,
who ran each session, the questionnaire language, the condition beside every note, the flags."""

from __future__ import annotations

import csv
import io
import zipfile
from typing import Any

from study_app.settings import Settings
from tests.dashboard.conftest import answer_questionnaire, enrol, login, run_tasks, switches


def _table(archive: zipfile.ZipFile, name: str) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO(archive.read(name).decode())))


def test_the_exports_hold_demographics_times_experimenter_and_conditions(
    fast_client: Any, app_settings: Settings
) -> None:
    headers = login(fast_client, "alice")
    participant = enrol(fast_client, headers, "P01")
    session_id = participant["sessions"][0]["id"]
    state = run_tasks(fast_client, headers, session_id)
    answer_questionnaire(app_settings.database_url, fast_client, state["questionnaire"]["url"])
    fast_client.post(f"/api/sessions/{session_id}/finish", json={"note": "polite"}, headers=headers)
    enrol(fast_client, headers, "P02")

    exported = fast_client.get("/api/exports.zip")
    assert exported.status_code == 200, exported.text
    archive = zipfile.ZipFile(io.BytesIO(exported.content))

    roster = {r["participant"]: r for r in _table(archive, "participants.csv")}
    assert set(roster) == {"P01", "P02"}
    assert roster["P01"]["age"] == "25" and roster["P01"]["consent_version"] == "2026-12 v1"
    assert roster["P01"]["consented_at"]
    assert roster["P01"]["order"] == str(participant["order_index"] + 1)

    sessions = _table(archive, "sessions.csv")
    first = next(s for s in sessions if s["participant"] == "P01" and s["session_position"] == "1")
    on = switches(participant["sessions"][0]["condition"])
    words = ", ".join(f"{f} {'on' if on[f] else 'off'}" for f in ("rotation", "slide"))
    assert first["condition"] == words
    assert first["status"] == "completed" and first["experimenter"] == "alice"
    assert first["started_at"] < first["ended_at"]
    assert first["questionnaire_language"] in ("ja", "en") and first["questionnaire_submitted_at"]

    [note] = _table(archive, "notes.csv")
    assert note["condition"] == words and note["author"] == "alice"
    items = _table(archive, "items.csv")
    assert len(items) == 11 and {i["language"] for i in items} == {first["questionnaire_language"]}
    assert "flags.csv" in archive.namelist() or not state["flags"]

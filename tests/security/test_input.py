"""Participant codes, spreadsheet-safe exports and the server's order of answers."""

from __future__ import annotations

import csv
import re
import threading
import zipfile
from io import BytesIO
from typing import Any

import pandas as pd
import pytest
from sqlmodel import Session, select

from analysis.spreadsheet_safe import safe_cell, safe_table
from study_app.db import make_engine
from study_app.models import ItemAnswer
from study_app.services import codes
from tests.dashboard.conftest import enrol, run_tasks

# ----------------------------------------------------------------------------- codes


@pytest.mark.parametrize(
    ("raw", "message"),
    [
        ("P0\u200b1", "invisible formatting character"),
        ("P\u202e10", "U+202E"),
        ("P\u200d01", "U+200D"),
        ("P0\x071", "control character (U+0007)"),
        ("P0\u00a01", None),  # NFKC makes the no-break space a space: allowed, but see below
        ("P\u3000 01", "two spaces"),
        ("Р01", None),  # Cyrillic Р alone is one script (its look-alike check is below)
        ("PР01", "Cyrillic and Latin"),
        ("", "needs a code"),
        ("   ", "needs a code"),
        ("P" * 41, "at most 40"),
    ],
)
def test_codes_are_normalised_or_refused(raw: str, message: str | None) -> None:
    if message is None:
        assert codes.normalise_code(raw)
    else:
        with pytest.raises(codes.CodeError, match=re.escape(message)):
            codes.normalise_code(raw)


def test_fullwidth_and_compatibility_forms_are_folded() -> None:
    assert codes.normalise_code("\uff30\uff10\uff11") == "P01"
    assert codes.normalise_code("  P01\u3000") == "P01"
    assert codes.normalise_code("\u2162") == "III"  # Roman numeral three


@pytest.mark.parametrize(
    "twin", ["P01", "p01", "PO1", "P0l", "P0I", "Р01", "\uff30\uff10\uff11", "P 01", "P0\u00a01"]
)
def test_look_alikes_of_a_used_code_are_found(twin: str) -> None:
    normal = codes.normalise_code(twin)
    assert codes.lookalike_of(normal, ["P02", "P01"]) == "P01"


def test_different_codes_are_not_look_alikes() -> None:
    assert codes.lookalike_of("P10", ["P01"]) is None
    assert codes.lookalike_of("P03", ["P01", "P02"]) is None


def test_enrolment_refuses_invisible_characters_and_look_alikes(secured: Any) -> None:
    client, headers, _ = secured
    assert enrol(client, headers, "P01")["code"] == "P01"
    refusals = {
        "P0\u200b1": (422, "U+200B"),
        "\uff30\uff10\uff11": (409, "already used"),
        "P\u202e01": (422, "U+202E"),
        "PO1": (409, "looks like 'P01'"),
        "Р01": (409, "looks like 'P01'"),
        "p01": (409, "looks like 'P01'"),
    }
    for code, (status, words) in refusals.items():
        response = client.post("/api/participants", json={"code": code}, headers=headers)
        assert response.status_code == status, (code, response.text)
        assert words in response.json()["detail"], (code, response.text)
    assert [p["code"] for p in client.get("/api/participants").json()] == ["P01"]
    assert enrol(client, headers, " P02 ")["code"] == "P02"


# ----------------------------------------------------------------------------- CSV


@pytest.mark.parametrize(
    "text", ['=HYPERLINK("http://x")', "+1+1", "-2+3", "@SUM(A1)", "\tx", "\rx"]
)
def test_formula_prefixes_are_escaped(text: str) -> None:
    assert safe_cell(text) == "'" + text
    assert safe_cell("plain =text") == "plain =text"
    assert safe_cell(-0.5) == -0.5


def test_safe_table_leaves_numbers_alone() -> None:
    table = pd.DataFrame({"note": ["=cmd|' /C calc'!A0", "fine"], "score": [-1.5, 2.0]})
    safe = safe_table(table)
    assert safe["note"].tolist() == ["'=cmd|' /C calc'!A0", "fine"]
    assert safe["score"].tolist() == [-1.5, 2.0]


def test_notes_csv_of_the_export_holds_no_live_formula(sqlite_secured: Any) -> None:
    client, headers, _ = sqlite_secured
    participant = enrol(client, headers, "P01")
    session_id = participant["sessions"][0]["id"]
    note = '=HYPERLINK("http://evil.example","click")'
    saved = client.put(
        f"/api/sessions/{session_id}/interview-note", json={"text": note}, headers=headers
    )
    assert saved.status_code == 200, saved.text
    exported = client.get("/api/exports.zip")
    assert exported.status_code == 200
    with zipfile.ZipFile(BytesIO(exported.content)) as archive:
        name = next(n for n in archive.namelist() if n.endswith("notes.csv"))
        rows = list(csv.DictReader(archive.read(name).decode().splitlines()))
    assert rows[0]["text"] == "'" + note


# ----------------------------------------------------------------------------- answer order


def _link(client: Any, headers: dict[str, str]) -> str:
    participant = enrol(client, headers, "P01")
    session_id = participant["sessions"][0]["id"]
    run_tasks(client, headers, session_id)  # the link is made after the tasks
    link = client.post(f"/api/sessions/{session_id}/questionnaire", headers=headers).json()
    return str(link["token"])


def _answer(client: Any, token: str, value: int, **extra: Any) -> dict[str, Any]:
    response = client.post(
        f"/api/q/{token}/answers", json={"item_id": "warmth_happy", "value": value, **extra}
    )
    assert response.status_code == 200, response.text
    result: dict[str, Any] = response.json()
    return result


def test_a_later_answer_wins_even_with_a_restarted_clock(secured: Any) -> None:
    """The issue's case: a second tablet (elapsed_ms from 0 again) changes 6 to 2."""
    client, headers, _ = secured
    token = _link(client, headers)
    first = _answer(client, token, 6, elapsed_ms=90_000, client_id="tablet-a", client_seq=3)
    second = _answer(client, token, 2, elapsed_ms=1_000, client_id="tablet-b", client_seq=1)
    assert first["kept"] and second["kept"]
    assert second["value"] == 2 and second["seq"] > first["seq"]
    assert client.get(f"/api/q/{token}").json()["answers"] == {"warmth_happy": 2}


def test_a_late_retry_of_the_same_page_is_not_kept_and_the_page_is_told(secured: Any) -> None:
    client, headers, _ = secured
    token = _link(client, headers)
    _answer(client, token, 5, client_id="tablet-a", client_seq=7)
    late = _answer(client, token, 3, client_id="tablet-a", client_seq=6)
    assert late["kept"] is False
    assert late["value"] == 5  # the page shows the kept value
    again = _answer(client, token, 5, client_id="tablet-a", client_seq=7)  # a plain retry
    assert again["kept"] is True
    assert client.get(f"/api/q/{token}").json()["answers"] == {"warmth_happy": 5}


def test_parallel_answers_get_distinct_sequence_numbers(secured: Any) -> None:
    client, headers, database_url = secured
    token = _link(client, headers)
    items = client.get(f"/q/{token}").text
    item_ids = sorted(set(re.findall(r'name="([a-z_]+)" value="1"', items)))
    assert len(item_ids) == 11
    results: list[int] = []
    errors: list[str] = []

    def answer(item_id: str) -> None:
        response = client.post(f"/api/q/{token}/answers", json={"item_id": item_id, "value": 4})
        if response.status_code != 200:
            errors.append(response.text)
        else:
            results.append(response.json()["seq"])

    threads = [threading.Thread(target=answer, args=(i,)) for i in item_ids]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert errors == []
    assert sorted(results) == list(range(1, 12))
    engine = make_engine(database_url)
    with Session(engine) as db:
        stored = list(db.exec(select(ItemAnswer)))
    engine.dispose()
    assert sorted(a.seq for a in stored) == list(range(1, 12))

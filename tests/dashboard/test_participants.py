"""Enrolment over the JSON API: the order comes back; bad enrolments are refused clearly."""

from __future__ import annotations

from typing import Any

from tests.dashboard.conftest import enrol, login


def test_enrol_returns_the_order_and_refuses_a_used_code(fast_client: Any) -> None:
    headers = login(fast_client, "alice")
    first = enrol(fast_client, headers, "P01")
    assert sorted(first["condition_order"]) == sorted(
        [
            "rotation=on,slide=on",
            "rotation=on,slide=off",
            "rotation=off,slide=on",
            "rotation=off,slide=off",
        ]
    )
    again = fast_client.post("/api/participants", json={"code": "P01"}, headers=headers)
    assert again.status_code == 409
    assert "already used" in again.json()["detail"]
    blank = fast_client.post("/api/participants", json={"code": "   "}, headers=headers)
    assert blank.status_code == 422
    assert "needs a code" in blank.json()["detail"]
    listed = fast_client.get("/api/participants").json()
    assert [p["code"] for p in listed] == ["P01"]


def test_a_deleted_participants_code_is_not_suggested_again(fast_client) -> None:  # type: ignore[no-untyped-def]
    headers = login(fast_client, "alice")
    enrol(fast_client, headers, "P01")
    gone = enrol(fast_client, headers, "P02")
    deleted = fast_client.post(
        f"/api/participants/{gone['id']}/delete", json={"confirm_code": "P02"}, headers=headers
    )
    assert deleted.status_code in (200, 204), deleted.text
    page = fast_client.get("/participants").text
    assert 'value="P03"' in page and 'value="P02"' not in page

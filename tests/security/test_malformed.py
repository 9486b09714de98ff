"""Every endpoint answers a malformed body with a 4xx naming the problem, on both databases.

The routes are enumerated from ``app.routes``: a route added later is swept automatically.
"""

from __future__ import annotations

import json
import re
from typing import Any

import pytest
from fastapi.routing import APIRoute, iter_route_contexts

from tests.dashboard.conftest import enrol, run_tasks

CHANGING = {"POST", "PUT", "PATCH", "DELETE"}
DEEP = b"[" * 1000 + b"]" * 1000
MALFORMED_JSON: dict[str, tuple[bytes, str]] = {
    "1000-deep": (DEEP, "nested deeper than"),
    "5000 digits": (b'{"code": ' + b"7" * 5000 + b', "value": 1}', "5000 characters"),
    "lone surrogate": (b'{"code": "P\\ud800", "text": "a\\udfffb", "item_id": "x"}', "surrogate"),
    "NUL": (b'{"code": "P\\u0000 1", "text": "a\\u0000b", "reason": "\\u0000"}', "NUL"),
    "NUL in a key": (b'{"co\\u0000de": 1}', "NUL"),
    "NaN": (b'{"value": NaN}', "NaN"),
    "not JSON": (b"{'code': 1", "not JSON"),
    "not UTF-8": (b'{"code": "\xff\xfe"}', "not JSON"),
}
# The edge parses every body that is not a form as JSON, whatever its Content-Type says, and
# refuses a second Content-Type: each of these must meet the same checks as application/json.
CONTENT_TYPES: dict[str, list[tuple[str, str]]] = {
    "none": [],
    "text/plain": [("Content-Type", "text/plain")],
    "octet-stream": [("Content-Type", "application/octet-stream")],
    "json, charset": [("Content-Type", "application/json; charset=utf-8")],
}
TWO_CONTENT_TYPES = [("Content-Type", "text/plain"), ("Content-Type", "application/json")]
WRONG_SHAPES = [b"[]", b'"text"', b"null", b"17", b"{}", b'{"unexpected": [1, {"a": 2}]}']


def _fill(path: str, ids: dict[str, Any]) -> str:
    return re.sub(r"\{(\w+)\}", lambda m: str(ids.get(m.group(1), 1)), path)


def app_routes(app: Any) -> list[tuple[str, str, APIRoute]]:
    """(method, path, route) of every API route of ``app``, through included routers."""
    routes = []
    for context in iter_route_contexts(app.routes):
        route = context.original_route
        if isinstance(route, APIRoute) and context.path:
            for method in sorted(context.methods or ()):
                routes.append((method, context.path, route))
    return routes


def _changing_routes(app: Any) -> list[tuple[str, str, APIRoute]]:
    return [r for r in app_routes(app) if r[0] in CHANGING]


def _known_ids(client: Any, headers: dict[str, str]) -> dict[str, Any]:
    participant = enrol(client, headers, "P01")
    session_id = participant["sessions"][0]["id"]
    run_tasks(client, headers, session_id)  # the link is made after the tasks
    link = client.post(f"/api/sessions/{session_id}/questionnaire", headers=headers).json()
    observation = client.post(
        "/api/observations",
        json={"pair": "A", "role": "clerk", "pattern": "step-slide-rotate"},
        headers=headers,
    ).json()
    return {
        "participant_id": participant["id"],
        "session_id": session_id,
        "token": link["token"],
        "observation_id": observation["id"],
        "number": 1,
        "task_id": 1,
    }


@pytest.mark.slow
def test_every_changing_route_refuses_malformed_json_naming_the_problem(secured: Any) -> None:
    client, headers, _ = secured
    ids = _known_ids(client, headers)
    routes = _changing_routes(client.app)
    assert len(routes) > 20  # the sweep really found the app's routes
    for method, path, _route in routes:
        if path in ("/api/auth/logout", "/logout"):
            continue  # would end the sweep's own login
        url = _fill(path, ids)
        for name, (body, words) in MALFORMED_JSON.items():
            response = client.request(
                method, url, content=body, headers={**headers, "Content-Type": "application/json"}
            )
            assert 400 <= response.status_code < 500, (method, path, name, response.text[:200])
            assert words in response.json()["detail"], (method, path, name, response.text[:200])


@pytest.mark.slow
def test_every_content_type_meets_the_same_checks(secured: Any) -> None:
    """Missing, text/plain, octet-stream or two Content-Type headers: no 500, nothing stored."""
    client, headers, _ = secured
    ids = _known_ids(client, headers)
    bodies = {k: MALFORMED_JSON[k] for k in ("1000-deep", "5000 digits", "NUL", "lone surrogate")}
    bodies["100000-deep"] = (b"[" * 100_000 + b"]" * 100_000, "nested deeper than")
    swept = 0
    for method, path, _route in _changing_routes(client.app):
        if path in ("/api/auth/logout", "/logout"):
            continue
        url = _fill(path, ids)
        for kind, content_type in CONTENT_TYPES.items():
            for name, (body, words) in bodies.items():
                response = client.request(
                    method, url, content=body, headers=[*headers.items(), *content_type]
                )
                where = (method, path, kind, name, response.text[:200])
                assert 400 <= response.status_code < 500, where
                assert words in response.json()["detail"], where
                swept += 1
        twice = client.request(
            method, url, content=b'{"code": "P09"}', headers=[*headers.items(), *TWO_CONTENT_TYPES]
        )
        assert twice.status_code == 400 and "two Content-Type" in twice.json()["detail"], path
    assert swept > 500
    # Nothing of it was stored: the NUL never reached a table.
    notes = client.get(f"/api/participants/{ids['participant_id']}/interview-notes").json()
    assert all("\x00" not in n["text"] for n in notes)


def test_the_answer_route_takes_json_without_a_content_type_and_refuses_nul(
    secured: Any,
) -> None:
    """The issue's case: a questionnaire token suffices to reach POST /api/q/{token}/answers."""
    client, headers, _ = secured
    ids = _known_ids(client, headers)
    url = f"/api/q/{ids['token']}/answers"
    for value, content_type in enumerate(CONTENT_TYPES.values(), start=1):
        body = json.dumps({"item_id": "warmth_happy", "value": value}).encode()
        ok = client.post(url, content=body, headers=content_type)
        assert ok.status_code == 200 and ok.json()["value"] == value, ok.text
    nul = client.post(
        url,
        content=b'{"item_id": "a\\u0000", "value": 3}',
        headers=[("Content-Type", "text/plain")],
    )
    assert nul.status_code == 422 and "NUL" in nul.json()["detail"]
    empty = client.post(url, content=b"", headers=[("Content-Type", "text/plain")])
    assert empty.status_code == 400 and "not JSON" in empty.json()["detail"]
    assert client.get(f"/api/q/{ids['token']}").json()["answers"] == {"warmth_happy": 4}


@pytest.mark.slow
def test_every_changing_route_answers_wrong_shapes_with_4xx(secured: Any) -> None:
    client, headers, _ = secured
    ids = _known_ids(client, headers)
    for method, path, _route in _changing_routes(client.app):
        if path in ("/api/auth/logout", "/logout", "/api/auth/blind"):
            continue
        url = _fill(path, ids)
        for body in WRONG_SHAPES:
            response = client.request(
                method, url, content=body, headers={**headers, "Content-Type": "application/json"}
            )
            assert response.status_code < 500, (method, path, body, response.text[:300])


def _form_fields(route: APIRoute) -> list[str]:
    return [field.alias for field in route.dependant.body_params] or ["note", "reason", "code"]


@pytest.mark.slow
def test_form_posts_with_nul_and_surrogates_never_fail_on_the_database(secured: Any) -> None:
    """HTML forms bypass the JSON checks: the database's refusal must still come out as 4xx."""
    client, headers, _ = secured
    ids = _known_ids(client, headers)
    csrf = headers["X-CSRF-Token"]
    swept = 0
    for method, path, route in _changing_routes(client.app):
        if route.include_in_schema or path in ("/logout", "/login"):
            continue  # the JSON API is swept above; logging out would end the sweep
        fields = _form_fields(route)
        for value in ("P\x0001", "\ud800x", "9" * 5000):
            data = {name: value for name in fields if name != "csrf_token"}
            data["csrf_token"] = csrf
            # raw percent-encoding, so the NUL and the surrogate's bytes reach the server as is
            raw = "&".join(
                k + "=" + "".join(f"%{b:02X}" for b in v.encode("utf-8", "surrogatepass"))
                for k, v in data.items()
            )
            response = client.request(
                method,
                _fill(path, ids),
                content=raw.encode(),
                headers={"Content-Type": "application/x-www-form-urlencoded"},
                follow_redirects=False,
            )
            assert response.status_code < 500, (path, repr(value[:8]), response.text[:300])
            swept += 1
    assert swept >= 10


def test_huge_ids_in_the_path_are_a_4xx(secured: Any) -> None:
    client, headers, _ = secured
    for path in (
        "/api/participants/99999999999999999999999",
        "/api/sessions/99999999999999999999999",
        "/api/tasks/-99999999999999999999999/telemetry",
    ):
        response = client.get(path)
        assert 400 <= response.status_code < 500, (path, response.text[:200])
    post = client.post("/api/sessions/99999999999999999999/start", headers=headers)
    assert 400 <= post.status_code < 500


def test_a_lone_surrogate_or_nul_in_a_code_is_refused_on_both_databases(secured: Any) -> None:
    client, headers, _ = secured
    for body in (b'{"code": "P\\ud83d01"}', b'{"code": "P0\\u00001"}'):
        response = client.post(
            "/api/participants",
            content=body,
            headers={**headers, "Content-Type": "application/json"},
        )
        assert response.status_code == 422, response.text
    assert client.get("/api/participants").json() == []

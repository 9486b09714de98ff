"""Roles from one table: a sweep over every route of ``app.routes`` and four callers.

Each route is called by nobody, an analyst, an experimenter and an admin, and the answer must
say what ``api/roles.py``'s ``ROUTE_ACCESS`` says: refused (401, 403, or the login page)
exactly when the table does not admit the caller. Path ids name nothing that exists and
bodies are empty, so an admitted call ends in 404/422 and changes nothing. The table must
list every route, and nothing else.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from typing import Any

import pytest
from fastapi.routing import APIWebSocketRoute, iter_route_contexts
from sqlmodel import Session, select

from study_app.api.roles import ROUTE_ACCESS, Access, admits
from study_app.db import make_engine
from study_app.models import Experimenter
from study_app.services import accounts
from study_app.statuses import Role
from tests.dashboard.conftest import PASSWORD, fast_robot, login
from tests.security.test_malformed import app_routes

VIEWERS = ("anonymous", "bob", "alice", "carol")  # analyst, experimenter, admin
ENDS_THE_LOGIN = ("/logout", "/api/auth/logout")


def _refused(response: Any) -> bool:
    """Refused for who the caller is (a CSRF refusal is about the request, not the caller)."""
    if response.status_code == 401:
        return True
    if response.status_code == 403:
        return "CSRF" not in response.text
    return response.status_code == 303 and response.headers["location"].startswith("/login")


def _fill(path: str) -> str:
    return re.sub(
        r"\{(\w+)\}", lambda m: "no-such-token" if m.group(1) == "token" else "999999", path
    )


def _user(url: str, name: str) -> Experimenter | None:
    if name == "anonymous":
        return None
    engine = make_engine(url)
    with Session(engine) as db:
        user = db.exec(select(Experimenter).where(Experimenter.username == name)).one()
        db.expunge(user)
    engine.dispose()
    return user


@pytest.fixture
def app_and_url(sqlite_url: str) -> Iterator[tuple[Any, str]]:
    from study_app.app import create_app
    from tests.security.conftest import prepared_settings

    settings = prepared_settings(sqlite_url)
    engine = make_engine(sqlite_url)
    with Session(engine) as db:
        carol = accounts.create_user(
            db=db, username="carol", password=PASSWORD, role=Role.EXPERIMENTER
        )
        carol.is_admin = True
        db.add(carol)
        db.commit()
    engine.dispose()
    yield create_app(settings, robot_client=fast_robot()), sqlite_url


def test_the_table_lists_every_route_and_nothing_else(app_and_url: tuple[Any, str]) -> None:
    app, _ = app_and_url
    routes = {f"{method} {path}" for method, path, _ in app_routes(app)}
    routes |= {
        f"WEBSOCKET {context.path}"
        for context in iter_route_contexts(app.routes)
        if isinstance(context.original_route, APIWebSocketRoute)
    }
    routes -= {"GET /openapi.json", "GET /docs", "GET /docs/oauth2-redirect", "GET /redoc"}
    assert sorted(routes - set(ROUTE_ACCESS)) == []  # a route the table forgot
    assert sorted(set(ROUTE_ACCESS) - routes) == []  # an entry for a route that is gone


@pytest.mark.slow
def test_every_route_admits_exactly_the_roles_of_the_table(app_and_url: tuple[Any, str]) -> None:
    from fastapi.testclient import TestClient

    app, url = app_and_url
    swept = {name: 0 for name in VIEWERS}
    mismatches = []
    for viewer in VIEWERS:
        user = _user(url, viewer)
        with TestClient(app) as client:
            headers = login(client, viewer) if user is not None else {}
            for method, path, _route in app_routes(app):
                access = ROUTE_ACCESS.get(f"{method} {path}")
                if access is None or (user is not None and path in ENDS_THE_LOGIN):
                    continue
                response = client.request(
                    method,
                    _fill(path),
                    content=b"{}" if method != "GET" else None,
                    headers={**headers, "Content-Type": "application/json"},
                    follow_redirects=False,
                )
                expected = admits(access, user)
                if _refused(response) == expected:
                    mismatches.append((viewer, method, path, response.status_code))
                swept[viewer] += 1
    assert mismatches == []
    assert min(swept.values()) > 60
    # the sweep can fail: each level refuses someone and admits someone
    for level in Access:
        callers = [admits(level, _user(url, v)) for v in VIEWERS]
        assert any(callers) and (level is Access.PUBLIC or not all(callers)), level


def test_an_analyst_never_sees_a_participants_token(secured: Any) -> None:
    """The issue's case: an analyst read the token from the link and posted answers with it."""
    from tests.dashboard.conftest import enrol, run_tasks

    client, headers, _ = secured
    participant = enrol(client, headers, "P01")
    session_id = participant["sessions"][0]["id"]
    run_tasks(client, headers, session_id)
    made = client.post(f"/api/sessions/{session_id}/questionnaire", headers=headers).json()
    token = made["token"]
    assert token and token in made["url"]
    login(client, "bob")  # the analyst
    for path in (
        f"/api/sessions/{session_id}/questionnaire",
        f"/api/sessions/{session_id}",
        f"/api/participants/{participant['id']}",
        f"/sessions/{session_id}",
        f"/sessions/{session_id}/panel",
        f"/participants/{participant['id']}",
        "/api/overview",
        "/",
    ):
        response = client.get(path)
        assert response.status_code == 200, (path, response.text[:200])
        assert token not in response.text, path
    link = client.get(f"/api/sessions/{session_id}/questionnaire").json()
    assert link["token"] is None and link["url"] is None and link["n_items"] > 0
    assert client.get(f"/api/sessions/{session_id}/questionnaire/qr.svg").status_code == 403

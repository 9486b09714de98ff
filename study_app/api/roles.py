"""Who may call which route: one table, checked before any route runs.

``ROUTE_ACCESS`` maps every route (``"METHOD /path/template"``) to the accounts that may call
it; `authorize` is a dependency of the whole API router, so a route's own code never runs for
a caller the table does not let in. The levels, each including the next:

* ``PUBLIC``: anyone, logged in or not (the participants' questionnaire - its token is the
  credential -, the login, the liveness probe);
* ``READ``: any logged-in account, analysts included;
* ``CHANGE``: accounts with the experimenter role (analysts read only);
* ``ADMIN``: accounts marked admin (they manage the accounts).

A route missing from the table is served as ``CHANGE`` and logged: it fails closed for
analysts and visitors (``tests/security/test_roles_sweep.py`` fails on any missing route).
Refusals: 401 for an API call without a login, a redirect to the login page for a page,
403 naming the account's role otherwise. CSRF tokens are checked by the routes' own
dependencies (``api/auth.py``), after this.
"""

from __future__ import annotations

import logging
from enum import IntEnum
from urllib.parse import quote

from fastapi import HTTPException
from sqlmodel import Session
from starlette.concurrency import run_in_threadpool
from starlette.requests import HTTPConnection

from study_app.models import Experimenter
from study_app.statuses import Role

logger = logging.getLogger(__name__)


class Access(IntEnum):
    """Who may call a route; a higher level admits fewer accounts."""

    PUBLIC = 0
    READ = 1
    CHANGE = 2
    ADMIN = 3


PUBLIC, READ, CHANGE, ADMIN = Access.PUBLIC, Access.READ, Access.CHANGE, Access.ADMIN

ROUTE_ACCESS: dict[str, Access] = {
    # the participants' tablets: the link's token is the credential
    "GET /q/{token}": PUBLIC,
    "GET /api/q/{token}": PUBLIC,
    "POST /api/q/{token}/answers": PUBLIC,
    "POST /api/q/{token}/submit": PUBLIC,
    "POST /api/q/{token}/open": PUBLIC,
    "GET /healthz": PUBLIC,
    "GET /favicon.ico": PUBLIC,
    # logging in and out
    "GET /login": PUBLIC,
    "POST /login": PUBLIC,
    "POST /logout": PUBLIC,
    "POST /api/auth/login": PUBLIC,
    "POST /api/auth/logout": READ,
    "GET /api/auth/me": READ,
    "POST /api/auth/blind": READ,
    "POST /blind": READ,
    # questionnaire links and interview notes: the link carries the token, so only those who
    # hand the tablet over see it (an analyst reads progress and scores without it)
    "POST /api/sessions/{session_id}/questionnaire": CHANGE,
    "GET /api/sessions/{session_id}/questionnaire": READ,
    "GET /api/sessions/{session_id}/questionnaire/qr.svg": CHANGE,
    "PUT /api/sessions/{session_id}/interview-note": CHANGE,
    "PUT /api/participants/{participant_id}/final-interview": CHANGE,
    "GET /api/participants/{participant_id}/interview-notes": READ,
    # participants, flags, the audit log
    "GET /api/overview": READ,
    "GET /api/participants": READ,
    "POST /api/participants": CHANGE,
    "GET /api/participants/{participant_id}": READ,
    "POST /api/participants/{participant_id}/exclude": CHANGE,
    "POST /api/participants/{participant_id}/complete": CHANGE,
    "POST /api/participants/{participant_id}/withdraw": CHANGE,
    "POST /api/participants/{participant_id}/delete": CHANGE,
    "GET /api/audit": READ,
    "GET /api/audit.csv": READ,
    "GET /api/flags": READ,
    "POST /api/flags/resolve": CHANGE,
    "POST /api/flags/reopen": CHANGE,
    # sessions and tasks
    "GET /api/sessions/{session_id}": READ,
    "GET /api/sessions/{session_id}/wait": READ,
    "POST /api/sessions/{session_id}/start": CHANGE,
    "POST /api/sessions/{session_id}/tasks/{number}/send-robot": CHANGE,
    "POST /api/sessions/{session_id}/tasks/{number}/start": CHANGE,
    "POST /api/sessions/{session_id}/tasks/{number}/retry": CHANGE,
    "POST /api/sessions/{session_id}/stop": CHANGE,
    "POST /api/sessions/{session_id}/note": CHANGE,
    "POST /api/sessions/{session_id}/finish": CHANGE,
    "POST /api/sessions/{session_id}/abort": CHANGE,
    "POST /api/sessions/{session_id}/rerun": CHANGE,
    "GET /api/sessions/{session_id}/answers": READ,
    "GET /api/tasks/{task_id}": READ,
    "GET /api/tasks/{task_id}/telemetry": READ,
    "GET /api/tasks/{task_id}/telemetry.mcap": READ,
    # the live view (the WebSocket checks its login itself: dependencies do not run there)
    "GET /api/live/world": READ,
    "GET /api/live/status": READ,
    "GET /api/live/last-task": READ,
    "WEBSOCKET /api/live/ws": READ,
    # observations and exports
    "GET /api/observations": READ,
    "POST /api/observations": CHANGE,
    "DELETE /api/observations/{observation_id}": CHANGE,
    "GET /api/observations/table1": READ,
    "GET /api/exports.zip": READ,
    # the dashboard's pages and forms
    "GET /": READ,
    "GET /audit": READ,
    "GET /participants": READ,
    "POST /participants/enrol": CHANGE,
    "GET /participants/{participant_id}": READ,
    "POST /participants/{participant_id}/exclude": CHANGE,
    "POST /participants/{participant_id}/withdraw": CHANGE,
    "POST /participants/{participant_id}/delete": CHANGE,
    "POST /participants/{participant_id}/complete": CHANGE,
    "GET /sessions/{session_id}/answers": READ,
    "GET /sessions/{session_id}": READ,
    "GET /sessions/{session_id}/panel": READ,
    "POST /sessions/{session_id}/action/{name}": CHANGE,
    "GET /accounts": ADMIN,
    "POST /accounts/{action}": ADMIN,
    "POST /flags/resolve": CHANGE,
    "POST /flags/reopen": CHANGE,
    "GET /live": READ,
    "GET /observations": READ,
    "POST /observations": CHANGE,
    "POST /observations/{observation_id}/delete": CHANGE,
    "GET /results": READ,
    "GET /results/report": READ,
}

_warned: set[str] = set()


def access_of(method: str, path: str) -> Access:
    """The table's level for a route (``CHANGE``, logged once, for a route not in it)."""
    key = f"{method.upper()} {path}"
    found = ROUTE_ACCESS.get(key)
    if found is None:
        if key not in _warned:
            _warned.add(key)
            logger.warning("%s is not in api/roles.py's ROUTE_ACCESS: experimenters only", key)
        return CHANGE
    return found


def admits(access: Access, user: Experimenter | None) -> bool:
    """Whether ``user`` (None: not logged in) may call a route of level ``access``."""
    if access is PUBLIC:
        return True
    if user is None:
        return False
    if access is READ:
        return True
    if access is CHANGE:
        return user.role == Role.EXPERIMENTER
    return bool(user.is_admin)


def _route_path(request: HTTPConnection) -> str:
    route = request.scope.get("route")
    return str(getattr(route, "path", request.url.path))


async def authorize(request: HTTPConnection) -> None:
    """The API router's dependency: refuse a caller the table does not admit to this route.

    Async, so that a public route (the tablets' answers) costs no hop to a worker thread and
    back - a sync dependency runs in one on every request, and the two of the API router were
    about a tenth of the server's CPU under the load benchmark; the login look-up runs in one.
    """
    if request.scope["type"] != "http":
        return  # the live WebSocket checks its login (and Origin) itself, as the table says
    access = access_of(request.scope["method"], _route_path(request))
    if access is PUBLIC:
        return  # no database read: the tablets' answers stay one short transaction
    await run_in_threadpool(_authorize_login, request, access)


def _authorize_login(request: HTTPConnection, access: Access) -> None:
    from study_app.api.auth import SESSION_KEY, user_of_connection

    with Session(request.app.state.engine) as db:
        user = user_of_connection(request, db)
        allowed = admits(access, user)
        name, role = (user.username, user.role) if user is not None else ("", None)
    if allowed:
        return
    if user is None:
        if SESSION_KEY in request.session:
            request.session.clear()  # revoked or expired: the cookie is worth nothing now
        if request.url.path.startswith("/api/"):
            raise HTTPException(status_code=401, detail="log in first (POST /api/auth/login)")
        target = request.url.path + (f"?{request.url.query}" if request.url.query else "")
        raise HTTPException(
            status_code=303, headers={"Location": f"/login?next={quote(target, safe='')}"}
        )
    if access is ADMIN:
        raise HTTPException(
            status_code=403,
            detail="Only an admin manages the accounts; ask the study's admin "
            "(`study-app user add NAME --admin` makes one).",
        )
    raise HTTPException(status_code=403, detail=f"'{name}' is an {role}: reading only")


def may_see_tokens(connection: HTTPConnection) -> bool:
    """Whether the logged-in caller may see participants' questionnaire tokens (the links and
    QR codes carry them): experimenters, who hand the tablet over; never analysts."""
    user = getattr(connection.state, "user", None)
    return user is not None and admits(CHANGE, user)

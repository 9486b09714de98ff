"""Login, logout, roles, CSRF tokens and the blind-mode switch of the dashboard.

The cookie is signed (starlette ``SessionMiddleware``, itsdangerous), ``SameSite=Lax`` and
``HttpOnly``; it holds a login-session token, a CSRF token and the blind-mode switch. The token
counts only while its server-side record (``services.login_sessions``) is live: logout, a
password change and deactivation end it at once. Every changing request must carry the CSRF
token: HTML forms in a ``csrf_token`` field, scripts and API clients in an ``X-CSRF-Token``
header (``POST /api/auth/login`` returns it). Analysts may read everything but every changing
endpoint answers them 403. Logins are throttled per client IP and per IP + normalised account
name (``services.login_throttle``); the password check runs in a worker thread, at most
``MAX_PARALLEL_PASSWORD_CHECKS`` at a time, so a login flood cannot starve the other routes.

Pages: ``GET/POST /login``, ``POST /logout``, ``POST /blind``.
API: ``POST /api/auth/login`` ``{"username", "password", "blind"?}`` ->
``{"username", "role", "csrf_token", "blind"}``; ``POST /api/auth/logout``;
``GET /api/auth/me``; ``POST /api/auth/blind`` ``{"blind": bool}``.
"""

from __future__ import annotations

import asyncio
import secrets
from dataclasses import dataclass
from typing import Annotated
from urllib.parse import quote

from fastapi import APIRouter, Depends, FastAPI, Form, HTTPException, Request
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from pydantic import BaseModel, ConfigDict, Field
from sqlalchemy.engine import Engine
from sqlmodel import Session
from starlette.concurrency import run_in_threadpool
from starlette.middleware.sessions import SessionMiddleware
from starlette.requests import HTTPConnection

from study_app.api._blind import blind_forced, is_blind
from study_app.api._render import flash, render
from study_app.api.deps import DbDep
from study_app.models import Experimenter
from study_app.secret_key import resolve_secret_key
from study_app.services import accounts, audit, login_sessions, login_throttle
from study_app.settings import Settings

__all__ = ["blind_forced", "is_blind"]  # re-exported: routes import them from here

SESSION_COOKIE = "study_app_session"
SESSION_MAX_AGE_S = 12 * 3600  # one lab day; then log in again
CSRF_HEADER = "X-CSRF-Token"
CSRF_FIELD = "csrf_token"
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
# argon2id takes ~64 MiB and tens of ms per check: two at a time keep a flood of logins from
# eating the memory and the threads the participants' answers need.
MAX_PARALLEL_PASSWORD_CHECKS = 2


def install_sessions(app: FastAPI, settings: Settings) -> None:
    """Add the signed-cookie session middleware to ``app`` (key: ``secret_key.py``)."""
    app.add_middleware(
        SessionMiddleware,
        secret_key=resolve_secret_key(
            secret_key=settings.secret_key,
            secret_key_file=settings.secret_key_file,
            database_url=settings.database_url,
        ),
        session_cookie=SESSION_COOKIE,
        max_age=SESSION_MAX_AGE_S,
        same_site="lax",
        https_only=bool(settings.public_base_url and settings.public_base_url.startswith("https")),
    )


# ----------------------------------------------------------------------------- dependencies


def _ensure_csrf(request: Request) -> str:
    token = request.session.get("csrf")
    if not token:
        token = secrets.token_urlsafe(32)
        request.session["csrf"] = token
    return str(token)


BLIND_FORCED_MESSAGE = (
    "blind mode is set for the whole study (STUDY_APP_BLIND_MODE) and cannot be turned off here"
)
SESSION_KEY = "sid"  # the cookie's login-session token


def user_of_connection(connection: HTTPConnection, db: Session) -> Experimenter | None:
    """The user of a request's or WebSocket's live login session, else None."""
    token = connection.session.get(SESSION_KEY)
    if not isinstance(token, str):
        return None
    return login_sessions.user_of_token(db=db, token=token)


def _user_of(request: Request, db: DbDep) -> Experimenter | None:
    user = user_of_connection(request, db)
    if user is None:
        if SESSION_KEY in request.session:
            request.session.clear()  # revoked or expired: the cookie is worth nothing now
        return None
    request.state.user = user
    return user


def get_api_user(request: Request, db: DbDep) -> Experimenter:
    """The logged-in user, or 401."""
    user = _user_of(request, db)
    if user is None:
        raise HTTPException(status_code=401, detail="log in first (POST /api/auth/login)")
    return user


def get_page_user(request: Request, db: DbDep) -> Experimenter:
    """The logged-in user, or a redirect to the login page."""
    user = _user_of(request, db)
    if user is None:
        target = request.url.path + (f"?{request.url.query}" if request.url.query else "")
        raise HTTPException(
            status_code=303, headers={"Location": f"/login?next={quote(target, safe='')}"}
        )
    _ensure_csrf(request)
    return user


async def check_csrf(request: Request) -> None:
    """Refuse a changing request without this session's CSRF token (403)."""
    if request.method in SAFE_METHODS:
        return
    expected = request.session.get("csrf")
    given = request.headers.get(CSRF_HEADER)
    if given is None:
        content_type = request.headers.get("content-type", "")
        if content_type.startswith(("application/x-www-form-urlencoded", "multipart/form-data")):
            form = await request.form()
            value = form.get(CSRF_FIELD)
            given = value if isinstance(value, str) else None
    if not expected or not given or not secrets.compare_digest(str(expected), given):
        raise HTTPException(
            status_code=403,
            detail=f"missing or wrong CSRF token (send the {CSRF_HEADER} header "
            "from POST /api/auth/login, or reload the page)",
        )


def _require_role(user: Experimenter) -> None:
    if user.role != "experimenter":
        raise HTTPException(
            status_code=403, detail=f"'{user.username}' is an {user.role}: reading only"
        )


async def require_api_experimenter(
    request: Request, user: Annotated[Experimenter, Depends(get_api_user)]
) -> Experimenter:
    """A logged-in experimenter with a valid CSRF token (401/403 otherwise)."""
    _require_role(user)
    await check_csrf(request)
    return user


async def require_page_experimenter(
    request: Request, user: Annotated[Experimenter, Depends(get_page_user)]
) -> Experimenter:
    """Like ``require_api_experimenter``, for HTML form posts."""
    _require_role(user)
    await check_csrf(request)
    return user


ApiUser = Annotated[Experimenter, Depends(get_api_user)]
PageUser = Annotated[Experimenter, Depends(get_page_user)]
ApiExperimenter = Annotated[Experimenter, Depends(require_api_experimenter)]
PageExperimenter = Annotated[Experimenter, Depends(require_page_experimenter)]


# ----------------------------------------------------------------------------- service glue


def client_ip(connection: HTTPConnection) -> str:
    """The client's address (behind a reverse proxy: run uvicorn with ``--proxy-headers``)."""
    return connection.client.host if connection.client else "unknown"


TOO_MANY = "too many failed logins for this user name from this address; wait {wait}"


def _wait_text(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 90 else f"{seconds / 60:.0f} minutes"


@dataclass(frozen=True)
class LoginResult:
    """What a login attempt came to: a session token and its user, or a refusal."""

    token: str | None = None
    user: Experimenter | None = None
    retry_after_s: float | None = None


def _check_and_open(
    engine: Engine, *, username: str, password: str, blind: bool, ip: str, via: str
) -> tuple[str, Experimenter] | None:
    # One short transaction: check the password, open the session, audit the login.
    with Session(engine, expire_on_commit=False) as db:
        user = accounts.authenticate(db=db, username=username, password=password)
        if user is None:
            return None
        token = login_sessions.open_session(
            db=db, user=user, lifetime_s=SESSION_MAX_AGE_S, client_ip=ip
        )
        audit.log(
            db,
            actor=user.username,
            action="user.login",
            about=user,
            details={"blind": blind, "via": via},
        )
        db.commit()
        return token, user


def _password_slots(request: Request) -> asyncio.Semaphore:
    state = request.app.state
    slots: asyncio.Semaphore | None = getattr(state, "password_slots", None)
    if slots is None:
        slots = state.password_slots = asyncio.Semaphore(MAX_PARALLEL_PASSWORD_CHECKS)
    return slots


async def attempt_login(
    request: Request, *, username: str, password: str, blind: bool, via: str
) -> LoginResult:
    """Throttle, check the password (off the event loop) and open a session; no cookie yet."""
    engine: Engine = request.app.state.engine
    ip = client_ip(request)
    keys = login_throttle.keys_for(client_ip=ip, account=accounts.normalise_username(username))
    wait = await run_in_threadpool(login_throttle.reserve_attempt, engine=engine, keys=keys)
    if wait is not None:
        return LoginResult(retry_after_s=wait)
    async with _password_slots(request):
        opened = await run_in_threadpool(
            _check_and_open,
            engine,
            username=username,
            password=password,
            blind=blind,
            ip=ip,
            via=via,
        )
    if opened is None:
        return LoginResult()
    await run_in_threadpool(login_throttle.attempt_succeeded, engine=engine, keys=keys)
    token, user = opened
    return LoginResult(token=token, user=user)


def _log_in(request: Request, token: str, *, blind: bool) -> str:
    # A fresh cookie (and CSRF token) at every login: nothing from before the login survives.
    request.session.clear()
    request.session[SESSION_KEY] = token
    request.session["blind"] = bool(blind)
    return _ensure_csrf(request)


async def log_out(request: Request) -> None:
    """Revoke this cookie's login session and forget the cookie."""
    token = request.session.get(SESSION_KEY)
    request.session.clear()
    if isinstance(token, str):

        def revoke() -> None:
            with Session(request.app.state.engine) as db:
                login_sessions.revoke_session(db=db, token=token)
                db.commit()

        await run_in_threadpool(revoke)


def _safe_next(target: str | None) -> str:
    # Only same-site paths, so the login page cannot be used to bounce people elsewhere.
    if not target or not target.startswith("/") or target.startswith("//") or "\\" in target:
        return "/"
    return target


# ----------------------------------------------------------------------------- pages

pages = APIRouter(tags=["auth"], include_in_schema=False)


@pages.get("/login", response_class=HTMLResponse)
def login_page(request: Request, next: str | None = None) -> HTMLResponse:
    """The login form."""
    _ensure_csrf(request)
    return render(request, "login.html", {"next": _safe_next(next), "error": None})


@pages.post("/login", response_model=None)
async def login_form(
    request: Request,
    username: Annotated[str, Form(max_length=80)],
    password: Annotated[str, Form(max_length=accounts.MAX_PASSWORD_CHARS)],
    next: Annotated[str, Form()] = "/",
    blind: Annotated[bool, Form()] = False,
) -> Response:
    """Check the credentials; on success start a session and go to ``next``."""
    await check_csrf(request)
    result = await attempt_login(
        request, username=username, password=password, blind=blind, via="form"
    )
    if result.retry_after_s is not None:
        message = TOO_MANY.format(wait=_wait_text(result.retry_after_s))
        page = render(
            request,
            "login.html",
            {"next": _safe_next(next), "error": message.capitalize() + ".", "username": username},
            status_code=429,
        )
        page.headers["Retry-After"] = f"{result.retry_after_s:.0f}"
        return page
    if result.token is None:
        return render(
            request,
            "login.html",
            {
                "next": _safe_next(next),
                "error": "Wrong user name or password.",
                "username": username,
            },
            status_code=401,
        )
    _log_in(request, result.token, blind=blind)
    return RedirectResponse(_safe_next(next), status_code=303)


@pages.post("/logout")
async def logout_form(request: Request) -> RedirectResponse:
    """End the session."""
    await check_csrf(request)
    await log_out(request)
    return RedirectResponse("/login", status_code=303)


UNBLIND_UNCONFIRMED = (
    "Blind mode stays on: tick that you may see the conditions (you do not run this study's "
    "sessions blind) to switch it off."
)


def _record_blind_switch(request: Request, user: Experimenter, *, blind: bool, via: str) -> None:
    """Who switched blind mode, when: leaving it is what a blinded study must be able to see."""
    from study_app.services.studies import current_study

    with Session(request.app.state.engine) as db:
        study = current_study(db=db)
        audit.log(
            db,
            actor=user.username,
            action="blind.on" if blind else "blind.off",
            about=user,
            study_id=study.id if study else None,
            details={"via": via},
        )
        db.commit()


@pages.post("/blind")
async def blind_form(
    request: Request,
    user: PageUser,
    blind: Annotated[bool, Form()] = False,
    confirm: Annotated[bool, Form()] = False,
    next: Annotated[str, Form()] = "/",
) -> RedirectResponse:
    """Switch blind mode on, or - confirmed, audited, never when forced - off."""
    await check_csrf(request)
    back = RedirectResponse(_safe_next(next), status_code=303)
    if blind_forced(request) and not blind:
        flash(request, BLIND_FORCED_MESSAGE[:1].upper() + BLIND_FORCED_MESSAGE[1:] + ".")
        return back
    if not blind and not confirm:
        flash(request, UNBLIND_UNCONFIRMED, kind="error")
        return back
    if bool(request.session.get("blind", False)) != blind:
        await run_in_threadpool(_record_blind_switch, request, user, blind=blind, via="form")
    request.session["blind"] = bool(blind)
    flash(request, "Blind mode on: conditions are hidden." if blind else "Blind mode off.")
    return back


# ----------------------------------------------------------------------------- JSON API

api = APIRouter(prefix="/api/auth", tags=["auth"])


class LoginIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    username: str = Field(max_length=80)
    password: str = Field(max_length=accounts.MAX_PASSWORD_CHARS)
    blind: bool = False


class MeOut(BaseModel):
    username: str
    role: str
    csrf_token: str
    blind: bool


class BlindIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    blind: bool
    confirm: bool = Field(False, description="required to switch blind mode off")


def _me(request: Request, user: Experimenter) -> MeOut:
    return MeOut(
        username=user.username,
        role=user.role,
        csrf_token=_ensure_csrf(request),
        blind=is_blind(request),
    )


@api.post(
    "/login",
    response_model=MeOut,
    responses={
        401: {"description": "wrong user name or password"},
        429: {"description": "too many attempts from this address: wait (Retry-After)"},
    },
)
async def api_login(body: LoginIn, request: Request) -> MeOut:
    """Log in; the response's ``csrf_token`` goes into the X-CSRF-Token header from now on."""
    result = await attempt_login(
        request, username=body.username, password=body.password, blind=body.blind, via="api"
    )
    if result.retry_after_s is not None:
        raise HTTPException(
            status_code=429,
            detail=TOO_MANY.format(wait=_wait_text(result.retry_after_s)),
            headers={"Retry-After": f"{result.retry_after_s:.0f}"},
        )
    if result.token is None or result.user is None:
        raise HTTPException(status_code=401, detail="wrong user name or password")
    _log_in(request, result.token, blind=body.blind)
    return _me(request, result.user)


@api.post("/logout", status_code=204)
async def api_logout(request: Request, _user: ApiUser) -> Response:
    """End the session (it stops counting at once, also in other workers)."""
    await check_csrf(request)
    await log_out(request)
    return Response(status_code=204)


@api.get("/me", response_model=MeOut)
def api_me(request: Request, user: ApiUser) -> MeOut:
    """Who is logged in, their role, CSRF token and blind mode."""
    return _me(request, user)


@api.post("/blind", response_model=MeOut)
async def api_blind(body: BlindIn, request: Request, user: ApiUser) -> MeOut:
    """Switch blind mode for this session (analysts may use it too: it changes no data)."""
    await check_csrf(request)
    if blind_forced(request) and not body.blind:
        raise HTTPException(status_code=409, detail=BLIND_FORCED_MESSAGE)
    if not body.blind and not body.confirm:
        raise HTTPException(
            status_code=409,
            detail='switching blind mode off needs "confirm": true (it is audited)',
        )
    if bool(request.session.get("blind", False)) != body.blind:
        await run_in_threadpool(_record_blind_switch, request, user, blind=body.blind, via="api")
    request.session["blind"] = body.blind
    return _me(request, user)


router = APIRouter()
router.include_router(pages)
router.include_router(api)

"""Participant questionnaire pages and API; the experimenter's link, QR code and interview notes.

Participant side (the token in the URL is the only credential):

* ``GET  /q/{token}``               the questionnaire page (or the thank-you page once submitted)
* ``GET  /api/q/{token}``           its state as JSON (answers so far), for restoring
* ``POST /api/q/{token}/answers``   one answer ``{"item_id", "value", "elapsed_ms"?, "token"?,
  "client_id"?, "client_seq"?, "language"?}``; the answer says which value is kept (``kept``,
  ``value``) and the response's answer sequence ``seq`` (the later answer wins, by server
  order). ``language`` is the language the item was shown in when it was answered (default:
  the questionnaire's current language); it is stored with the answer
* ``POST /api/q/{token}/submit``    the final submit ``{"token"?}``

The database work of these routes runs off the event loop, so it never waits on the database:
the writes on SQLite in a worker's group commit (``api/group_commit.py``), the rest in worker
threads, each in one short transaction.

A made-up or withdrawn token is answered 404 ``{"detail": "Not Found"}``, exactly like a route
that does not exist. Bad input gets 400 (not JSON), 403 (token of another link), 409 (already
submitted) or 422 (unknown item, value outside the scale, unanswered items), with a message
naming the problem, and nothing is stored.

Experimenter side (logged in; changes need the experimenter role and the X-CSRF-Token header):
``/api/sessions/{session_id}/questionnaire`` (make/see the link), ``.../questionnaire/qr.svg``,
``/api/sessions/{session_id}/interview-note`` and
``/api/participants/{participant_id}/final-interview``.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, TypeVar

import anyio
import anyio.to_thread
from fastapi import APIRouter, HTTPException, Query, Request
from fastapi.responses import HTMLResponse, JSONResponse, Response
from fastapi.templating import Jinja2Templates
from pydantic import BaseModel, ConfigDict, Field, StrictInt, ValidationError
from sqlalchemy.engine import Engine
from sqlalchemy.exc import SQLAlchemyError
from sqlmodel import Session
from starlette.concurrency import run_in_threadpool

from study_app.api.auth import ApiExperimenter, ApiUser
from study_app.api.deps import DbDep, HandlerDbDep, SettingsDep
from study_app.api.edge import NO_BODY, parsed_json
from study_app.api.group_commit import committer_of
from study_app.api.roles import may_see_tokens
from study_app.models import Experimenter, InterviewNote, QuestionnaireResponse
from study_app.questionnaires.instruments import LANGUAGES, Language, scale_labels
from study_app.services import questionnaire as service
from study_app.services.studies import current_study, protocol_of

T = TypeVar("T")
logger = logging.getLogger(__name__)
TEMPLATES_DIR = Path(__file__).resolve().parent.parent / "web" / "templates"
templates = Jinja2Templates(directory=TEMPLATES_DIR)

participant_router = APIRouter(tags=["participant"])
experimenter_router = APIRouter(prefix="/api", tags=["questionnaire"])

NOT_FOUND = {"detail": "Not Found"}

UI_TEXT: dict[str, dict[str, str]] = {
    "en": {
        "title": "Questionnaire",
        "intro": "Please answer every question. Each answer is saved as soon as you choose it.",
        "page": "Part {n} of {total}",
        "submit": "Submit",
        "saved": "Saved",
        "saving": "Saving…",
        "offline": "Offline, will send when the connection is back",
        "missing": "Please answer every question. Unanswered: {n}",
        "error": "Could not save: {msg}",
        "thanks_title": "Thank you!",
        "thanks": (
            "Your answers have been recorded. Please hand the tablet back to the experimenter."
        ),
        "language": "Language",
        "required": "required",
        "progress": "{done} of {total} answered",
        "noscript": "This questionnaire needs JavaScript to save your answers.",
        "sending": "Sending your answers…",
        "replaced": "An answer was changed on another device; the page now shows the saved one",
    },
    "ja": {
        "title": "アンケート",
        "intro": "すべての質問にお答えください。回答は選んだ時点で保存されます。",
        "page": "パート {n} / {total}",
        "submit": "送信",
        "saved": "保存しました",
        "saving": "保存中…",
        "offline": "オフラインです。接続が戻ったら送信します",
        "missing": "すべての質問にお答えください。未回答: {n}",
        "error": "保存できませんでした: {msg}",
        "thanks_title": "ありがとうございました",
        "thanks": "回答を記録しました。タブレットを実験者にお返しください。",
        "language": "言語",
        "required": "必須",
        "progress": "{done} / {total} 回答済み",
        "noscript": "このアンケートで回答を保存するにはJavaScriptが必要です。",
        "sending": "回答を送信しています…",
        "replaced": "別の端末で回答が変更されました。保存された回答を表示しています",
    },
}
LANGUAGE_NAMES = {"en": "English", "ja": "日本語"}


# ----------------------------------------------------------------------------- helpers


def _not_found() -> JSONResponse:
    return JSONResponse(status_code=404, content=NOT_FOUND)


def _find(db: DbDep, token: str) -> QuestionnaireResponse | None:
    try:
        return service.find_by_token(db=db, token=token)
    except service.QuestionnaireNotFoundError:
        return None


def _json_of(request: Request) -> Any:
    """The body as the edge parsed and checked it (``api/edge.py``); 400 without one."""
    return _required(parsed_json(request.scope.get("state")))


def _required(data: Any) -> Any:
    if data is NO_BODY:
        raise HTTPException(
            status_code=400, detail="the request body is not JSON (it is empty or a form)"
        )
    return data


async def _json_body(request: Request) -> Any:
    return _json_of(request)


def _validation_message(error: ValidationError) -> str:
    parts = []
    for problem in error.errors():
        where = ".".join(str(p) for p in problem["loc"]) or "body"
        parts.append(f"{where}: {problem['msg']}")
    return "; ".join(parts)


def _parse(model: type[BaseModel], data: Any) -> Any:
    if not isinstance(data, dict):
        raise HTTPException(status_code=422, detail="the body must be a JSON object")
    try:
        return model.model_validate(data)
    except ValidationError as error:
        raise HTTPException(status_code=422, detail=_validation_message(error)) from error


class AnswerIn(BaseModel):
    """One answer as the participant page sends it."""

    model_config = ConfigDict(extra="forbid")

    item_id: str = Field(min_length=1, max_length=80)
    value: StrictInt
    elapsed_ms: StrictInt | None = Field(default=None, ge=0, le=2**31 - 1)
    token: str | None = Field(default=None, max_length=100)
    client_id: str | None = Field(default=None, min_length=1, max_length=40)
    client_seq: StrictInt | None = Field(default=None, ge=0, le=2**31 - 1)
    # The page's language when the value was chosen (a queued answer keeps its own).
    language: Language | None = None


class SubmitIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    token: str | None = Field(default=None, max_length=100)


class AnswerOut(BaseModel):
    item_id: str
    value: int = Field(description="the value kept on the server (may differ from the one sent)")
    changes: int
    saved: bool = True
    kept: bool = Field(True, description="False: a newer answer to the item was kept instead")
    seq: int = Field(0, description="the response's answer sequence after this answer")


class StateOut(BaseModel):
    status: str
    language: str
    points: int
    n_items: int
    answers: dict[str, int]
    seq: int = Field(0, description="the response's answer sequence")


def _json_body_schema(model: type[BaseModel]) -> dict[str, Any]:
    """OpenAPI ``requestBody`` of a route that parses its body itself (for 400 on non-JSON)."""
    return {
        "requestBody": {
            "required": True,
            "content": {"application/json": {"schema": model.model_json_schema()}},
        }
    }


PARTICIPANT_ERRORS: dict[int | str, dict[str, Any]] = {
    400: {"description": "the body is not JSON"},
    403: {"description": "the body's token belongs to another link"},
    404: {"description": "unknown or withdrawn link"},
    409: {"description": "already submitted"},
    422: {"description": "unknown item, value outside the scale, or unanswered items"},
}


# ----------------------------------------------------------------------------- participant


def _page_context(
    db: DbDep, response: QuestionnaireResponse, language: Language, request: Request
) -> dict[str, Any]:
    plan = service.plan_of(db=db, response=response)
    assert response.id is not None
    answers = {a.item_id: a.value for a in service.answers_of(db=db, response_id=response.id)}
    pages = []
    for page in plan.pages:
        subscale_texts = [page.instrument.subscale(s).instructions for s in page.subscale_ids]
        pages.append(
            {
                "number": page.number,
                "instrument": page.instrument,
                # Godspeed safety asks about the participant, not the robot: show each distinct
                # instruction once, above the page.
                "instructions": list(dict.fromkeys(t.get(language) for t in subscale_texts)),
                "labels": scale_labels(page.instrument, points=plan.points, language=language),
                "questions": page.items,
            }
        )
    config = {
        "token": response.token,
        "lang": language,
        "openUrl": f"/api/q/{response.token}/open",
        "answerUrl": f"/api/q/{response.token}/answers",
        "submitUrl": f"/api/q/{response.token}/submit",
        "stateUrl": f"/api/q/{response.token}",
        "itemIds": [item.id for item in plan.items],
        "answers": answers,
        "seq": response.answer_seq,
        "text": UI_TEXT[language],
    }
    return {
        "request": request,
        "lang": language,
        "text": UI_TEXT[language],
        "languages": [(code, LANGUAGE_NAMES[code]) for code in plan.languages],
        "pages": pages,
        "points": plan.points,
        "answers": answers,
        "n_items": len(plan.items),
        "config_json": json.dumps(config, ensure_ascii=False).replace("</", "<\\/"),
        "token": response.token,
    }


def warm_up(engine: Engine) -> None:
    """Before the first tablet: compile the participant templates, parse the study's protocol,
    draw a plan and run the token look-up once.

    Each worker would otherwise do this on its first requests - in every one of its threads at
    once when a class of tablets opens its pages together (the load benchmark's first pages
    waited behind it).
    """
    for name in ("participant/questionnaire.html", "participant/thanks.html"):
        templates.get_template(name)
    try:
        with Session(engine) as db:
            study = current_study(db=db)
            if study is not None:
                plan = service.plan_questionnaire(protocol=protocol_of(study), seed=0)
                for language in plan.languages:
                    for page in plan.pages:
                        scale_labels(page.instrument, points=plan.points, language=language)
            _find(db, "warm-up")
    except SQLAlchemyError:  # only a head start: the requests will say what is wrong
        logger.warning("could not warm up the participant pages", exc_info=True)


@participant_router.get("/q/{token}", response_class=HTMLResponse, include_in_schema=False)
def questionnaire_page(
    token: str,
    request: Request,
    db: HandlerDbDep,
    lang: Annotated[str | None, Query(max_length=8)] = None,
) -> Response:
    """The questionnaire of ``token``; opening it does not use the link up.

    A GET changes nothing (a link preview, a prefetch or an experimenter's look must not set
    ``opened_at`` or the language): the page itself reports its opening (``POST .../open``).
    """
    response = _find(db, token)
    if response is None:
        return HTMLResponse("<!doctype html><title>Not Found</title><h1>Not Found</h1>", 404)
    language: Language = "en" if response.language == "en" else "ja"
    if lang in LANGUAGES:
        language = "en" if lang == "en" else "ja"
    headers = {
        "Cache-Control": "no-store",
        "Referrer-Policy": "no-referrer",
        "X-Robots-Tag": "noindex, nofollow",
    }
    if response.status != "open":
        context = {
            "request": request,
            "lang": language,
            "text": UI_TEXT[language],
            "languages": [(c, LANGUAGE_NAMES[c]) for c in LANGUAGES],
            "token": response.token,
        }
        return templates.TemplateResponse(
            request, "participant/thanks.html", context, headers=headers
        )
    context = _page_context(db, response, language, request)
    return templates.TemplateResponse(
        request, "participant/questionnaire.html", context, headers=headers
    )


@participant_router.get(
    "/api/q/{token}", response_model=StateOut, tags=["participant"], responses=PARTICIPANT_ERRORS
)
def questionnaire_state(token: str, db: HandlerDbDep) -> StateOut | JSONResponse:
    """Status and answers so far (restores a page after a reload); once submitted, the status
    only: whoever holds the link later (a shared tablet) reads no answers."""
    response = _find(db, token)
    if response is None:
        return _not_found()
    plan = service.plan_of(db=db, response=response)
    assert response.id is not None
    answers = (
        {a.item_id: a.value for a in service.answers_of(db=db, response_id=response.id)}
        if response.status == "open"
        else {}
    )
    return StateOut(
        status=response.status,
        language=response.language,
        points=plan.points,
        n_items=len(plan.items),
        answers=answers,
        seq=response.answer_seq,
    )


class OpenIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    language: str | None = Field(default=None, max_length=8)


class OpenedOut(BaseModel):
    status: str
    language: str
    opened_at: str | None


# The three writing routes: each request's write is a function of a session that reads its
# response, checks the body and writes, raising its error (nothing of it is kept then). On
# SQLite the writes of a worker's waiting requests are committed together, each in a savepoint
# of its own (`api/group_commit.py`); PostgreSQL writes in parallel, one transaction per
# request in a worker thread. Either way a request is answered after the commit holding its
# write. The writes still re-check the row they change (the answer sequence's UPDATE reads the
# status; opening and submitting are conditional UPDATEs, see `service.mark_opened` and
# `service.submit`), as a request on another worker may have changed it since it was read.


async def _write(request: Request, write: Callable[..., T], *args: Any) -> T:
    """Run ``write(db, *args)`` and commit it, off the event loop (see above)."""
    engine: Engine = request.app.state.engine
    if engine.dialect.name == "sqlite":
        result: T = await committer_of(engine).run(write, *args)
        return result
    return await anyio.to_thread.run_sync(_in_own_transaction, engine, write, *args)


def _in_own_transaction(engine: Engine, write: Callable[..., T], *args: Any) -> T:
    with Session(engine) as db:  # closing it without a commit rolls back
        result = write(db, *args)
        db.commit()
        return result


def _mark_opened(db: Session, token: str, data: Any) -> OpenedOut | None:
    response = _find(db, token)
    if response is None:
        return None
    body: OpenIn = _parse(OpenIn, _required(data))
    service.mark_opened(db=db, response=response, language=body.language)
    return OpenedOut(
        status=response.status,
        language=response.language,
        opened_at=response.opened_at.isoformat() if response.opened_at else None,
    )


@participant_router.post(
    "/api/q/{token}/open",
    response_model=OpenedOut,
    responses=PARTICIPANT_ERRORS,
    openapi_extra=_json_body_schema(OpenIn),
)
async def post_opened(token: str, request: Request) -> OpenedOut | JSONResponse:
    """The page reports that it was opened (the first time sets ``opened_at``) and in which
    language it is shown (kept while the questionnaire is open)."""
    data = parsed_json(request.scope.get("state"))
    out = await _write(request, _mark_opened, token, data)
    return _not_found() if out is None else out


def _service_errors(call: Callable[[], T]) -> T:
    """Run a participant service call; its errors as HTTP answers (the caller undoes its
    writes: `_write`)."""
    try:
        return call()
    except service.TokenMismatchError as error:
        raise HTTPException(status_code=403, detail=str(error)) from error
    except service.QuestionnaireClosedError as error:
        raise HTTPException(status_code=409, detail=str(error)) from error
    except service.AnswerRejectedError as error:
        raise HTTPException(status_code=422, detail=str(error)) from error


def _save_answer(db: Session, token: str, data: Any) -> AnswerOut | None:
    response = _find(db, token)
    if response is None:
        return None  # before looking at the body: a made-up link learns nothing more
    body: AnswerIn = _parse(AnswerIn, _required(data))
    saved = _service_errors(
        lambda: service.save_answer(
            db=db,
            response=response,
            item_id=body.item_id,
            value=body.value,
            elapsed_ms=body.elapsed_ms,
            body_token=body.token,
            client_id=body.client_id,
            client_seq=body.client_seq,
            language=body.language,
        )
    )
    return AnswerOut(
        item_id=saved.answer.item_id,
        value=saved.answer.value,
        changes=saved.answer.changes,
        kept=saved.kept,
        seq=saved.answer.seq,
    )


@participant_router.post(
    "/api/q/{token}/answers",
    response_model=AnswerOut,
    responses=PARTICIPANT_ERRORS,
    openapi_extra=_json_body_schema(AnswerIn),
)
async def post_answer(token: str, request: Request) -> AnswerOut | JSONResponse:
    """Save one answer the moment it is chosen."""
    data = parsed_json(request.scope.get("state"))
    out = await _write(request, _save_answer, token, data)
    return _not_found() if out is None else out


def _submit(db: Session, token: str, data: Any) -> bool:
    response = _find(db, token)
    if response is None:
        return False
    body: SubmitIn = _parse(SubmitIn, _required(data))
    _service_errors(lambda: service.submit(db=db, response=response, body_token=body.token))
    return True


class SubmittedOut(BaseModel):
    status: str


@participant_router.post(
    "/api/q/{token}/submit",
    response_model=SubmittedOut,
    responses=PARTICIPANT_ERRORS,
    openapi_extra=_json_body_schema(SubmitIn),
)
async def post_submit(token: str, request: Request) -> SubmittedOut | JSONResponse:
    """Final submit; a second one changes nothing and gets 409."""
    data = parsed_json(request.scope.get("state"))
    found = await _write(request, _submit, token, data)
    return SubmittedOut(status="submitted") if found else _not_found()


# ----------------------------------------------------------------------------- experimenter


class LinkOut(BaseModel):
    session_id: int
    response_id: int
    token: str | None = Field(description="the link's token; null for an analyst")
    url: str | None = Field(description="the link (it carries the token); null for an analyst")
    qr_svg_url: str | None = Field(description="the link's QR code; null for an analyst")
    status: str
    language: str
    n_items: int
    n_answered: int
    opened_at: str | None
    submitted_at: str | None
    scores: dict[str, float] | None
    flags: dict[str, dict[str, Any]]
    flagged: bool


class NoteIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    text: str = Field(max_length=service.MAX_NOTE_CHARS)
    # Older pages sent the author; it is always the logged-in account now (the audit log's
    # actor must be who was logged in), so another name is refused rather than stored.
    author: str | None = Field(
        default=None,
        max_length=80,
        description="optional; if given, the logged-in account's user name",
    )


class NoteOut(BaseModel):
    id: int
    participant_id: int
    session_id: int | None
    kind: str
    text: str
    author: str | None
    created_at: str
    updated_at: str


def _base_url(request: Request, settings: SettingsDep) -> str:
    return settings.public_base_url or str(request.base_url)


def _link_out(
    db: DbDep, response: QuestionnaireResponse, request: Request, settings: SettingsDep
) -> LinkOut:
    summary = service.summarize(db=db, response=response)
    shown = may_see_tokens(request)  # an analyst reads progress and scores, never the token
    return LinkOut(
        session_id=response.session_id,
        response_id=summary.response_id,
        token=response.token if shown else None,
        url=service.link_url(base_url=_base_url(request, settings), token=response.token)
        if shown
        else None,
        qr_svg_url=f"/api/sessions/{response.session_id}/questionnaire/qr.svg" if shown else None,
        status=response.status,
        language=response.language,
        n_items=summary.n_items,
        n_answered=summary.n_answered,
        opened_at=response.opened_at.isoformat() if response.opened_at else None,
        submitted_at=response.submitted_at.isoformat() if response.submitted_at else None,
        scores=summary.scores,
        flags={page: flags.model_dump() for page, flags in summary.page_flags.items()},
        flagged=summary.flagged,
    )


def _note_out(note: InterviewNote) -> NoteOut:
    assert note.id is not None
    return NoteOut(
        id=note.id,
        participant_id=note.participant_id,
        session_id=note.session_id,
        kind=note.kind,
        text=note.text,
        author=note.author,
        created_at=note.created_at.isoformat(),
        updated_at=note.updated_at.isoformat(),
    )


@experimenter_router.post("/sessions/{session_id}/questionnaire", response_model=LinkOut)
def make_link(
    session_id: int, request: Request, db: DbDep, settings: SettingsDep, user: ApiExperimenter
) -> LinkOut:
    """Make (or return) the questionnaire link of a session."""
    try:
        response = service.create_link(db=db, session_id=session_id, actor=user.username)
    except service.AnswerRejectedError as error:
        db.rollback()
        raise HTTPException(
            status_code=404 if isinstance(error, service.SessionNotFoundError) else 409,
            detail=str(error),
        ) from error
    out = _link_out(db, response, request, settings)
    db.commit()
    return out


@experimenter_router.get("/sessions/{session_id}/questionnaire", response_model=LinkOut)
def get_link(
    session_id: int, request: Request, db: DbDep, settings: SettingsDep, _user: ApiUser
) -> LinkOut:
    """The questionnaire link of a session with progress, scores and quality flags."""
    response = service.response_for_session(db=db, session_id=session_id)
    if response is None:
        raise HTTPException(
            status_code=404, detail=f"session {session_id} has no questionnaire link yet"
        )
    return _link_out(db, response, request, settings)


@experimenter_router.get(
    "/sessions/{session_id}/questionnaire/qr.svg",
    response_class=Response,
    responses={200: {"content": {"image/svg+xml": {}}, "description": "the QR code"}},
)
def get_qr(
    session_id: int, request: Request, db: DbDep, settings: SettingsDep, _user: ApiExperimenter
) -> Response:
    """The QR code of a session's questionnaire link, as SVG (embed with ``<img src=...>``)."""
    response = service.response_for_session(db=db, session_id=session_id)
    if response is None:
        raise HTTPException(
            status_code=404, detail=f"session {session_id} has no questionnaire link yet"
        )
    url = service.link_url(base_url=_base_url(request, settings), token=response.token)
    return Response(
        content=service.qr_svg(url=url),
        media_type="image/svg+xml",
        headers={"Cache-Control": "no-store"},
    )


async def _note_body(request: Request, user: Experimenter) -> NoteIn:
    parsed: NoteIn = _parse(NoteIn, await _json_body(request))
    if parsed.author is not None and parsed.author != user.username:
        raise HTTPException(
            status_code=422,
            detail=f"author: a note's author is the logged-in account ({user.username!r}); "
            "omit the field",
        )
    return parsed


def _saved_note(db: Session, save: Callable[[], InterviewNote]) -> NoteOut:
    """Run ``save`` and commit; 404 for a missing session/participant, 422 for a bad note."""
    try:
        note = save()
    except service.InterviewNoteError as error:
        db.rollback()
        status = 404 if isinstance(error, service.InterviewTargetNotFoundError) else 422
        raise HTTPException(status_code=status, detail=str(error)) from error
    out = _note_out(note)
    db.commit()
    return out


@experimenter_router.put(
    "/sessions/{session_id}/interview-note",
    response_model=NoteOut,
    openapi_extra=_json_body_schema(NoteIn),
)
async def put_session_note(
    session_id: int, request: Request, db: DbDep, user: ApiExperimenter
) -> NoteOut:
    """Write or replace the short interview note after a session."""
    body = await _note_body(request, user)
    return await run_in_threadpool(
        _saved_note,
        db,
        lambda: service.save_session_note(
            db=db, session_id=session_id, text=body.text, author=user.username
        ),
    )


@experimenter_router.put(
    "/participants/{participant_id}/final-interview",
    response_model=NoteOut,
    openapi_extra=_json_body_schema(NoteIn),
)
async def put_final_interview(
    participant_id: int, request: Request, db: DbDep, user: ApiExperimenter
) -> NoteOut:
    """Write or replace the final comparative interview of a participant."""
    body = await _note_body(request, user)
    return await run_in_threadpool(
        _saved_note,
        db,
        lambda: service.save_final_interview(
            db=db,
            participant_id=participant_id,
            text=body.text,
            author=user.username,
        ),
    )


@experimenter_router.get(
    "/participants/{participant_id}/interview-notes", response_model=list[NoteOut]
)
def get_notes(participant_id: int, db: DbDep, _user: ApiUser) -> list[NoteOut]:
    """A participant's interview notes (session notes, then the final interview)."""
    return [_note_out(n) for n in service.notes_of(db=db, participant_id=participant_id)]


router = APIRouter()
router.include_router(participant_router)
router.include_router(experimenter_router)

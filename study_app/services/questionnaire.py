"""Questionnaire links, answers, submission, scores and interview notes.

One ``QuestionnaireResponse`` per study session, opened by an unguessable token (256 random
bits, URL-safe). Opening the link (GET) never uses it up; answers are saved one by one as the
participant picks them; the submit is final and idempotent in effect (a repeated submit changes
nothing and is answered 409). A link is withdrawn (404, like a made-up token) when its session
is aborted or its participant excluded.

The questionnaire has one *page* per instrument of the protocol, in protocol order; the items
of a page are shuffled with a ``numpy.random.Generator`` seeded from the response's stored
``item_order_seed``, so a reload shows the same order. ``ItemAnswer.elapsed_ms`` is the
participant device's time since it first showed the questionnaire, which survives reloads and
offline queueing; item and page times are computed from it (see ``response_timing``).

Which answer to an item is kept is decided on the server, never by a device's clock: every
answer takes the next number of its response's ``answer_seq`` (one ``UPDATE``, which also
serialises concurrent answers to one questionnaire), and the later one wins. Only a request that
a page sent *before* the one already stored (same ``client_id``, lower ``client_seq``: a retry
delivered late) is not kept; the caller is told (``SavedAnswer.kept``) and gets the kept value.

Services only add and flush; the caller commits.
"""

from __future__ import annotations

import io
import secrets
from dataclasses import dataclass
from datetime import UTC, datetime
from functools import cached_property, lru_cache
from typing import Any

import numpy as np
from sqlalchemy import DateTime, String, bindparam, text
from sqlalchemy.orm.attributes import set_committed_value
from sqlmodel import Session, col, select

from study_app.models import (
    InterviewNote,
    ItemAnswer,
    Participant,
    QuestionnaireResponse,
    Study,
    StudySession,
    utcnow,
)
from study_app.protocol import Protocol
from study_app.questionnaires.instruments import (
    LANGUAGES,
    Instrument,
    Item,
    Language,
    get_instrument,
    select_items,
)
from study_app.questionnaires.scoring import (
    AnswerEvent,
    PageTiming,
    QualityConfig,
    QualityFlags,
    check_value,
    page_timing,
    quality_flags,
    subscale_scores,
)
from study_app.services import audit
from study_app.services.studies import protocol_of, protocol_of_text
from study_app.statuses import ResponseStatus, SessionStatus

TOKEN_BYTES = 32  # 256 random bits; the brief asks for at least 128
INTERVIEW_KINDS = ("session", "final")
MAX_NOTE_CHARS = 20_000


class QuestionnaireNotFoundError(LookupError):
    """Unknown or withdrawn token. Deliberately says nothing about which."""


class QuestionnaireClosedError(ValueError):
    """The questionnaire was already submitted; it takes no more changes."""


class AnswerRejectedError(ValueError):
    """An answer or submit that cannot be taken; the message names the problem."""


class SessionNotFoundError(AnswerRejectedError):
    """A link was asked for a session that does not exist."""


class TokenMismatchError(ValueError):
    """A request that names a different questionnaire link than the one it was sent to."""


class InterviewNoteError(ValueError):
    """An interview note that cannot be stored; the message says why."""


class InterviewTargetNotFoundError(InterviewNoteError):
    """The session or participant the note is for does not exist."""


# ----------------------------------------------------------------------------- planning


@dataclass(frozen=True)
class QuestionnairePage:
    """One page: an instrument's chosen items in this response's shuffled order."""

    number: int
    instrument: Instrument
    subscale_ids: tuple[str, ...]
    items: tuple[Item, ...]


@dataclass(frozen=True)
class QuestionnairePlan:
    """What a response asks: pages, scale points and the languages offered."""

    points: int
    languages: tuple[Language, ...]
    pages: tuple[QuestionnairePage, ...]
    min_seconds_per_item: float

    @cached_property
    def items(self) -> tuple[Item, ...]:
        return tuple(item for page in self.pages for item in page.items)

    @cached_property
    def _by_id(self) -> dict[str, Item]:
        return {item.id: item for item in self.items}

    def item(self, item_id: str) -> Item | None:
        return self._by_id.get(item_id)


def plan_questionnaire(*, protocol: Protocol, seed: int) -> QuestionnairePlan:
    """The pages of a protocol's questionnaire, items shuffled per page from ``seed``."""
    rng = np.random.default_rng(seed)
    pages = []
    for number, choice in enumerate(protocol.questionnaire.instruments, start=1):
        instrument = get_instrument(choice.id)
        items = select_items(instruments=[instrument], subscales=list(choice.subscales))
        order = rng.permutation(len(items))
        pages.append(
            QuestionnairePage(
                number=number,
                instrument=instrument,
                subscale_ids=tuple(choice.subscales),
                items=tuple(items[int(k)] for k in order),
            )
        )
    languages = tuple(lang for lang in protocol.questionnaire.languages if lang in LANGUAGES)
    return QuestionnairePlan(
        points=protocol.questionnaire.scale_points,
        languages=languages or LANGUAGES,
        pages=tuple(pages),
        min_seconds_per_item=protocol.questionnaire.min_seconds_per_item,
    )


def _context(db: Session, response: QuestionnaireResponse) -> tuple[StudySession, Participant]:
    session = db.get(StudySession, response.session_id)
    if session is None:
        raise QuestionnaireNotFoundError("questionnaire not found")
    participant = db.get(Participant, session.participant_id)
    if participant is None:
        raise QuestionnaireNotFoundError("questionnaire not found")
    return session, participant


def _study_for(db: Session, participant: Participant) -> Study:
    study = db.get(Study, participant.study_id)
    if study is None:
        raise QuestionnaireNotFoundError("questionnaire not found")
    return study


def _protocol_for(db: Session, participant: Participant) -> Protocol:
    return protocol_of(_study_for(db, participant))


def plan_of(*, db: Session, response: QuestionnaireResponse) -> QuestionnairePlan:
    """The questionnaire plan of a stored response."""
    _session, participant = _context(db, response)
    study = _study_for(db, participant)
    return _plan_cached(study.protocol_text, response.item_order_seed)


# Every answer, page and state request needs its response's plan; drawing it (the item order's
# permutations, the instruments' item selection) was a good part of an answer's CPU. A plan is
# a pure function of the protocol's text and the seed, and frozen: one per pair is kept (the
# load benchmark's 200 tablets need 200).
PLAN_CACHE_SIZE = 2048


@lru_cache(maxsize=PLAN_CACHE_SIZE)
def _plan_cached(protocol_text: str, seed: int) -> QuestionnairePlan:
    return plan_questionnaire(protocol=protocol_of_text(protocol_text), seed=seed)


# ----------------------------------------------------------------------------- links


def response_for_session(*, db: Session, session_id: int) -> QuestionnaireResponse | None:
    """The questionnaire of a study session, if its link was made."""
    statement = select(QuestionnaireResponse).where(QuestionnaireResponse.session_id == session_id)
    return db.exec(statement).first()


def create_link(
    *, db: Session, session_id: int, seed: int | None = None, actor: str = "system"
) -> QuestionnaireResponse:
    """The questionnaire of a session, made with a fresh token on first call (idempotent).

    ``seed`` fixes the item order (tests); by default it is drawn from the OS's randomness and
    stored, so the order is reproducible from the database.
    """
    existing = response_for_session(db=db, session_id=session_id)
    if existing is not None:
        return existing
    session = db.get(StudySession, session_id)
    if session is None:
        raise SessionNotFoundError(f"no study session with id {session_id}")
    if session.status == "aborted":
        raise AnswerRejectedError(f"session {session_id} was aborted; it gets no questionnaire")
    if session.status in ("pending", "running"):
        # The state machine: the questionnaire is about the tasks just done.
        raise AnswerRejectedError(
            f"The questionnaire link is made after the session's tasks; session "
            f"{session.position} is {session.status}."
        )
    participant = db.get(Participant, session.participant_id)
    if participant is None or participant.status == "excluded":
        raise AnswerRejectedError(f"the participant of session {session_id} is excluded")
    protocol = _protocol_for(db, participant)
    response = QuestionnaireResponse(
        session_id=session_id,
        token=secrets.token_urlsafe(TOKEN_BYTES),
        # 31 bits: the column is a 32-bit INTEGER on PostgreSQL.
        item_order_seed=seed if seed is not None else secrets.randbits(31),
        language=protocol.questionnaire.languages[0],
    )
    db.add(response)
    db.flush()
    audit.log(
        db,
        actor=actor,
        action="questionnaire.link",
        about=session,
        details={"response_id": response.id},
    )
    return response


def _by_token_statement() -> Any:
    from study_app.models import Study

    return (
        select(QuestionnaireResponse, StudySession, Participant, Study)
        .join(StudySession, col(StudySession.id) == QuestionnaireResponse.session_id)
        .join(Participant, col(Participant.id) == StudySession.participant_id)
        .join(Study, col(Study.id) == Participant.study_id)
        .where(QuestionnaireResponse.token == bindparam("token"))
    )


_BY_TOKEN = _by_token_statement()


def find_by_token(*, db: Session, token: str) -> QuestionnaireResponse:
    """The response a token opens. Unknown and withdrawn tokens raise the same error."""
    if not token or len(token) > 64:
        raise QuestionnaireNotFoundError("questionnaire not found")
    # One round trip for the response, its session, participant and study: every answer starts
    # here, and the later look-ups (``_context``, ``plan_of``) then come from the session's
    # identity map instead of three more queries (issue 11's load benchmark). The statement is
    # built once (issue 23's: building it was CPU on every answer).
    row = db.exec(_BY_TOKEN, params={"token": token}).first()
    if row is None or not secrets.compare_digest(row[0].token, token):
        raise QuestionnaireNotFoundError("questionnaire not found")
    response, session, participant, study = row
    # The identity map holds objects weakly: keep these alive for the request's session.
    db.info.setdefault("questionnaire_context", []).append((session, participant, study))
    if session.status == "aborted" or participant.status == "excluded":
        raise QuestionnaireNotFoundError("questionnaire not found")
    return response


def mark_opened(
    *, db: Session, response: QuestionnaireResponse, language: str | None = None
) -> QuestionnaireResponse:
    """Note the first opening and a language switch; neither uses the link up.

    ``response`` may have been read before another request changed its row (the routes read
    before they take their writer turn): the first opening time stays the first one, and the
    language changes only while the row itself says the questionnaire is open.
    """
    switch = language in LANGUAGES and language != response.language
    if response.opened_at is not None and not (switch and response.status == "open"):
        return response  # nothing to note: no write, no transaction
    row = db.execute(
        _MARK_OPENED,
        {"id": response.id, "now": utcnow(), "language": language if switch else None},
    ).one()
    set_committed_value(response, "opened_at", _as_utc(row.opened_at))
    set_committed_value(response, "language", row.language)
    set_committed_value(response, "status", row.status)
    return response


def _as_utc(value: datetime | None) -> datetime | None:
    # SQLite keeps no time zone: every time is stored in UTC (as ``db._utc_on_load`` says).
    if value is not None and value.tzinfo is None:
        value = value.replace(tzinfo=UTC)
    return value


# One statement each, so a request that read its response before another changed it cannot
# undo that change: the first opening time is kept (COALESCE), and a submit wins only over
# an open row (two tablets, or two workers, submitting at once: one 200, one 409).
_MARK_OPENED = (
    text(
        "UPDATE questionnaire_response SET opened_at = COALESCE(opened_at, :now), "
        "language = COALESCE(CASE WHEN status = 'open' THEN CAST(:language AS VARCHAR) END, "
        "language) WHERE id = :id RETURNING opened_at, language, status"
    )
    .bindparams(
        bindparam("now", type_=DateTime(timezone=True)), bindparam("language", type_=String())
    )
    .columns(opened_at=DateTime(timezone=True), language=String(), status=String())
)
_SUBMIT = text(
    "UPDATE questionnaire_response SET status = 'submitted', submitted_at = :now "
    "WHERE id = :id AND status = 'open'"
).bindparams(bindparam("now", type_=DateTime(timezone=True)))


def link_path(token: str) -> str:
    """Path of the participant page of ``token``."""
    return f"/q/{token}"


def link_url(*, base_url: str, token: str) -> str:
    """Absolute link to the participant page, e.g. for the QR code."""
    return base_url.rstrip("/") + link_path(token)


def qr_svg(*, url: str) -> str:
    """An SVG QR code of ``url`` (black on white, with the standard quiet zone)."""
    import qrcode
    import qrcode.image.svg

    image = qrcode.make(
        url,
        image_factory=qrcode.image.svg.SvgPathFillImage,
        error_correction=qrcode.constants.ERROR_CORRECT_M,
        box_size=10,
        border=4,
    )
    buffer = io.BytesIO()
    image.save(buffer)
    return buffer.getvalue().decode("utf-8")


# ----------------------------------------------------------------------------- answers


def answers_of(*, db: Session, response_id: int) -> list[ItemAnswer]:
    """Stored answers of a response, in the order they were first given."""
    statement = (
        select(ItemAnswer).where(ItemAnswer.response_id == response_id).order_by(col(ItemAnswer.id))
    )
    return list(db.exec(statement))


def _check_token(response: QuestionnaireResponse, body_token: str | None) -> None:
    if body_token is not None and not secrets.compare_digest(body_token, response.token):
        raise TokenMismatchError(
            "the token in the body belongs to another questionnaire link than the URL's"
        )


@dataclass(frozen=True)
class SavedAnswer:
    """The stored answer after a save, and whether the request's value is the one kept."""

    answer: StoredAnswer
    kept: bool


@dataclass(frozen=True)
class StoredAnswer:
    """The row of an item's answer as the save left it (a plain value: building an ORM object
    for every answer's reply was a measurable part of the answer route's CPU)."""

    id: int
    response_id: int
    item_id: str
    value: int
    changes: int
    seq: int
    language: str | None


def _next_answer_seq(db: Session, response: QuestionnaireResponse) -> int:
    assert response.id is not None
    row = db.execute(_NEXT_ANSWER_SEQ, {"id": response.id}).one()
    seq, status = int(row[0]), str(row[1])
    if status != "open":  # submitted by another request since this one read the response
        raise QuestionnaireClosedError(
            "this questionnaire was already submitted; answers are final"
        )
    set_committed_value(response, "answer_seq", seq)  # the loaded copy says what the row says
    return seq


# Built once: the UPDATE that numbers an answer (and serialises a questionnaire's answers).
_NEXT_ANSWER_SEQ = text(
    "UPDATE questionnaire_response SET answer_seq = answer_seq + 1 WHERE id = :id "
    "RETURNING answer_seq, status"
)


def save_answer(
    *,
    db: Session,
    response: QuestionnaireResponse,
    item_id: str,
    value: int,
    elapsed_ms: int | None = None,
    body_token: str | None = None,
    client_id: str | None = None,
    client_seq: int | None = None,
    language: str | None = None,
) -> SavedAnswer:
    """Store (or change) one item's answer; the later one to arrive wins.

    ``client_id``/``client_seq`` name the page (device) and its own count of answers sent; a
    request older than the stored answer of the same page is not kept (``kept`` False).
    ``language`` is the language the item was shown in when it was answered (default: the
    response's current language); it changes with the value, as ``answered_at`` does.

    Raises
    ------
    TokenMismatchError, QuestionnaireClosedError, AnswerRejectedError
    """
    _check_token(response, body_token)
    if response.status != "open":
        raise QuestionnaireClosedError(
            "this questionnaire was already submitted; answers are final"
        )
    plan = plan_of(db=db, response=response)
    item = plan.item(item_id)
    if item is None:
        raise AnswerRejectedError(f"item {item_id!r} is not part of this questionnaire")
    try:
        check_value(value, points=plan.points)
    except ValueError as error:
        raise AnswerRejectedError(f"item {item_id!r}: {error}") from error
    if elapsed_ms is not None and elapsed_ms < 0:
        raise AnswerRejectedError("elapsed_ms must not be negative")
    if language is not None and language not in LANGUAGES:
        raise AnswerRejectedError(
            f"language {language!r} is not one of the questionnaire's ({', '.join(LANGUAGES)})"
        )
    assert response.id is not None
    seq = _next_answer_seq(db, response)
    stored = db.execute(
        _UPSERT_ANSWER,
        {
            "response_id": response.id,
            "instrument_id": item.instrument_id,
            "subscale_id": item.subscale,
            "item_id": item_id,
            "value": value,
            "answered_at": utcnow(),
            "elapsed_ms": elapsed_ms,
            "seq": seq,
            "client_id": client_id,
            "client_seq": client_seq,
            "language": language or response.language,
        },
    ).first()
    kept = stored is not None
    if stored is None:  # not kept: the stored answer stays as it is
        stored = db.execute(_STORED_ANSWER, {"response_id": response.id, "item_id": item_id}).one()
    _expire_loaded_answer(db, response.id, item_id)
    answer = StoredAnswer(
        id=int(stored.id),
        response_id=response.id,
        item_id=item_id,
        value=int(stored.value),
        changes=int(stored.changes),
        seq=int(stored.seq),
        language=stored.language,
    )
    return SavedAnswer(answer=answer, kept=kept or stored.value == value)


# One statement, built once, no ORM object: insert the answer, or change the stored one -
# unless this is a page's own late retry (its client_seq below the stored one of the same
# client_id). SQLite and PostgreSQL read it alike. Building the statement and an ORM object per
# answer was a good part of the answer route's CPU (the load benchmark of issue 23).
_UPSERT_ANSWER = text(
    """
    INSERT INTO item_answer (response_id, instrument_id, subscale_id, item_id, value,
                             answered_at, elapsed_ms, changes, seq, client_id, client_seq,
                             language)
    VALUES (:response_id, :instrument_id, :subscale_id, :item_id, :value,
            :answered_at, :elapsed_ms, 0, :seq, :client_id, :client_seq, :language)
    ON CONFLICT (response_id, item_id) DO UPDATE SET
        changes = item_answer.changes
            + CASE WHEN item_answer.value <> excluded.value THEN 1 ELSE 0 END,
        answered_at = CASE WHEN item_answer.value <> excluded.value
            THEN excluded.answered_at ELSE item_answer.answered_at END,
        elapsed_ms = CASE WHEN item_answer.value <> excluded.value
                          AND excluded.elapsed_ms IS NOT NULL
            THEN excluded.elapsed_ms ELSE item_answer.elapsed_ms END,
        language = CASE WHEN item_answer.value <> excluded.value
            THEN excluded.language ELSE item_answer.language END,
        value = excluded.value,
        seq = excluded.seq,
        client_id = excluded.client_id,
        client_seq = excluded.client_seq
    WHERE NOT (excluded.client_id IS NOT NULL AND excluded.client_seq IS NOT NULL
               AND item_answer.client_id = excluded.client_id
               AND item_answer.client_seq IS NOT NULL
               AND excluded.client_seq < item_answer.client_seq)
    RETURNING id, value, changes, seq, language
    """
).bindparams(bindparam("answered_at", type_=DateTime(timezone=True)))
_STORED_ANSWER = text(
    "SELECT id, value, changes, seq, language FROM item_answer "
    "WHERE response_id = :response_id AND item_id = :item_id"
)


def _expire_loaded_answer(db: Session, response_id: int, item_id: str) -> None:
    """An ORM copy of the row this session loaded before is stale after the upsert."""
    for loaded in list(db.identity_map.values()):
        if (
            isinstance(loaded, ItemAnswer)
            and loaded.response_id == response_id
            and loaded.item_id == item_id
        ):
            db.expire(loaded)


def submit(
    *, db: Session, response: QuestionnaireResponse, body_token: str | None = None
) -> QuestionnaireResponse:
    """Submit the questionnaire: every item must be answered. Final.

    Raises
    ------
    QuestionnaireClosedError
        If it was submitted before (nothing is changed then).
    AnswerRejectedError
        If items are unanswered.
    """
    _check_token(response, body_token)
    if response.status != "open":
        raise QuestionnaireClosedError("this questionnaire was already submitted")
    plan = plan_of(db=db, response=response)
    assert response.id is not None
    answered = {a.item_id for a in answers_of(db=db, response_id=response.id)}
    missing = [item.id for item in plan.items if item.id not in answered]
    if missing:
        raise AnswerRejectedError(f"unanswered item(s): {', '.join(missing)}")
    now = utcnow()
    if db.execute(_SUBMIT, {"id": response.id, "now": now}).rowcount != 1:  # type: ignore[attr-defined]
        raise QuestionnaireClosedError("this questionnaire was already submitted")
    set_committed_value(response, "status", ResponseStatus.SUBMITTED)
    set_committed_value(response, "submitted_at", now)
    session, participant = _context(db, response)
    if session.status == "questionnaire":
        session.status = SessionStatus.INTERVIEW
        db.add(session)
    audit.log(
        db,
        actor="participant",
        action="questionnaire.submit",
        about=session,
        details={"response_id": response.id, "answers": len(answered)},
    )
    db.flush()
    return response


# ----------------------------------------------------------------------------- results


@dataclass(frozen=True)
class ResponseSummary:
    """Progress, scores, timing and quality flags of one response (for the dashboard)."""

    response_id: int
    session_id: int
    status: str
    n_items: int
    n_answered: int
    scores: dict[str, float] | None
    page_timings: dict[str, PageTiming]
    page_flags: dict[str, QualityFlags]

    @property
    def flagged(self) -> bool:
        return any(f.straightlined or f.too_fast for f in self.page_flags.values())


def summarize(*, db: Session, response: QuestionnaireResponse) -> ResponseSummary:
    """Scores (when complete), per-page timing and flags of a response.

    Page timing uses the device clock (``elapsed_ms``): a page is taken to open when the
    previous page's last first-answer was given (the first page at 0), so time spent reading
    the instructions of a page counts towards its first item.
    """
    plan = plan_of(db=db, response=response)
    assert response.id is not None
    answers = answers_of(db=db, response_id=response.id)
    by_item = {a.item_id: a for a in answers}
    values = {a.item_id: a.value for a in answers}
    complete = all(item.id in values for item in plan.items)
    scores = (
        subscale_scores(answers=values, items=plan.items, points=plan.points) if complete else None
    )
    config = QualityConfig(fast_item_median_s=max(plan.min_seconds_per_item, 1e-6))
    timings: dict[str, PageTiming] = {}
    flags: dict[str, QualityFlags] = {}
    page_start_s = 0.0
    for page in plan.pages:
        events = [
            AnswerEvent(
                item_id=item.id,
                value=by_item[item.id].value,
                answered_at_s=(by_item[item.id].elapsed_ms or 0) / 1000.0,
            )
            for item in page.items
            if item.id in by_item and by_item[item.id].elapsed_ms is not None
        ]
        timing = page_timing(page_opened_at_s=page_start_s, events=events)
        timings[page.instrument.id] = timing
        page_values = {i.id: values[i.id] for i in page.items if i.id in values}
        flags[page.instrument.id] = quality_flags(
            final_answers=page_values, timing=timing, config=config
        )
        if events:
            page_start_s = max(page_start_s, max(e.answered_at_s for e in events))
    return ResponseSummary(
        response_id=response.id,
        session_id=response.session_id,
        status=response.status,
        n_items=len(plan.items),
        n_answered=sum(1 for item in plan.items if item.id in values),
        scores=scores,
        page_timings=timings,
        page_flags=flags,
    )


def answer_rows(*, db: Session, study_id: int) -> list[dict[str, Any]]:
    """Every item-level answer of a study, long format, for exports and ``subscale_alphas``.

    Columns: participant, participant_id, session_id, position, condition, instrument,
    subscale, item_id, value, reverse_keyed, points, elapsed_ms, changes, language (the one the
    item was shown in when answered), submitted.
    """
    statement = (
        select(ItemAnswer, QuestionnaireResponse, StudySession, Participant)
        .join(QuestionnaireResponse, col(QuestionnaireResponse.id) == ItemAnswer.response_id)
        .join(StudySession, col(StudySession.id) == QuestionnaireResponse.session_id)
        .join(Participant, col(Participant.id) == StudySession.participant_id)
        .where(Participant.study_id == study_id)
        .order_by(col(Participant.enrolment_index), col(StudySession.position), col(ItemAnswer.id))
    )
    from study_app.questionnaires.instruments import item_index

    items = item_index()
    rows = []
    points_cache: dict[int, int] = {}
    for answer, response, session, participant in db.exec(statement):
        if participant.study_id not in points_cache:
            points_cache[participant.study_id] = _protocol_for(
                db, participant
            ).questionnaire.scale_points
        item = items.get(answer.item_id)
        rows.append(
            {
                "participant": participant.code,
                "participant_id": participant.id,
                "session_id": session.id,
                "position": session.position,
                "condition": session.condition_label,
                "instrument": answer.instrument_id,
                "subscale": answer.subscale_id,
                "item_id": answer.item_id,
                "value": answer.value,
                "reverse_keyed": bool(item.reverse_keyed) if item else False,
                "points": points_cache[participant.study_id],
                "elapsed_ms": answer.elapsed_ms,
                "changes": answer.changes,
                "language": answer.language or response.language,
                "submitted": response.status == "submitted",
            }
        )
    return rows


# ----------------------------------------------------------------------------- interviews


def _clean_note(text: str) -> str:
    cleaned = text.strip()
    if not cleaned:
        raise InterviewNoteError("the note is empty")
    if len(cleaned) > MAX_NOTE_CHARS:
        raise InterviewNoteError(f"the note is longer than {MAX_NOTE_CHARS} characters")
    return cleaned


def _upsert_note(
    *,
    db: Session,
    participant: Participant,
    session_id: int | None,
    kind: str,
    text: str,
    author: str,
) -> InterviewNote:
    cleaned = _clean_note(text)
    assert participant.id is not None
    statement = select(InterviewNote).where(
        InterviewNote.participant_id == participant.id, InterviewNote.kind == kind
    )
    if session_id is not None:
        statement = statement.where(InterviewNote.session_id == session_id)
    note = db.exec(statement).first()
    action = "interview.update" if note else "interview.create"
    if note is None:
        note = InterviewNote(
            participant_id=participant.id,
            session_id=session_id,
            kind=kind,
            text=cleaned,
            author=author,
        )
    else:
        note.text = cleaned
        note.author = author  # the account that wrote it last
        note.updated_at = utcnow()
    db.add(note)
    db.flush()
    audit.log(
        db,
        actor=author,
        action=action,
        about=note,
        details={"kind": kind, "session_id": session_id, "chars": len(cleaned)},
    )
    return note


def save_session_note(*, db: Session, session_id: int, text: str, author: str) -> InterviewNote:
    """Write (or replace) the short interview note after one session; ``author`` is the
    logged-in account (the note's author and the audit event's actor)."""
    session = db.get(StudySession, session_id)
    if session is None:
        raise InterviewTargetNotFoundError(f"no study session with id {session_id}")
    participant = db.get(Participant, session.participant_id)
    if participant is None:
        raise InterviewNoteError(f"session {session_id} has no participant")
    return _upsert_note(
        db=db,
        participant=participant,
        session_id=session_id,
        kind="session",
        text=text,
        author=author,
    )


def save_final_interview(
    *, db: Session, participant_id: int, text: str, author: str
) -> InterviewNote:
    """Write (or replace) the final comparative interview of a participant (``author``: as
    `save_session_note`)."""
    participant = db.get(Participant, participant_id)
    if participant is None:
        raise InterviewTargetNotFoundError(f"no participant with id {participant_id}")
    return _upsert_note(
        db=db, participant=participant, session_id=None, kind="final", text=text, author=author
    )


def notes_of(*, db: Session, participant_id: int) -> list[InterviewNote]:
    """A participant's interview notes: session notes by session, then the final one."""
    statement = (
        select(InterviewNote)
        .where(InterviewNote.participant_id == participant_id)
        .order_by(
            col(InterviewNote.kind).desc(), col(InterviewNote.session_id), col(InterviewNote.id)
        )
    )
    return list(db.exec(statement))


def note_rows(*, db: Session, study_id: int) -> list[dict[str, Any]]:
    """Every interview note of a study, for exports."""
    statement = (
        select(InterviewNote, Participant)
        .join(Participant, col(Participant.id) == InterviewNote.participant_id)
        .where(Participant.study_id == study_id)
        .order_by(col(Participant.enrolment_index), col(InterviewNote.id))
    )
    rows = []
    for note, participant in db.exec(statement):
        session = db.get(StudySession, note.session_id) if note.session_id else None
        rows.append(
            {
                "participant": participant.code,
                "participant_id": participant.id,
                "kind": note.kind,
                "session_id": note.session_id,
                "position": session.position if session else None,
                "condition": session.condition_label if session else None,
                "text": note.text,
                "author": note.author,
                "created_at": note.created_at.isoformat(),
                "updated_at": note.updated_at.isoformat(),
            }
        )
    return rows

"""The experimenter's dashboard: server-rendered pages and their form posts.

Pages read through the same builders as the JSON API (``participants.overview``,
``sessions.session_state``) and their forms post to the routes below, which call the same
services and state-machine steps, then redirect back (post/redirect/get) with a flash message.
Every form carries the session's CSRF token; analysts see no buttons that change data, and
their posts are refused like the API's.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Annotated, Any

from fastapi import APIRouter, Form, HTTPException, Query, Request
from fastapi.responses import HTMLResponse, RedirectResponse
from sqlmodel import col, select

from study_app.api._render import flash, keep_form, render
from study_app.api.auth import PageExperimenter, PageUser, is_blind
from study_app.api.deps import DbDep, StudyDep
from study_app.api.errors import HANDLED, detail_of
from study_app.api.live import last_task
from study_app.api.participants import (
    AuditFilterDep,
    audit_rows,
    overview,
    participant_out,
)
from study_app.api.sessions import (
    RobotDep,
    base_url_of,
    flag_out,
    session_state,
    tablet_warning,
)
from study_app.models import OBSERVATION_PATTERNS, CrossingMetrics, Participant, StudySession
from study_app.services import audit, flags, participants
from study_app.services import observations as observation_service
from study_app.services import questionnaire as questionnaires
from study_app.services.sessions import facts as session_facts
from study_app.services.sessions import runner
from study_app.services.sessions.steps import step_named
from study_app.services.studies import design_of, protocol_of
from study_app.statuses import Role

router = APIRouter(include_in_schema=False)
logger = logging.getLogger(__name__)


def _back(path: str) -> RedirectResponse:
    return RedirectResponse(path, status_code=303)


def _form_step(
    request: Request,
    *,
    back: str,
    step: Callable[[], Any],
    success: str | None = None,
) -> RedirectResponse:
    """Run a step for a form post; its refusal becomes an error message on the page (the same
    sentence the JSON API answers, from the same error mapping)."""
    try:
        step()
    except HANDLED as exc:
        flash(request, detail_of(exc), kind="error")
        return _back(back)
    if success:
        flash(request, success, kind="ok")
    return _back(back)


@router.get("/favicon.ico")
def favicon() -> RedirectResponse:
    """Browsers ask for /favicon.ico on every page without a link tag (the tablet's too)."""
    return RedirectResponse("/static/favicon.svg", status_code=301)


# ----------------------------------------------------------------------------- overview


@router.get("/", response_class=HTMLResponse)
def overview_page(
    request: Request, db: DbDep, study: StudyDep, link: RobotDep, user: PageUser
) -> HTMLResponse:
    """Counts, order balance, flags and the latest audit events."""
    data = overview(db, study, link=link, blind=is_blind(request), audit_limit=15)
    running = None
    if data.running_session_id is not None:
        session = db.get(StudySession, data.running_session_id)
        if session is not None:
            running = {
                "id": session.id,
                "position": session.position,
                "code": participants.get_participant(
                    db=db, participant_id=session.participant_id
                ).code,
            }
    return render(
        request,
        "overview.html",
        {
            "nav": "overview",
            "data": data,
            "running": running,
        },
    )


AUDIT_PAGE_SIZE = 100


@router.get("/audit", response_class=HTMLResponse)
def audit_page(
    request: Request,
    db: DbDep,
    study: StudyDep,
    user: PageUser,
    where: AuditFilterDep,
    page: Annotated[int, Query(ge=1)] = 1,
) -> HTMLResponse:
    """The audit log, newest first, filtered by participant, actor and action, page by page."""
    from urllib.parse import urlencode

    assert study.id is not None
    offset = (page - 1) * AUDIT_PAGE_SIZE
    events, total = audit.search(
        db=db, study_id=study.id, where=where, limit=AUDIT_PAGE_SIZE, offset=offset
    )
    actions, actors = audit.actions_and_actors(db=db, study_id=study.id)
    query = urlencode(
        {
            k: v
            for k, v in (
                ("participant", where.participant),
                ("actor", where.actor),
                ("action", where.action),
            )
            if v
        }
    )
    return render(
        request,
        "audit.html",
        {
            "nav": "audit",
            "events": audit_rows(db, events, blind=is_blind(request)),
            "where": where,
            "actions": actions,
            "families": sorted({a.split(".")[0] + "." for a in actions if "." in a}),
            "actors": actors,
            "total": total,
            "page": page,
            "first": offset + 1,
            "last": offset + len(events),
            "query": query,
        },
    )


# ----------------------------------------------------------------------------- participants


@router.get("/participants", response_class=HTMLResponse)
def participants_page(request: Request, db: DbDep, study: StudyDep, user: PageUser) -> HTMLResponse:
    """Every participant, and the enrolment form."""
    assert study.id is not None
    blind = is_blind(request)
    everyone = participants.list_participants(db=db, study_id=study.id)
    rows = [participant_out(db, p, blind=blind) for p in everyone]
    versions = [p.consent_version for p in everyone if p.consent_version]
    return render(
        request,
        "participants.html",
        {
            "nav": "participants",
            "rows": rows,
            "suggested_code": participants.suggest_code([p.code for p in everyone]),
            "consent_version": versions[-1] if versions else "",
        },
    )


@router.post("/participants/enrol")
def enrol_form(
    request: Request,
    db: DbDep,
    study: StudyDep,
    user: PageExperimenter,
    code: Annotated[str, Form(max_length=40)],
    age: Annotated[str, Form(max_length=3)] = "",
    gender: Annotated[str, Form(max_length=40)] = "",
    consent: Annotated[str, Form(max_length=10)] = "",
    consent_version: Annotated[str, Form(max_length=40)] = "",
) -> RedirectResponse:
    """Enrol from the form (consent given, with the consent text's version); the participant's
    page shows their order. A refused form comes back with what was typed."""
    typed = {"code": code, "age": age, "gender": gender, "consent_version": consent_version}

    def refuse(message: str) -> RedirectResponse:
        db.rollback()
        flash(request, message, kind="error")
        keep_form(request, "enrol", typed)
        return _back("/participants#enrol")

    try:
        age_value = int(age) if age.strip() else None
    except ValueError:
        return refuse(f"Age: {age!r} is not a whole number of years.")
    if not consent:
        return refuse("Tick that the participant signed the consent form before enrolling them.")
    if not consent_version.strip():
        return refuse("Write the version of the consent text the participant signed.")
    try:
        participant = participants.enrol(
            db=db,
            study=study,
            code=code,
            age=age_value,
            gender=gender,
            consent_version=consent_version,
            actor=user.username,
        )
    except participants.ParticipantError as exc:
        return refuse(str(exc))
    db.commit()
    if is_blind(request):
        order = f"order {participant.order_index + 1}"
    else:
        order = " → ".join(participant.condition_order)
    flash(request, f"{participant.code} enrolled: {order}.", kind="ok")
    return _back(f"/participants/{participant.id}")


def _participant_or_404(db: DbDep, study: StudyDep, participant_id: int) -> Participant:
    participant = db.get(Participant, participant_id)
    if participant is None or participant.study_id != study.id:
        raise HTTPException(status_code=404, detail=f"no participant with id {participant_id}")
    return participant


@router.get("/participants/{participant_id}", response_class=HTMLResponse)
def participant_page(
    participant_id: int,
    request: Request,
    db: DbDep,
    study: StudyDep,
    link: RobotDep,
    user: PageUser,
) -> HTMLResponse:
    """A participant: their order, sessions, notes, exclusion and the final interview."""
    participant = _participant_or_404(db, study, participant_id)
    blind = is_blind(request)
    info = participant_out(db, participant, blind=blind)
    states = [
        session_state(db=db, session=s, link=link, blind=blind, base_url=base_url_of(request))
        for s in participants.sessions_of(db=db, participant_id=participant_id)
    ]
    notes = questionnaires.notes_of(db=db, participant_id=participant_id)
    protocol = protocol_of(study)
    all_done = all(s.status == "completed" for s in states)
    return render(
        request,
        "participant.html",
        {
            "nav": "participants",
            "p": info,
            "states": states,
            "notes": notes,
            "all_done": all_done,
            "final_question": protocol.interviews.final,
            "n_orders": len(design_of(study).orders),
        },
    )


@router.post("/participants/{participant_id}/exclude")
def exclude_form(
    participant_id: int,
    request: Request,
    db: DbDep,
    study: StudyDep,
    link: RobotDep,
    user: PageExperimenter,
    reason: Annotated[str, Form(max_length=500)] = "",
) -> RedirectResponse:
    """Exclude with a reason."""
    _participant_or_404(db, study, participant_id)
    back = f"/participants/{participant_id}"
    if not reason.strip():
        flash(request, "an exclusion needs a reason (reported with the results)", kind="error")
        return _back(back)
    return _form_step(
        request,
        back=back,
        success="Participant excluded; the next participant enrolled takes over their order.",
        step=lambda: runner.committed(
            db=db,
            link=link,
            session_id=None,
            work=lambda: runner.exclude_participant(
                db=db, link=link, participant_id=participant_id, reason=reason, actor=user.username
            ),
        ),
    )


@router.post("/participants/{participant_id}/withdraw")
def withdraw_form(
    participant_id: int,
    request: Request,
    db: DbDep,
    study: StudyDep,
    link: RobotDep,
    user: PageExperimenter,
    data: Annotated[str, Form(max_length=10)] = "",
    reason: Annotated[str, Form(max_length=500)] = "",
) -> RedirectResponse:
    """The participant withdraws; their data is kept or deleted as they chose."""
    _participant_or_404(db, study, participant_id)
    back = f"/participants/{participant_id}"
    if data not in ("keep", "delete"):
        flash(request, "Choose whether the participant's data is kept or deleted.", kind="error")
        return _back(back)
    return _form_step(
        request,
        back=back,
        success="Participant withdrawn"
        + ("; their data is kept." if data == "keep" else "; their data is deleted.")
        + " The next participant enrolled takes over their order.",
        step=lambda: runner.committed(
            db=db,
            link=link,
            session_id=None,
            work=lambda: runner.withdraw_participant(
                db=db,
                link=link,
                participant_id=participant_id,
                keep_data=data == "keep",
                reason=reason,
                actor=user.username,
            ),
        ),
    )


@router.post("/participants/{participant_id}/delete")
def delete_form(
    participant_id: int,
    request: Request,
    db: DbDep,
    study: StudyDep,
    link: RobotDep,
    user: PageExperimenter,
    confirm_code: Annotated[str, Form(max_length=40)] = "",
) -> RedirectResponse:
    """Delete a participant and all their data (type their code to confirm)."""
    participant = _participant_or_404(db, study, participant_id)
    back = f"/participants/{participant_id}"
    if confirm_code.strip() != participant.code:
        flash(request, f"Type the code {participant.code} to confirm the deletion.", kind="error")
        return _back(back)
    code = participant.code
    response = _form_step(
        request,
        back=back,
        success=f"Participant {code} and all their data deleted.",
        step=lambda: runner.committed(
            db=db,
            link=link,
            session_id=None,
            work=lambda: runner.delete_participant(
                db=db, link=link, participant_id=participant_id, actor=user.username
            ),
        ),
    )
    if db.get(Participant, participant_id) is None:
        return _back("/participants")
    return response


@router.get("/sessions/{session_id}/answers", response_class=HTMLResponse)
def answers_page(
    session_id: int, request: Request, db: DbDep, link: RobotDep, user: PageUser
) -> HTMLResponse:
    """The session's questionnaire answers: item texts, values, times, changes, page flags."""
    from study_app.services.answers import answers_view

    context = _session_context(request, db, link, session_id)
    context["answers"] = answers_view(db=db, session_id=session_id)
    return render(request, "answers.html", context)


@router.post("/participants/{participant_id}/complete")
def complete_form(
    participant_id: int,
    request: Request,
    db: DbDep,
    study: StudyDep,
    link: RobotDep,
    user: PageExperimenter,
    final_interview: Annotated[str, Form(max_length=20_000)] = "",
) -> RedirectResponse:
    """Save the final interview and mark the participant completed."""
    _participant_or_404(db, study, participant_id)

    return _form_step(
        request,
        back=f"/participants/{participant_id}",
        success="Final interview saved; the participant has completed the study.",
        step=lambda: runner.committed(
            db=db,
            link=link,
            session_id=None,
            work=lambda: runner.complete_participant(
                db=db,
                participant_id=participant_id,
                actor=user.username,
                final_interview=final_interview,
            ),
        ),
    )


# ----------------------------------------------------------------------------- sessions


def _session_context(
    request: Request, db: DbDep, link: RobotDep, session_id: int
) -> dict[str, Any]:
    session = db.get(StudySession, session_id)
    if session is None:
        raise HTTPException(status_code=404, detail=f"no study session with id {session_id}")
    participant = db.get(Participant, session.participant_id)
    assert participant is not None
    study_protocol = None
    from study_app.models import Study

    study = db.get(Study, participant.study_id)
    if study is not None:
        study_protocol = protocol_of(study)
    state = session_state(
        db=db,
        session=session,
        link=link,
        blind=is_blind(request),
        base_url=base_url_of(request),
    )
    tasks_by_number = {}
    if study_protocol is not None:
        tasks_by_number = {t.number: t for t in study_protocol.session.tasks}
    return {
        "nav": "participants",
        "s": state,
        "tablet_warning": tablet_warning(request),
        "protocol_tasks": tasks_by_number,
        "interview_question": study_protocol.interviews.after_session if study_protocol else "",
    }


@router.get("/sessions/{session_id}", response_class=HTMLResponse)
def session_page(
    session_id: int, request: Request, db: DbDep, link: RobotDep, user: PageUser
) -> HTMLResponse:
    """Run a session step by step, with the live view beside the steps."""
    return render(request, "session.html", _session_context(request, db, link, session_id))


@router.get("/sessions/{session_id}/panel", response_class=HTMLResponse)
def session_panel(
    session_id: int, request: Request, db: DbDep, link: RobotDep, user: PageUser
) -> HTMLResponse:
    """The step panel alone (the page's script swaps it in when the state changes)."""
    return render(request, "_session_panel.html", _session_context(request, db, link, session_id))


@router.post("/sessions/{session_id}/action/{name}")
def session_action(
    session_id: int,
    name: str,
    request: Request,
    db: DbDep,
    link: RobotDep,
    user: PageExperimenter,
    task: Annotated[int, Form()] = 0,
    reason: Annotated[str, Form(max_length=500)] = "",
    note: Annotated[str, Form(max_length=20_000)] = "",
) -> RedirectResponse:
    """One step of the session from its page's buttons (the step's name from the table)."""
    back = f"/sessions/{session_id}"
    step = step_named(name)
    if step is None or step.api_path is None:
        raise HTTPException(status_code=404, detail=f"no session step {name!r}")
    if db.get(StudySession, session_id) is None:
        raise HTTPException(status_code=404, detail=f"no study session with id {session_id}")
    inputs = runner.StepInputs(reason=reason, note=note)
    response = _form_step(
        request,
        back=back,
        success=step.done_message,
        step=lambda: runner.committed(
            db=db,
            link=link,
            session_id=session_id,
            work=lambda: runner.run_step(
                db=db,
                link=link,
                step=step.name,
                session_id=session_id,
                task_number=task or None,
                actor=user.username,
                inputs=inputs,
            ),
        ),
    )
    if step.name == "finish_session":
        session = db.get(StudySession, session_id)
        if session is not None and session.status == "completed":
            later = [
                s
                for s in participants.sessions_of(db=db, participant_id=session.participant_id)
                if s.status == "pending"
            ]
            target = (
                f"/sessions/{later[0].id}" if later else f"/participants/{session.participant_id}"
            )
            return _back(target)
    return response


# ----------------------------------------------------------------------------- accounts


def _require_admin(user: Any) -> None:
    if not getattr(user, "is_admin", False):
        raise HTTPException(
            status_code=403,
            detail="Only an admin manages the accounts; ask the study's admin "
            "(`study-app user add NAME --admin` makes one).",
        )


@router.get("/accounts", response_class=HTMLResponse)
def accounts_page(request: Request, db: DbDep, user: PageUser) -> HTMLResponse:
    """Every account: add, reset a password, change the role, deactivate (admins only)."""
    from study_app.services import accounts as account_service

    _require_admin(user)
    users = account_service.list_users(db=db)
    return render(
        request,
        "accounts.html",
        {"nav": "accounts", "users": users, "roles": [r.value for r in Role]},
    )


@router.post("/accounts/{action}")
def account_form(
    action: str,
    request: Request,
    db: DbDep,
    user: PageExperimenter,
    username: Annotated[str, Form(max_length=80)],
    password: Annotated[str, Form(max_length=200)] = "",
    role: Annotated[str, Form(max_length=20)] = "experimenter",
    admin: Annotated[str, Form(max_length=5)] = "",
) -> RedirectResponse:
    """Add an account, reset its password, change its role or admin right, (de)activate it."""
    from study_app.services import account_admin
    from study_app.services import accounts as account_service

    _require_admin(user)
    actor = user.username

    def add() -> str:
        created = account_service.create_user(
            db=db, username=username, password=password, role=role, actor=actor
        )
        if admin:
            created.is_admin = True
            db.add(created)
        return f"Account {created.username} added as {created.role}."

    def reset() -> str:
        account_service.set_password(db=db, username=username, password=password, actor=actor)
        return f"Password of {username} reset; their open logins are ended."

    def change_role() -> str:
        account_admin.set_role(db=db, username=username, role=role, actor=actor)
        account_admin.set_admin(db=db, username=username, admin=bool(admin), actor=actor)
        return f"{username} is now {role}{' and admin' if admin else ''}."

    def deactivate() -> str:
        account_admin.check_can_deactivate(db=db, username=username)
        account_service.set_active(db=db, username=username, active=False, actor=actor)
        return f"{username} deactivated: they cannot log in."

    def activate() -> str:
        account_service.set_active(db=db, username=username, active=True, actor=actor)
        return f"{username} can log in again."

    actions: dict[str, Callable[[], str]] = {
        "add": add,
        "reset": reset,
        "role": change_role,
        "deactivate": deactivate,
        "activate": activate,
    }
    if action not in actions:
        raise HTTPException(status_code=404, detail=f"no account action {action!r}")
    try:
        message = actions[action]()
    except account_service.AccountError as exc:
        db.rollback()
        flash(request, str(exc), kind="error")
        if action == "add":
            keep_form(request, "account", {"username": username, "role": role})
        return _back("/accounts")
    db.commit()
    flash(request, message, kind="ok")
    return _back("/accounts")


# ----------------------------------------------------------------------------- flags


def _local(path: str, fallback: str = "/") -> str:
    """Only paths of this site as redirect targets."""
    return path if path.startswith("/") and not path.startswith("//") else fallback


@router.post("/flags/resolve")
def resolve_flag_form(
    request: Request,
    db: DbDep,
    user: PageExperimenter,
    key: Annotated[str, Form(max_length=120)],
    note: Annotated[str, Form(max_length=1000)] = "",
    back: Annotated[str, Form(max_length=200)] = "/",
) -> RedirectResponse:
    """Resolve a flag with a note (the data stays; the note says why)."""

    def work() -> Any:
        result = flags.resolve(db=db, key=key, note=note, actor=user.username)
        db.commit()
        return result

    return _form_step(request, back=_local(back), step=work, success="Flag resolved.")


@router.post("/flags/reopen")
def reopen_flag_form(
    request: Request,
    db: DbDep,
    user: PageExperimenter,
    key: Annotated[str, Form(max_length=120)],
    back: Annotated[str, Form(max_length=200)] = "/",
) -> RedirectResponse:
    """Open a resolved flag again."""

    def work() -> Any:
        result = flags.reopen(db=db, key=key, actor=user.username)
        db.commit()
        return result

    return _form_step(request, back=_local(back), step=work, success="Flag open again.")


# ----------------------------------------------------------------------------- live view


@router.get("/live", response_class=HTMLResponse)
def live_page(
    request: Request, db: DbDep, study: StudyDep, link: RobotDep, user: PageUser
) -> HTMLResponse:
    """The store top-down, live, and the replay of the last task's crossing."""
    assert study.id is not None
    last = last_task(db, study.id)
    metrics = None
    if last.task_id is not None and not is_blind(request):
        row = db.exec(
            select(CrossingMetrics).where(CrossingMetrics.task_id == last.task_id)
        ).first()
        metrics = row.metrics if row else None
    running = session_facts.running_session(db=db, study_id=study.id)
    return render(
        request,
        "live.html",
        {"nav": "live", "last": last, "metrics": metrics, "running": running},
    )


# ----------------------------------------------------------------------------- observations


@router.get("/observations", response_class=HTMLResponse)
def observations_page(request: Request, db: DbDep, study: StudyDep, user: PageUser) -> HTMLResponse:
    """Code human-human crossings; the paper's Table 1 for what is coded."""
    assert study.id is not None
    rows = observation_service.list_observations(db=db, study_id=study.id)
    table = observation_service.table1(rows)
    last_pair = rows[-1].pair if rows else ""
    last_crossing = rows[-1].crossing_number if rows else 1
    return render(
        request,
        "observations.html",
        {
            "nav": "observations",
            "rows": list(reversed(rows)),
            "table": table,
            "patterns": [(p, observation_service.PATTERN_LABELS[p]) for p in OBSERVATION_PATTERNS],
            "paper": observation_service.PAPER_TABLE1,
            "pattern_labels": observation_service.PATTERN_LABELS,
            "last_pair": last_pair,
            "last_crossing": last_crossing,
        },
    )


@router.post("/observations")
def observation_form(
    request: Request,
    db: DbDep,
    study: StudyDep,
    user: PageExperimenter,
    pair: Annotated[str, Form(max_length=40)],
    crossing_number: Annotated[int, Form(ge=1)] = 1,
    clerk_pattern: Annotated[str, Form()] = "",
    customer_pattern: Annotated[str, Form()] = "",
    note: Annotated[str, Form(max_length=1000)] = "",
) -> RedirectResponse:
    """Code one crossing: the clerk's and/or the customer's pattern."""
    assert study.id is not None
    coded = [(r, p) for r, p in (("clerk", clerk_pattern), ("customer", customer_pattern)) if p]
    if not coded:
        flash(request, "choose the pattern of the clerk, the customer or both", kind="error")
        return _back("/observations")
    try:
        for role, pattern in coded:
            observation_service.record(
                db=db,
                study_id=study.id,
                pair=pair,
                role=role,
                pattern=pattern,
                crossing_number=crossing_number,
                note=note,
                observer=user.username,
            )
    except observation_service.ObservationError as exc:
        db.rollback()
        flash(request, str(exc), kind="error")
        return _back("/observations")
    db.commit()
    flash(request, f"Pair {pair.strip()}, crossing {crossing_number} coded.", kind="ok")
    return _back("/observations")


@router.post("/observations/{observation_id}/delete")
def observation_delete_form(
    observation_id: int, request: Request, db: DbDep, study: StudyDep, user: PageExperimenter
) -> RedirectResponse:
    """Remove a mistaken coding."""
    assert study.id is not None
    try:
        observation_service.delete(
            db=db, study_id=study.id, observation_id=observation_id, actor=user.username
        )
    except observation_service.ObservationError as exc:
        db.rollback()
        flash(request, str(exc), kind="error")
        return _back("/observations")
    db.commit()
    flash(request, "Coding removed.", kind="ok")
    return _back("/observations")


# ----------------------------------------------------------------------------- results


@router.get("/results", response_class=HTMLResponse)
def results_page(request: Request, db: DbDep, study: StudyDep, user: PageUser) -> HTMLResponse:
    """Scores per session so far, and links to the exports and the analysis report."""
    assert study.id is not None
    blind = is_blind(request)
    statement = (
        select(StudySession, Participant)
        .join(Participant, col(Participant.id) == StudySession.participant_id)
        .where(Participant.study_id == study.id)
        .order_by(col(Participant.enrolment_index), col(StudySession.position))
    )
    by_session: dict[int, list[Any]] = {}
    for flag in flags.flags_of_study(db=db, study_id=study.id):
        by_session.setdefault(flag.session_id, []).append(flag_out(flag, blind=blind))
    rows = []
    for session, participant in db.exec(statement):
        response = questionnaires.response_for_session(db=db, session_id=session.id or 0)
        scores = None
        if response is not None and response.status == "submitted":
            scores = questionnaires.summarize(db=db, response=response).scores
        rows.append(
            {
                "participant": participant,
                "session": session,
                "condition": None if blind else session.condition_label,
                "scores": scores,
                "flags": by_session.get(session.id or 0, []),
            }
        )
    score_names = sorted({k for r in rows if r["scores"] for k in r["scores"]})
    return render(
        request,
        "results.html",
        {"nav": "results", "rows": rows, "score_names": score_names},
    )


@router.get("/results/report", response_class=HTMLResponse)
def report_page(request: Request, db: DbDep, study: StudyDep, user: PageUser) -> HTMLResponse:
    """The analysis report (ANOVAs, figures, predictions) of the data collected so far."""
    assert study.id is not None
    if is_blind(request):
        return render(
            request,
            "report.html",
            {
                "nav": "results",
                "fragment": None,
                "error": "The analysis report shows the "
                "conditions; switch blind mode off to see it.",
            },
        )
    from analysis.report_cache import cached_report_html_fragment
    from study_app.services.dataset import load_study_dataset

    try:
        # Computed once per content of the data (answers, exclusions, protocol): a second view
        # of unchanged data is served from this worker's cache, any change makes a new report.
        fragment = cached_report_html_fragment(load_study_dataset(db=db, study_id=study.id))
        error = None
    except Exception as exc:  # too little data for an ANOVA, typically
        logger.info("no analysis report", exc_info=True)
        fragment = None
        error = f"No report yet: {exc}"
    return render(request, "report.html", {"nav": "results", "fragment": fragment, "error": error})

"""The participants' pages and their forms: enrol, exclude, withdraw, delete, complete."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Form, Request
from fastapi.responses import HTMLResponse, RedirectResponse

from study_app.api._render import flash, keep_form, render
from study_app.api.auth import PageExperimenter, PageUser, is_blind
from study_app.api.dashboard._forms import back, committed_step, participant_or_404
from study_app.api.deps import DbDep, StudyDep
from study_app.api.participants import participant_out, session_states
from study_app.api.sessions import RobotDep
from study_app.models import Participant
from study_app.services import participants
from study_app.services import questionnaire as questionnaires
from study_app.services.sessions import runner
from study_app.services.studies import design_of, protocol_of

router = APIRouter(include_in_schema=False)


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
            "suggested_code": participants.suggest_code(
                [p.code for p in everyone],
                also_used=participants.deleted_codes(db=db, study_id=study.id),
            ),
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
        return back("/participants#enrol")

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
        flash(request, f"{participant.code} enrolled.", kind="ok")
    else:
        order = " → ".join(participant.condition_order)
        flash(request, f"{participant.code} enrolled: {order}.", kind="ok")
    return back(f"/participants/{participant.id}")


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
    participant = participant_or_404(db, study, participant_id)
    blind = is_blind(request)
    info = participant_out(db, participant, blind=blind)
    states = session_states(request, db, link, participant_id)
    notes = questionnaires.notes_of(db=db, participant_id=participant_id)
    protocol = protocol_of(study)
    # Each position's latest attempt: an aborted session run again counts by its rerun.
    all_done = all(
        s.status == "completed"
        for s in participants.current_sessions_of(db=db, participant_id=participant_id)
    )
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
    participant_or_404(db, study, participant_id)
    to = f"/participants/{participant_id}"
    if not reason.strip():
        flash(request, "an exclusion needs a reason (reported with the results)", kind="error")
        return back(to)
    return committed_step(
        request,
        db=db,
        link=link,
        to=to,
        success="Participant excluded; the next participant enrolled takes over their order.",
        work=lambda: runner.exclude_participant(
            db=db, link=link, participant_id=participant_id, reason=reason, actor=user.username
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
    participant_or_404(db, study, participant_id)
    to = f"/participants/{participant_id}"
    if data not in ("keep", "delete"):
        flash(request, "Choose whether the participant's data is kept or deleted.", kind="error")
        return back(to)
    return committed_step(
        request,
        db=db,
        link=link,
        to=to,
        success="Participant withdrawn"
        + ("; their data is kept." if data == "keep" else "; their data is deleted.")
        + " The next participant enrolled takes over their order.",
        work=lambda: runner.withdraw_participant(
            db=db,
            link=link,
            participant_id=participant_id,
            keep_data=data == "keep",
            reason=reason,
            actor=user.username,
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
    participant = participant_or_404(db, study, participant_id)
    to = f"/participants/{participant_id}"
    if confirm_code.strip() != participant.code:
        flash(request, f"Type the code {participant.code} to confirm the deletion.", kind="error")
        return back(to)
    code = participant.code
    response = committed_step(
        request,
        db=db,
        link=link,
        to=to,
        success=f"Participant {code} and all their data deleted.",
        work=lambda: runner.delete_participant(
            db=db, link=link, participant_id=participant_id, actor=user.username
        ),
    )
    if db.get(Participant, participant_id) is None:
        return back("/participants")
    return response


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
    participant_or_404(db, study, participant_id)
    return committed_step(
        request,
        db=db,
        link=link,
        to=f"/participants/{participant_id}",
        success="Final interview saved; the participant has completed the study.",
        work=lambda: runner.complete_participant(
            db=db,
            participant_id=participant_id,
            actor=user.username,
            final_interview=final_interview,
        ),
    )

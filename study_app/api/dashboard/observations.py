"""Coding human-human crossings (the paper's observation study, Table 1): page and forms."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Form, Request
from fastapi.responses import HTMLResponse, RedirectResponse

from study_app.api._render import flash, render
from study_app.api.auth import PageExperimenter, PageUser
from study_app.api.dashboard._forms import back
from study_app.api.deps import DbDep, StudyDep
from study_app.models import OBSERVATION_PATTERNS
from study_app.services import observations as observation_service

router = APIRouter(include_in_schema=False)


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
        return back("/observations")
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
        return back("/observations")
    db.commit()
    flash(request, f"Pair {pair.strip()}, crossing {crossing_number} coded.", kind="ok")
    return back("/observations")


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
        return back("/observations")
    db.commit()
    flash(request, "Coding removed.", kind="ok")
    return back("/observations")

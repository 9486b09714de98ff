"""The results pages: scores per session so far, and the analysis report."""

from __future__ import annotations

import logging
from typing import Any

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse
from sqlmodel import col, select

from study_app.api import _blind
from study_app.api._render import render
from study_app.api.auth import PageUser, is_blind
from study_app.api.deps import DbDep, StudyDep
from study_app.api.sessions import flag_out
from study_app.models import Participant, StudySession
from study_app.services import flags
from study_app.services import questionnaire as questionnaires

router = APIRouter(include_in_schema=False)
logger = logging.getLogger(__name__)


@router.get("/results", response_class=HTMLResponse)
def results_page(request: Request, db: DbDep, study: StudyDep, user: PageUser) -> HTMLResponse:
    """Scores per session so far, and links to the exports and the analysis report."""
    assert study.id is not None
    blind = is_blind(request)
    statement = (
        select(StudySession, Participant)
        .join(Participant, col(Participant.id) == StudySession.participant_id)
        .where(Participant.study_id == study.id)
        .order_by(
            col(Participant.enrolment_index), col(StudySession.position), col(StudySession.attempt)
        )
    )
    by_session: dict[int, list[Any]] = {}
    terms = _blind.terms_if(db, blind)
    for flag in flags.flags_of_study(db=db, study_id=study.id):
        by_session.setdefault(flag.session_id, []).append(flag_out(flag, blind=blind, terms=terms))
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

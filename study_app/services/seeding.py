"""Participants with open questionnaire links, for load benchmarks and fault drills.

Never used by a study itself: it skips the robot (a session is put straight into the
questionnaire step, as if the robot had reported its tasks), which only a drill may do.
"""

from __future__ import annotations

from dataclasses import dataclass

from sqlmodel import Session

from study_app.services import participants
from study_app.services import questionnaire as questionnaire_service
from study_app.services.studies import current_study
from study_app.statuses import SessionStatus


@dataclass(frozen=True)
class OpenLink:
    """A participant's questionnaire link and the items it asks."""

    token: str
    response_id: int
    item_ids: tuple[str, ...]


def open_questionnaire_links(*, db: Session, n: int, code_prefix: str) -> list[OpenLink]:
    """``n`` new participants (codes ``<prefix>0001`` ...), each with its first session's link.

    The caller commits; the study must be loaded already.
    """
    study = current_study(db=db)
    if study is None:
        raise LookupError("no study in this database: run `study-app db init` first")
    links = []
    for k in range(n):
        participant = participants.enrol(db=db, study=study, code=f"{code_prefix}{k + 1:04d}")
        first = participants.sessions_of(db=db, participant_id=participant.id or 0)[0]
        first.status = SessionStatus.QUESTIONNAIRE
        db.add(first)
        db.flush()
        response = questionnaire_service.create_link(db=db, session_id=first.id or 0, seed=k)
        plan = questionnaire_service.plan_of(db=db, response=response)
        assert response.id is not None
        links.append(OpenLink(response.token, response.id, tuple(i.id for i in plan.items)))
    return links

"""Helpers for the questionnaire API tests: enrolled participants with questionnaire links."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import pytest
from sqlmodel import Session

from study_app.db import make_engine
from study_app.services import participants
from study_app.services import questionnaire as service
from study_app.services.studies import current_study
from study_app.settings import Settings
from study_app.statuses import SessionStatus


@dataclass(frozen=True)
class Link:
    participant_id: int
    session_id: int
    token: str


def make_links(database_url: str, codes: list[str]) -> list[Link]:
    """Enrol ``codes`` and make the questionnaire link of each one's first session."""
    engine = make_engine(database_url)
    links = []
    with Session(engine) as db:
        study = current_study(db=db)
        assert study is not None
        for code in codes:
            participant = participants.enrol(db=db, study=study, code=code)
            assert participant.id is not None
            session = participants.sessions_of(db=db, participant_id=participant.id)[0]
            assert session.id is not None
            # The link exists only once the session's tasks are done (the state machine); these
            # tests are about the questionnaire, so the session starts there.
            session.status = SessionStatus.QUESTIONNAIRE
            response = service.create_link(db=db, session_id=session.id, seed=1234)
            links.append(Link(participant.id, session.id, response.token))
        db.commit()
    engine.dispose()
    return links


@pytest.fixture
def links(app_settings: Settings) -> list[Link]:
    """Two participants (P01, P02) with a link to their first session's questionnaire."""
    return make_links(app_settings.database_url, ["P01", "P02"])


@pytest.fixture
def app_db(app_settings: Settings) -> Iterator[Session]:
    """A session on the app's database, to look at what the requests stored."""
    engine = make_engine(app_settings.database_url)
    with Session(engine) as session:
        yield session
    engine.dispose()


STAFF_PASSWORD = "correct horse battery"


def add_user(database_url: str, username: str, role: str) -> None:
    from study_app.services import accounts

    engine = make_engine(database_url)
    with Session(engine) as db:
        accounts.create_user(db=db, username=username, password=STAFF_PASSWORD, role=role)
        db.commit()
    engine.dispose()


def log_in(client: Any, username: str) -> None:
    """Log ``client`` in; its later requests carry the session cookie and the CSRF header."""
    response = client.post(
        "/api/auth/login", json={"username": username, "password": STAFF_PASSWORD}
    )
    assert response.status_code == 200, response.text
    client.headers["X-CSRF-Token"] = response.json()["csrf_token"]


@pytest.fixture
def experimenter(client: Any, app_settings: Settings) -> Any:
    """``client`` logged in as experimenter 'exp' (an analyst 'ana' exists too)."""
    add_user(app_settings.database_url, "exp", "experimenter")
    add_user(app_settings.database_url, "ana", "analyst")
    log_in(client, "exp")
    return client

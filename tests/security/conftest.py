"""Security test helpers: a logged-in experimenter on SQLite and PostgreSQL, a running session."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
from sqlmodel import Session

from study_app.db import make_engine
from study_app.protocol import load_protocol
from study_app.services.studies import ensure_study
from study_app.settings import DEFAULT_PROTOCOL_PATH, Settings
from tests.dashboard.conftest import add_user, fast_robot, login

SECRET = "security-tests-secret-0123456789"


def prepared_settings(database_url: str, **changes: Any) -> Settings:
    """Settings of an app on ``database_url`` with the paper's study and users alice/bob."""
    engine = make_engine(database_url)
    with Session(engine) as db:
        ensure_study(db=db, loaded=load_protocol(DEFAULT_PROTOCOL_PATH))
        db.commit()
    engine.dispose()
    add_user(database_url, "alice", "experimenter")
    add_user(database_url, "bob", "analyst")
    return Settings(database_url=database_url, secret_key=SECRET, **changes)


@pytest.fixture
def secured(database_url: str) -> Iterator[tuple[Any, dict[str, str], str]]:
    """(client logged in as alice, her CSRF headers, the database URL), on both databases."""
    from fastapi.testclient import TestClient

    from study_app.app import create_app

    settings = prepared_settings(database_url)
    with TestClient(create_app(settings, robot_client=fast_robot())) as client:
        yield client, login(client, "alice"), database_url


@pytest.fixture
def sqlite_secured(sqlite_url: str) -> Iterator[tuple[Any, dict[str, str], str]]:
    """Like ``secured``, on SQLite only (tests that are not about the database)."""
    from fastapi.testclient import TestClient

    from study_app.app import create_app

    settings = prepared_settings(sqlite_url)
    with TestClient(create_app(settings, robot_client=fast_robot())) as client:
        yield client, login(client, "alice"), sqlite_url

"""Shared fixtures: databases built by the migrations, on SQLite and PostgreSQL, and the app.

Every database test gets a fresh database. SQLite databases are copies of one file migrated once
per test run; PostgreSQL databases are created per test on the server named by
``STUDY_APP_TEST_POSTGRES_URL`` (``.ci/run`` and ``scripts/start-postgres.sh`` start one). In CI a
missing PostgreSQL server is an error, not a skip.
"""

from __future__ import annotations

import os
import shutil
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy import create_engine, text
from sqlalchemy.engine import make_url
from sqlmodel import Session

from study_app.db import make_engine
from study_app.migrate import upgrade
from study_app.protocol import load_protocol
from study_app.services.studies import ensure_study
from study_app.settings import DEFAULT_PROTOCOL_PATH, Settings

POSTGRES_ENV = "STUDY_APP_TEST_POSTGRES_URL"
# Starlette's TestClient calls itself "testserver"; the app answers to that name only when
# allowed, as here (a deployment that does not list it refuses it like any unknown host).
os.environ.setdefault("STUDY_APP_ALLOWED_HOSTS", '["testserver"]')


@pytest.fixture(scope="session")
def migrated_sqlite_template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One SQLite file migrated to head; tests get copies of it."""
    path = tmp_path_factory.mktemp("template") / "template.db"
    upgrade(f"sqlite:///{path}")
    return path


def _fresh_sqlite(template: Path, directory: Path) -> str:
    path = directory / f"study-{uuid.uuid4().hex[:8]}.db"
    shutil.copyfile(template, path)
    return f"sqlite:///{path}"


@pytest.fixture
def sqlite_url(migrated_sqlite_template: Path, tmp_path: Path) -> str:
    """A fresh, migrated SQLite database."""
    return _fresh_sqlite(migrated_sqlite_template, tmp_path)


@pytest.fixture
def postgres_url() -> Iterator[str]:
    """A fresh, migrated PostgreSQL database, dropped after the test."""
    admin_url = os.environ.get(POSTGRES_ENV)
    if not admin_url:
        if os.environ.get("CI"):
            pytest.fail(f"{POSTGRES_ENV} is not set; .ci/run must start PostgreSQL")
        pytest.skip(f"{POSTGRES_ENV} not set (run scripts/start-postgres.sh)")
    name = f"study_test_{uuid.uuid4().hex[:12]}"
    admin = create_engine(admin_url, isolation_level="AUTOCOMMIT")
    with admin.connect() as connection:
        connection.execute(text(f'CREATE DATABASE "{name}"'))
    url = make_url(admin_url).set(database=name).render_as_string(hide_password=False)
    try:
        upgrade(url)
        yield url
    finally:
        with admin.connect() as connection:
            connection.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
        admin.dispose()


@pytest.fixture(params=["sqlite", "postgresql"])
def database_url(request: pytest.FixtureRequest) -> str:
    """Each test using it runs twice: on SQLite and on PostgreSQL."""
    fixture = "sqlite_url" if request.param == "sqlite" else "postgres_url"
    url: str = request.getfixturevalue(fixture)
    return url


def _session_with_paper_study(url: str) -> Iterator[Session]:
    engine = make_engine(url)
    with Session(engine) as session:
        ensure_study(db=session, loaded=load_protocol(DEFAULT_PROTOCOL_PATH))
        session.commit()
        yield session
    engine.dispose()


@pytest.fixture
def db(database_url: str) -> Iterator[Session]:
    """A session on a fresh database (SQLite and PostgreSQL) with the paper's study loaded."""
    yield from _session_with_paper_study(database_url)


@pytest.fixture
def sqlite_db(sqlite_url: str) -> Iterator[Session]:
    """Like ``db`` but on SQLite only, for tests that are not about the database."""
    yield from _session_with_paper_study(sqlite_url)


@pytest.fixture
def app_settings(sqlite_url: str) -> Settings:
    """Settings of an app on a fresh SQLite database with the paper's study loaded."""
    for _session in _session_with_paper_study(sqlite_url):
        pass
    return Settings(database_url=sqlite_url, secret_key="test-secret-0123456789")


@pytest.fixture
def client(app_settings: Settings) -> Iterator[object]:
    """A TestClient of the app on ``app_settings``."""
    from fastapi.testclient import TestClient

    from study_app.app import create_app

    with TestClient(create_app(app_settings)) as test_client:
        yield test_client


@pytest.fixture(scope="module")
def browser() -> Iterator[object]:
    """Debian's Chromium driven by Playwright, one per test module."""
    from playwright.sync_api import sync_playwright

    from tests.browser import launch_chromium, require_chromium

    require_chromium()
    with sync_playwright() as playwright:
        chromium = launch_chromium(playwright)
        yield chromium
        chromium.close()

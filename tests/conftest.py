"""Shared fixtures: databases built by the migrations, on SQLite and PostgreSQL, and the app.

Every database test gets a fresh database. SQLite databases are copies of one file migrated once
per test run, in RAM where the machine has it (``/dev/shm``: see ``sqlite_scratch``). PostgreSQL
databases are copies (``CREATE DATABASE ... TEMPLATE``) of one database migrated once per test
run on the server named by ``STUDY_APP_TEST_POSTGRES_URL`` (``.ci/run`` and
``scripts/start-postgres.sh`` start one). In CI a missing PostgreSQL server is an error, not a
skip.

Passwords are hashed with argon2id at its cheapest parameters in the test process (see
``_cheap_password_hashes``); processes the tests start use the production parameters.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import uuid
from collections.abc import Iterator
from concurrent.futures import Future, ThreadPoolExecutor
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


@pytest.fixture(scope="session", autouse=True)
def _cheap_password_hashes() -> Iterator[None]:
    """argon2id at its cheapest parameters for the accounts made and checked in this process.

    At the production parameters (RFC 9106: 64 MiB, 3 passes, 4 lanes) every hash and every
    check costs ~0.2 s on the 2-core CI machine, and the tests make two accounts and log in at
    least once per app test: minutes of the suite spent on hashing. The code path is the same
    (argon2id through ``accounts``, re-hashed on login when the parameters change); the
    production parameters and that re-hash are checked by
    ``tests/foundation/test_password_hashing.py``. Servers the tests start as processes hash
    at the production parameters (and re-hash these accounts on their first login).
    """
    from argon2 import PasswordHasher, profiles

    from study_app.services import accounts

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(accounts, "_hasher", PasswordHasher.from_parameters(profiles.CHEAPEST))
        accounts._dummy_hash.cache_clear()
        yield
    accounts._dummy_hash.cache_clear()


# RAM-backed where the machine has it: the app commits often (every step, every answer, the
# telemetry), and in WAL mode each commit waits for an fsync - on the shared CI disk ~half of a
# session test's time (the report test of 36 crossings: 49 s on disk, 27 s in RAM).
RAM_DISK = Path("/dev/shm")


@pytest.fixture(scope="session")
def sqlite_scratch(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """Where the SQLite test databases live: a folder of this run in RAM (``/dev/shm``), removed
    at the end; on a machine without it, pytest's temporary folder."""
    if not (RAM_DISK.is_dir() and os.access(RAM_DISK, os.W_OK)):
        yield tmp_path_factory.mktemp("sqlite")
        return
    scratch = Path(tempfile.mkdtemp(prefix="study-app-tests-", dir=RAM_DISK))
    try:
        yield scratch
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


@pytest.fixture(scope="session")
def migrated_sqlite_template(sqlite_scratch: Path) -> Path:
    """One SQLite file migrated to head; tests get copies of it."""
    path = sqlite_scratch / "template.db"
    upgrade(f"sqlite:///{path}")
    return path


@pytest.fixture
def sqlite_url(migrated_sqlite_template: Path, sqlite_scratch: Path) -> Iterator[str]:
    """A fresh, migrated SQLite database, in a folder of its own (what the app writes next to
    it - backups, a generated key file - goes there too), removed after the test."""
    folder = sqlite_scratch / uuid.uuid4().hex[:12]
    folder.mkdir()
    path = folder / "study.db"
    shutil.copyfile(migrated_sqlite_template, path)
    try:
        yield f"sqlite:///{path}"
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def _postgres_admin_url() -> str:
    """The server named by ``STUDY_APP_TEST_POSTGRES_URL``; a skip without it (in CI, a failure)."""
    admin_url = os.environ.get(POSTGRES_ENV)
    if not admin_url:
        if os.environ.get("CI"):
            pytest.fail(f"{POSTGRES_ENV} is not set; .ci/run must start PostgreSQL")
        pytest.skip(f"{POSTGRES_ENV} not set (run scripts/start-postgres.sh)")
    return admin_url


class PostgresTemplate:
    """A database migrated once, copied for each test; the copies are dropped in the background.

    A copy (``CREATE DATABASE ... TEMPLATE``) takes ~0.1 s where running the migrations into each
    test's database took ~0.6 s. Dropping a database takes 0.3-1.5 s of the server's time: one
    thread drops the copies while the next tests run, and the run waits for it at the end (a
    drop that failed fails the run there). Names are random, so runs sharing the server (other
    worktrees, CI) never touch each other's databases.
    """

    def __init__(self, admin_url: str) -> None:
        self.admin_url = admin_url
        self.name = f"study_template_{uuid.uuid4().hex[:12]}"
        self._admin = create_engine(admin_url, isolation_level="AUTOCOMMIT")
        self._dropper = ThreadPoolExecutor(max_workers=1, thread_name_prefix="drop-test-db")
        self._drops: list[Future[None]] = []
        self._execute(f'CREATE DATABASE "{self.name}"')
        try:
            # the migrations dispose their engine (migrations/env.py): PostgreSQL copies a
            # template only while nobody is connected to it
            upgrade(self.url_of(self.name))
        except BaseException:
            self._drop(self.name)
            self._admin.dispose()
            raise

    def url_of(self, name: str) -> str:
        return make_url(self.admin_url).set(database=name).render_as_string(hide_password=False)

    def copy(self) -> str:
        """The name of a fresh copy of the migrated database."""
        name = f"study_test_{uuid.uuid4().hex[:12]}"
        self._execute(f'CREATE DATABASE "{name}" TEMPLATE "{self.name}"')
        return name

    def drop_later(self, name: str) -> None:
        self._drops.append(self._dropper.submit(self._drop, name))

    def close(self) -> None:
        """Wait for the drops, drop the template; raise the first drop that failed."""
        self._dropper.shutdown(wait=True)
        try:
            for drop in self._drops:
                drop.result()
        finally:
            self._drop(self.name)
            self._admin.dispose()

    def _drop(self, name: str) -> None:
        self._execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')

    def _execute(self, statement: str) -> None:
        with self._admin.connect() as connection:
            connection.execute(text(statement))


@pytest.fixture(scope="session")
def migrated_postgres_template() -> Iterator[PostgresTemplate]:
    """One PostgreSQL database migrated to head; tests get copies of it (``postgres_url``)."""
    template = PostgresTemplate(_postgres_admin_url())
    try:
        yield template
    finally:
        template.close()


@pytest.fixture
def postgres_url(migrated_postgres_template: PostgresTemplate) -> Iterator[str]:
    """A fresh, migrated PostgreSQL database (a copy of the template), dropped after the test."""
    name = migrated_postgres_template.copy()
    try:
        yield migrated_postgres_template.url_of(name)
    finally:
        migrated_postgres_template.drop_later(name)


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

"""Dashboard test helpers: accounts in the app's database and logged-in clients."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
from sqlmodel import Session

from study_app.db import make_engine
from study_app.services import accounts
from study_app.settings import Settings

PASSWORD = "correct horse battery"


def add_user(database_url: str, username: str, role: str) -> None:
    engine = make_engine(database_url)
    with Session(engine) as db:
        accounts.create_user(db=db, username=username, password=PASSWORD, role=role)
        db.commit()
    engine.dispose()


def login(client, username: str, *, blind: bool = False) -> dict[str, str]:  # type: ignore[no-untyped-def]
    """Log ``client`` in through the JSON API; the headers its changing requests need."""
    response = client.post(
        "/api/auth/login", json={"username": username, "password": PASSWORD, "blind": blind}
    )
    assert response.status_code == 200, response.text
    return {"X-CSRF-Token": response.json()["csrf_token"]}


@pytest.fixture
def users(app_settings: Settings) -> None:
    """An experimenter 'alice' and an analyst 'bob' (password ``PASSWORD``)."""
    add_user(app_settings.database_url, "alice", "experimenter")
    add_user(app_settings.database_url, "bob", "analyst")


@pytest.fixture
def app_db(app_settings: Settings) -> Iterator[Session]:
    """A session on the app's database, to look at what the requests stored."""
    engine = make_engine(app_settings.database_url)
    with Session(engine) as session:
        yield session
    engine.dispose()


@pytest.fixture
def fast_client(app_settings: Settings, users: None) -> Iterator[Any]:
    """A TestClient of the app with the simulated robot running as fast as it can."""
    from fastapi.testclient import TestClient

    from study_app.app import create_app

    with TestClient(create_app(app_settings, robot_client=fast_robot())) as test_client:
        yield test_client


def fast_robot(seed: int = 0) -> Any:
    from study_app.robot.link.client import InProcessRobot
    from study_app.robot.params import RobotParams
    from study_app.robot.world import load_world

    return InProcessRobot(
        world=load_world("senft2020_store"), params=RobotParams(), realtime=False, seed=seed
    )


def enrol(client: Any, headers: dict[str, str], code: str) -> dict[str, Any]:
    response = client.post(
        "/api/participants",
        json={"code": code, "age": 25, "consent_version": "2026-12 v1"},
        headers=headers,
    )
    assert response.status_code == 201, response.text
    result: dict[str, Any] = response.json()
    return result


def wait(client: Any, session_id: int, *actions: str, timeout_s: float = 60) -> dict[str, Any]:
    response = client.get(
        f"/api/sessions/{session_id}/wait",
        params={"action": list(actions), "timeout_s": timeout_s},
    )
    assert response.status_code == 200, response.text
    state: dict[str, Any] = response.json()
    return state


def run_tasks(client: Any, headers: dict[str, str], session_id: int) -> dict[str, Any]:
    """Start a session and run its three tasks; the state once the questionnaire is open."""
    response = client.post(f"/api/sessions/{session_id}/start", headers=headers)
    assert response.status_code == 200, response.text
    for number in (1, 2, 3):
        state = wait(client, session_id, "start_task")
        assert state["next"]["task_number"] == number
        started = client.post(f"/api/sessions/{session_id}/tasks/{number}/start", headers=headers)
        assert started.status_code == 200, started.text
    return wait(client, session_id, "questionnaire")


def answer_questionnaire(database_url: str, client: Any, url: str) -> None:
    """Answer every item (4 s apart, so nothing looks rushed) and submit."""
    from study_app.services import questionnaire as service

    token = url.rsplit("/", 1)[1]
    engine = make_engine(database_url)
    with Session(engine) as db:
        response = service.find_by_token(db=db, token=token)
        items = service.plan_of(db=db, response=response).items
    engine.dispose()
    for index, item in enumerate(items):
        answer = client.post(
            f"/api/q/{token}/answers",
            json={"item_id": item.id, "value": 3 + index % 3, "elapsed_ms": 4000 * (index + 1)},
        )
        assert answer.status_code == 200, answer.text
    submitted = client.post(f"/api/q/{token}/submit", json={})
    assert submitted.status_code == 200, submitted.text


@pytest.fixture
def any_backend_client(database_url: str) -> Iterator[tuple[Any, str]]:
    """A fast-robot app on SQLite and on PostgreSQL (the ``database_url`` parameters)."""
    from fastapi.testclient import TestClient

    from study_app.app import create_app
    from study_app.protocol import load_protocol
    from study_app.services.studies import ensure_study
    from study_app.settings import DEFAULT_PROTOCOL_PATH

    engine = make_engine(database_url)
    with Session(engine) as db:
        ensure_study(db=db, loaded=load_protocol(DEFAULT_PROTOCOL_PATH))
        db.commit()
    engine.dispose()
    add_user(database_url, "alice", "experimenter")
    settings = Settings(database_url=database_url, secret_key="test-secret-0123456789")
    with TestClient(create_app(settings, robot_client=fast_robot())) as test_client:
        yield test_client, database_url


def robot_condition(label: str) -> dict[str, object]:
    """The robot condition the app sends and stores for a session of the paper's study
    labelled ``label``: the label and the planner switches its levels set
    (protocols/senft2020.toml)."""
    on = switches(label)
    return {
        "label": label,
        "overrides": {
            "planner.rotation_enabled": on["rotation"],
            "planner.slide_enabled": on["slide"],
        },
    }


def switches(label: str) -> dict[str, bool]:
    """The paper's switches of a condition label: ``rotation=on,slide=off`` -> rotation on,
    slide off (orders come in permuted blocks, so a test reads its participant's conditions,
    never assumes them)."""
    levels = dict(pair.split("=") for pair in label.split(","))
    return {factor: level == "on" for factor, level in levels.items()}

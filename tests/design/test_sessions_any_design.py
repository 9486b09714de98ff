"""A study of another design runs through the app: enrol, configure the robot, blind mode."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
from sqlmodel import Session, col, select

from study_app.db import make_engine
from study_app.design import Design, load_protocol
from study_app.models import RobotCommand
from study_app.resources import protocols_dir
from study_app.services.studies import ensure_study
from study_app.settings import Settings
from tests.dashboard.conftest import add_user, enrol, fast_robot, login, run_tasks

BETWEEN = protocols_dir() / "examples" / "step_distance_between.toml"


@pytest.fixture
def between_client(sqlite_url: str) -> Iterator[tuple[Any, str]]:
    from fastapi.testclient import TestClient

    from study_app.app import create_app

    engine = make_engine(sqlite_url)
    with Session(engine) as db:
        ensure_study(db=db, loaded=load_protocol(BETWEEN))
        db.commit()
    engine.dispose()
    add_user(sqlite_url, "alice", "experimenter")
    settings = Settings(database_url=sqlite_url, secret_key="test-secret-0123456789")
    with TestClient(create_app(settings, robot_client=fast_robot())) as client:
        yield client, sqlite_url


@pytest.mark.slow
def test_a_between_session_sends_its_group_and_condition_overrides(
    between_client: tuple[Any, str],
) -> None:
    client, url = between_client
    headers = login(client, "alice")
    participant = enrol(client, headers, "P01")
    group = participant["group"]
    assert set(group) == {"step_distance"}
    first = participant["sessions"][0]
    levels = {**group, "rotation": first["condition"].removeprefix("rotation=")}
    state = run_tasks(client, headers, first["id"])
    assert state["condition_levels"] == {"step_distance": group["step_distance"], **levels}
    design = Design.from_protocol(load_protocol(BETWEEN).protocol)
    engine = make_engine(url)
    with Session(engine) as db:
        commands = db.exec(
            select(RobotCommand)
            .where(RobotCommand.session_id == first["id"], RobotCommand.kind == "configure")
            .order_by(col(RobotCommand.id))
        ).all()
    engine.dispose()
    assert commands[0].payload["condition"] == {
        "label": design.full_label(levels),
        "overrides": design.overrides_for(levels),
    }
    assert commands[0].ok


def test_blind_mode_hides_the_group_and_the_condition(between_client: tuple[Any, str]) -> None:
    client, _url = between_client
    headers = login(client, "alice", blind=True)
    participant = enrol(client, headers, "P01")
    assert participant["group"] is None and participant["condition_order"] is None
    assert all(s["condition"] is None for s in participant["sessions"])
    audit = client.get("/api/audit")
    assert audit.status_code == 200, audit.text
    enrolment = next(e for e in audit.json() if e["action"] == "participant.enrol")
    text = str(enrolment)
    assert "step_distance" not in text and "far" not in text and "near" not in text
    assert "P01" in text

"""The step table drives the session's JSON routes and the runners; one audit helper names an
event's target and study from the row it is about."""

from __future__ import annotations

import inspect
from dataclasses import fields
from typing import Any

from sqlmodel import Session, col, select

from study_app.api.sessions import STEP_BODIES
from study_app.models import AuditEvent, Experimenter, ObservedCrossing, Task
from study_app.services import accounts, audit, participants
from study_app.services.sessions import runner
from study_app.services.sessions.steps import STEPS
from study_app.services.studies import current_study
from study_app.settings import Settings


def _openapi(app_settings: Settings) -> dict[str, Any]:
    from study_app.app import create_app

    spec: dict[str, Any] = create_app(app_settings).openapi()
    return spec


def test_every_step_with_a_path_has_the_route_its_row_describes(app_settings: Settings) -> None:
    paths = _openapi(app_settings)["paths"]
    routed = 0
    for step in STEPS.values():
        if step.api_path is None:
            continue
        path = "/api/sessions/{session_id}" + step.api_path
        operation = paths[path]["post"]
        names = {p["name"] for p in operation.get("parameters", []) if p["in"] == "path"}
        assert names == ({"session_id", "number"} if step.needs_task else {"session_id"}), path
        body = operation.get("requestBody")
        if step.body == "none":
            assert body is None, path
        else:
            model, required = STEP_BODIES[step.body]
            assert bool(body.get("required")) == required, path
            assert model.__name__ in str(body["content"]["application/json"]["schema"]), path
        assert operation["summary"] == step.summary
        routed += 1
    assert routed == 9  # start, send robot, start/retry task, stop, note, finish, abort, rerun


def test_the_runners_are_given_every_input_they_take() -> None:
    offered = {"db", "link", "session_id", "actor", "task_number"} | {
        f.name for f in fields(runner.StepInputs)
    }
    routed = {s.name for s in STEPS.values() if s.api_path is not None}
    assert set(runner.RUNNERS) == routed
    for name, function in runner.RUNNERS.items():
        takes = set(inspect.signature(function).parameters)
        assert takes <= offered, (name, takes - offered)


def test_the_audit_helper_names_target_and_study_from_the_row(sqlite_db: Session) -> None:
    db = sqlite_db
    study = current_study(db=db)
    assert study is not None and study.id is not None
    participant = participants.enrol(db=db, study=study, code="P01", consent_version="v1")
    session = participants.sessions_of(db=db, participant_id=participant.id or 0)[0]
    task = db.exec(select(Task).where(Task.session_id == session.id)).first()
    user = accounts.create_user(
        db=db, username="carol", password="long enough pw 1", role="analyst"
    )
    coding = ObservedCrossing(
        study_id=study.id, pair="A", role="clerk", pattern="step_slide_rotate", crossing_number=1
    )
    db.add(coding)
    db.flush()
    assert task is not None and isinstance(user, Experimenter)
    cases = [
        (study, "study", study.id, study.id),
        (participant, "participant", participant.id, study.id),
        (session, "study_session", session.id, study.id),
        (task, "task", task.id, study.id),
        (coding, "observed_crossing", coding.id, study.id),
        (user, "experimenter", user.id, None),
    ]
    for row, target_type, target_id, study_id in cases:
        event = audit.log(db, actor="t", action="test.row", about=row, details={"k": 1})
        assert (event.target_type, event.target_id, event.study_id) == (
            target_type,
            target_id,
            study_id,
        )
        assert event.details == {"k": 1}
    robot = audit.log(db, actor="robot", action="test.robot", about=audit.ROBOT, study_id=study.id)
    assert (robot.target_type, robot.target_id, robot.study_id) == ("robot", None, study.id)
    db.flush()
    stored = db.exec(select(AuditEvent).where(col(AuditEvent.action).startswith("test."))).all()
    assert len(stored) == len(cases) + 1

"""The session-state read (what every step, long poll and session page answers) reads each row
once: the rehearsal makes ~65 of these reads per participant."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from datetime import timedelta

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sqlalchemy import event
from sqlmodel import Session, select

from study_app.api.sessions import session_state
from study_app.models import RobotCommand, Study, StudySession, Task, utcnow
from study_app.services import participants
from study_app.services.sessions import facts


class _Link:
    """What the read asks of the robot link: whether it is up, its status line."""

    connected = True

    def status(self) -> dict[str, object]:
        return {}


@contextmanager
def _counted(db: Session) -> Iterator[list[str]]:
    statements: list[str] = []
    engine = db.get_bind()

    def count(_conn, _cursor, statement, _params, _context, _many) -> None:  # type: ignore[no-untyped-def]
        statements.append(statement)

    event.listen(engine, "before_cursor_execute", count)
    try:
        yield statements
    finally:
        event.remove(engine, "before_cursor_execute", count)


def _first_session(db: Session) -> StudySession:
    study = db.exec(select(Study)).one()
    participant = participants.enrol(db=db, study=study, code="P01")
    db.commit()
    session = db.exec(
        select(StudySession).where(StudySession.participant_id == participant.id)
    ).first()
    assert session is not None
    return session


def _read(db: Session, session: StudySession):  # type: ignore[no-untyped-def]
    return session_state(
        db=db, session=session, link=_Link(), blind=False, base_url="http://x", show_link=True
    )


def test_a_session_read_takes_a_bounded_number_of_statements(sqlite_db: Session) -> None:
    session = _first_session(sqlite_db)
    sqlite_db.expire_all()
    with _counted(sqlite_db) as statements:
        state = _read(sqlite_db, sqlite_db.get(StudySession, session.id))
    assert state.next.action == "start_session"
    # 24 before the rows were read once; one more table looked at twice would show here
    assert len(statements) <= 12, "\n".join(s.split("\n")[0] for s in statements)


# (accepted?, arrived?) of each go_to sent to a task, oldest first
_GO_TOS = st.lists(st.tuples(st.booleans(), st.booleans()), max_size=4)


@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(per_task=st.lists(_GO_TOS, min_size=3, max_size=3))
def test_the_go_tos_read_at_once_are_each_tasks_latest_accepted_one(
    sqlite_db: Session, per_task: list[list[tuple[bool, bool]]]
) -> None:
    """`facts.last_go_tos` (one query) against `facts.last_go_to` per task (the oracle), and
    the page's robot leg of each task follows it."""
    session = sqlite_db.exec(select(StudySession)).first() or _first_session(sqlite_db)
    tasks = sqlite_db.exec(select(Task).where(Task.session_id == session.id)).all()
    for old in sqlite_db.exec(select(RobotCommand)).all():
        sqlite_db.delete(old)
    when = utcnow()
    for task, commands in zip(tasks, per_task, strict=True):
        for number, (accepted, arrived) in enumerate(commands):
            sent = when + timedelta(seconds=number)
            sqlite_db.add(
                RobotCommand(
                    session_id=session.id,
                    task_id=task.id,
                    kind="go_to",
                    payload={"place": f"place-{number}"},
                    sent_at=sent,
                    acked_at=sent if accepted else None,
                    ack={"arrived_at": sent.isoformat()} if arrived else {},
                    ok=accepted,
                )
            )
    sqlite_db.commit()
    ids = [t.id for t in tasks if t.id is not None]
    batched = facts.last_go_tos(db=sqlite_db, task_ids=ids)
    for task_id in ids:
        one = facts.last_go_to(db=sqlite_db, task_id=task_id)
        assert (batched.get(task_id) is None) == (one is None)
        if one is not None:
            assert batched[task_id].id == one.id
    state = _read(sqlite_db, session)
    for task_state in state.tasks:
        expected = facts.leg_of(facts.last_go_to(db=sqlite_db, task_id=task_state.id))
        assert task_state.robot_leg == expected.value


def test_a_write_is_seen_by_the_next_read(sqlite_db: Session) -> None:
    """Nothing is kept between reads: a task the robot finished shows at once."""
    session = _first_session(sqlite_db)
    task = sqlite_db.exec(select(Task).where(Task.session_id == session.id)).first()
    assert task is not None
    before = _read(sqlite_db, session)
    assert before.tasks[0].flagged is False
    task.flag_reason = "sensing lost"
    sqlite_db.add(task)
    sqlite_db.commit()
    after = _read(sqlite_db, sqlite_db.get(StudySession, session.id))
    assert after.tasks[0].flagged is True
    assert [f.reason for f in after.flags] == ["sensing lost"]

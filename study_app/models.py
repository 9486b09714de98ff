"""Table models of the whole study.

study -> participant -> study session (one per condition) -> task (one per shopping task)
-> robot commands, telemetry samples, crossing metrics; questionnaire responses with item-level
answers; interview notes; experimenter accounts; the audit log; observation codings.

Statuses are the `StrEnum`s of ``study_app.statuses``, stored as short strings (a value that is
not a member is refused before it is written); the ``*_STATUSES`` tuples list their values for
older callers. Times are stored timezone-aware in UTC.
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

from sqlalchemy import (
    JSON,
    BigInteger,
    Column,
    DateTime,
    LargeBinary,
    Table,
    Text,
    UniqueConstraint,
    event,
    false,
    text,
)
from sqlmodel import Field, SQLModel

from study_app.statuses import (
    FlagState,
    ParticipantStatus,
    ResponseStatus,
    Role,
    SessionStatus,
    StatusColumn,
    TaskStatus,
    WithdrawalData,
)

PARTICIPANT_STATUSES = tuple(s.value for s in ParticipantStatus)
SESSION_STATUSES = tuple(s.value for s in SessionStatus)
TASK_STATUSES = tuple(s.value for s in TaskStatus)
RESPONSE_STATUSES = tuple(s.value for s in ResponseStatus)
ROLES = tuple(r.value for r in Role)
OBSERVATION_PATTERNS = ("step-slide-rotate", "step-noslide-rotate", "step-noslide-norotate")


def utcnow() -> datetime:
    return datetime.now(UTC)


def _utc_column(nullable: bool = True) -> Any:
    return Field(default=None, sa_type=DateTime(timezone=True), nullable=nullable)


class Study(SQLModel, table=True):
    """One study, with the exact protocol text that defines it."""

    id: int | None = Field(default=None, primary_key=True)
    name: str = Field(index=True, unique=True, max_length=100)
    title: str = Field(max_length=300)
    protocol_text: str = Field(sa_column=Column(Text, nullable=False))
    protocol_sha256: str = Field(max_length=64)
    protocol_source: str = Field(default="", max_length=500)
    created_at: datetime = Field(default_factory=utcnow, sa_type=DateTime(timezone=True))
    # Draws the permuted blocks of counterbalancing orders (conditions.allocated_order); secret
    # like the orders themselves in blind mode. None: orders in turn (studies from before).
    allocation_seed: int | None = Field(default=None, sa_type=BigInteger)


class Participant(SQLModel, table=True):
    """A participant; ``order_slot`` is their place in the counterbalancing sequence."""

    __table_args__ = (UniqueConstraint("study_id", "code"),)

    id: int | None = Field(default=None, primary_key=True)
    study_id: int = Field(foreign_key="study.id", index=True)
    code: str = Field(max_length=40)
    age: int | None = Field(default=None, ge=0, le=130)
    gender: str | None = Field(default=None, max_length=40)
    enrolment_index: int = Field(description="0-based, in order of enrolment")
    order_slot: int = Field(description="assignment slot; freed again by an exclusion")
    order_index: int = Field(description="row of the counterbalancing scheme")
    condition_order: list[str] = Field(sa_column=Column(JSON, nullable=False))
    # The levels of the protocol's between factors this participant runs under ({}: none).
    group_levels: dict[str, str] = Field(
        default_factory=dict,
        sa_column=Column(JSON, nullable=False, server_default=text("'{}'")),
    )
    status: ParticipantStatus = Field(
        default=ParticipantStatus.ENROLLED, sa_type=StatusColumn(ParticipantStatus)
    )
    exclusion_reason: str | None = Field(default=None, max_length=500)
    created_at: datetime = Field(default_factory=utcnow, sa_type=DateTime(timezone=True))
    completed_at: datetime | None = _utc_column()
    excluded_at: datetime | None = _utc_column()
    # Informed consent as given at enrolment: which version of the consent text, and when.
    consent_version: str | None = Field(default=None, max_length=40)
    consented_at: datetime | None = _utc_column()
    # Withdrawal on the participant's wish; whether their data was kept or deleted.
    withdrawn_at: datetime | None = _utc_column()
    withdrawal_data: WithdrawalData | None = Field(
        default=None, sa_type=StatusColumn(WithdrawalData), nullable=True
    )


class StudySession(SQLModel, table=True):
    """One experimental session: one condition, three tasks, one questionnaire."""

    __tablename__ = "study_session"
    __table_args__ = (
        UniqueConstraint(
            "participant_id",
            "position",
            "attempt",
            name="uq_study_session_participant_position_attempt",
        ),
    )

    id: int | None = Field(default=None, primary_key=True)
    participant_id: int = Field(foreign_key="participant.id", index=True)
    position: int = Field(description="1-based position in the participant's order")
    # An aborted session is run again as a new attempt at the same position and condition.
    attempt: int = Field(default=1, sa_column_kwargs={"server_default": "1"})
    rerun_of_id: int | None = Field(
        default=None, foreign_key="study_session.id", description="the aborted attempt it replaces"
    )
    condition_label: str = Field(max_length=300, description="the within condition's label")
    # Every factor's level in this session: the condition's and the participant's group's.
    condition_levels: dict[str, str] = Field(sa_column=Column(JSON, nullable=False))
    status: SessionStatus = Field(
        default=SessionStatus.PENDING, sa_type=StatusColumn(SessionStatus)
    )
    robot_ack_at: datetime | None = _utc_column()
    started_at: datetime | None = _utc_column()
    ended_at: datetime | None = _utc_column()
    flag_reason: str | None = Field(default=None, max_length=1000)


class Task(SQLModel, table=True):
    """One shopping task of a session, with the crossing it contains."""

    __table_args__ = (UniqueConstraint("session_id", "number"),)

    id: int | None = Field(default=None, primary_key=True)
    session_id: int = Field(foreign_key="study_session.id", index=True)
    number: int
    aisle: str = Field(max_length=40)
    status: TaskStatus = Field(default=TaskStatus.PENDING, sa_type=StatusColumn(TaskStatus))
    started_at: datetime | None = _utc_column()
    ended_at: datetime | None = _utc_column()
    condition_shown: bool | None = Field(default=None, description="telemetry check result")
    flag_reason: str | None = Field(default=None, max_length=1000)
    check: dict[str, Any] | None = Field(default=None, sa_column=Column(JSON))


class RobotCommand(SQLModel, table=True):
    """Every command sent to the robot controller and its acknowledgement."""

    __tablename__ = "robot_command"

    id: int | None = Field(default=None, primary_key=True)
    session_id: int | None = Field(default=None, foreign_key="study_session.id", index=True)
    task_id: int | None = Field(default=None, foreign_key="task.id", index=True)
    kind: str = Field(max_length=40)
    payload: dict[str, Any] = Field(default_factory=dict, sa_column=Column(JSON, nullable=False))
    sent_at: datetime = Field(default_factory=utcnow, sa_type=DateTime(timezone=True))
    acked_at: datetime | None = _utc_column()
    ack: dict[str, Any] | None = Field(default=None, sa_column=Column(JSON))
    ok: bool | None = None


class TelemetrySample(SQLModel, table=True):
    """One 10 Hz sample of a task: robot pose, phase, tracked people (as the robot sent it)."""

    __tablename__ = "telemetry_sample"

    id: int | None = Field(default=None, primary_key=True)
    task_id: int = Field(foreign_key="task.id", index=True)
    t_s: float = Field(description="seconds since the task started")
    data: dict[str, Any] = Field(sa_column=Column(JSON, nullable=False))


class CrossingMetrics(SQLModel, table=True):
    """The crossing metrics of one task, computed from its telemetry."""

    __tablename__ = "crossing_metrics"

    id: int | None = Field(default=None, primary_key=True)
    task_id: int = Field(foreign_key="task.id", unique=True)
    metrics: dict[str, Any] = Field(sa_column=Column(JSON, nullable=False))
    computed_at: datetime = Field(default_factory=utcnow, sa_type=DateTime(timezone=True))


class QuestionnaireResponse(SQLModel, table=True):
    """The questionnaire of one session; opened by its unguessable token."""

    __tablename__ = "questionnaire_response"

    id: int | None = Field(default=None, primary_key=True)
    session_id: int = Field(foreign_key="study_session.id", unique=True)
    token: str = Field(unique=True, index=True, max_length=64)
    item_order_seed: int
    language: str = Field(default="ja", max_length=8)
    status: ResponseStatus = Field(
        default=ResponseStatus.OPEN, sa_type=StatusColumn(ResponseStatus)
    )
    created_at: datetime = Field(default_factory=utcnow, sa_type=DateTime(timezone=True))
    opened_at: datetime | None = _utc_column()
    submitted_at: datetime | None = _utc_column()
    answer_seq: int = Field(default=0, description="answers received so far (server order)")


class ItemAnswer(SQLModel, table=True):
    """One item's answer; re-answering an item updates the row and counts the change."""

    __tablename__ = "item_answer"
    __table_args__ = (UniqueConstraint("response_id", "item_id"),)

    id: int | None = Field(default=None, primary_key=True)
    response_id: int = Field(foreign_key="questionnaire_response.id", index=True)
    instrument_id: str = Field(max_length=40)
    subscale_id: str = Field(max_length=40)
    item_id: str = Field(max_length=80)
    value: int
    answered_at: datetime = Field(default_factory=utcnow, sa_type=DateTime(timezone=True))
    elapsed_ms: int | None = Field(default=None, description="client time since the page opened")
    changes: int = Field(default=0, description="how often the answer was changed")
    seq: int = Field(default=0, description="the response's answer sequence at the last change")
    client_id: str | None = Field(default=None, max_length=40, description="page that sent it")
    client_seq: int | None = Field(default=None, description="that page's own answer counter")
    # The language the item was shown in when this value was chosen: a participant may switch
    # languages mid-questionnaire, so the response's current language does not say it.
    language: str | None = Field(default=None, max_length=8)


class InterviewNote(SQLModel, table=True):
    """The experimenter's note of a short (after a session) or the final interview."""

    __tablename__ = "interview_note"

    id: int | None = Field(default=None, primary_key=True)
    participant_id: int = Field(foreign_key="participant.id", index=True)
    session_id: int | None = Field(default=None, foreign_key="study_session.id", index=True)
    kind: str = Field(max_length=20, description="'session' or 'final'")
    text: str = Field(sa_column=Column(Text, nullable=False))
    author: str | None = Field(default=None, max_length=80)
    created_at: datetime = Field(default_factory=utcnow, sa_type=DateTime(timezone=True))
    updated_at: datetime = Field(default_factory=utcnow, sa_type=DateTime(timezone=True))


class Experimenter(SQLModel, table=True):
    """A dashboard account; analysts read, experimenters also change."""

    id: int | None = Field(default=None, primary_key=True)
    username: str = Field(unique=True, index=True, max_length=80)
    password_hash: str = Field(max_length=200)
    role: Role = Field(default=Role.EXPERIMENTER, sa_type=StatusColumn(Role))
    is_admin: bool = Field(
        default=False,
        sa_column_kwargs={"server_default": false()},
        description="manages the accounts (the dashboard's Accounts page)",
    )
    active: bool = True
    created_at: datetime = Field(default_factory=utcnow, sa_type=DateTime(timezone=True))


class AuditEvent(SQLModel, table=True):
    """One state change: who did what to which row, and when."""

    __tablename__ = "audit_event"

    id: int | None = Field(default=None, primary_key=True)
    study_id: int | None = Field(default=None, foreign_key="study.id", index=True)
    at: datetime = Field(default_factory=utcnow, sa_type=DateTime(timezone=True))
    actor: str = Field(max_length=80)
    action: str = Field(max_length=60)
    target_type: str = Field(max_length=40)
    target_id: int | None = None
    details: dict[str, Any] = Field(default_factory=dict, sa_column=Column(JSON, nullable=False))
    # The hash chain (services/audit_chain.py): the event's place in the chain, the hash of the
    # event before it and its own hash over both and every field above.
    seq: int | None = Field(default=None, unique=True, index=True)
    prev_hash: str = Field(default="", max_length=64)
    hash: str = Field(default="", max_length=64)


class AuditChainHead(SQLModel, table=True):
    """The chain's last link (one row): its ``seq`` and ``hash``. Taking the next link updates
    this row, which serialises writers of the audit log; a deleted or added last event no
    longer matches it."""

    __tablename__ = "audit_chain_head"

    id: int = Field(default=1, primary_key=True)
    seq: int = Field(default=0)
    last_hash: str = Field(max_length=64)


class ObservedCrossing(SQLModel, table=True):
    """One person's coded behaviour in one observed human-human crossing (paper Table 1)."""

    __tablename__ = "observed_crossing"

    id: int | None = Field(default=None, primary_key=True)
    study_id: int = Field(foreign_key="study.id", index=True)
    pair: str = Field(max_length=40)
    crossing_number: int = Field(default=1)
    role: str = Field(max_length=20, description="'clerk' or 'customer'")
    pattern: str = Field(max_length=40)
    note: str | None = Field(default=None, max_length=1000)
    observer: str | None = Field(default=None, max_length=80)
    recorded_at: datetime = Field(default_factory=utcnow, sa_type=DateTime(timezone=True))


class FlagReview(SQLModel, table=True):
    """What became of one flag (a task's, a questionnaire's, a session's): resolved with a note,
    by whom and when, or led to the participant's exclusion. A flag without a row is open.

    ``flag_key`` names the flag (``services.flags``): ``task:<task id>``,
    ``questionnaire:<session id>`` or ``session:<session id>:<digest of its reason>``.
    """

    __tablename__ = "flag_review"

    id: int | None = Field(default=None, primary_key=True)
    study_id: int = Field(foreign_key="study.id", index=True)
    participant_id: int = Field(foreign_key="participant.id", index=True)
    flag_key: str = Field(max_length=120, unique=True)
    kind: str = Field(max_length=20)
    state: FlagState = Field(default=FlagState.RESOLVED, sa_type=StatusColumn(FlagState))
    note: str = Field(default="", max_length=1000)
    reviewed_by: str = Field(max_length=80)
    reviewed_at: datetime = Field(default_factory=utcnow, sa_type=DateTime(timezone=True))


class LoginSession(SQLModel, table=True):
    """One dashboard login; the cookie holds its token, the table its hash and its fate."""

    __tablename__ = "login_session"

    id: int | None = Field(default=None, primary_key=True)
    token_sha256: str = Field(unique=True, index=True, max_length=64)
    experimenter_id: int = Field(foreign_key="experimenter.id", index=True)
    created_at: datetime = Field(default_factory=utcnow, sa_type=DateTime(timezone=True))
    expires_at: datetime = Field(sa_type=DateTime(timezone=True))
    revoked_at: datetime | None = _utc_column()
    client_ip: str | None = Field(default=None, max_length=64)


class LoginThrottle(SQLModel, table=True):
    """Login attempts of one key (a client IP, or IP + account); updated in single statements."""

    __tablename__ = "login_throttle"

    key: str = Field(primary_key=True, max_length=200)
    attempts: int = Field(default=0)
    delay_s: float = Field(default=0.0, description="current back-off between attempts")
    next_allowed_at_s: float = Field(default=0.0, description="epoch seconds")
    last_attempt_at_s: float = Field(default=0.0, description="epoch seconds")


class WorkerLease(SQLModel, table=True):
    """Which worker process holds a shared duty (the robot link) when several serve one database.

    A worker holds the lease while ``expires_at_s`` is in the future and renews it every second;
    another takes it over once it has expired (``services.workers``).
    """

    __tablename__ = "worker_lease"

    name: str = Field(primary_key=True, max_length=40)
    holder: str | None = Field(default=None, max_length=120)
    expires_at_s: float = Field(default=0.0, description="epoch seconds")


class RobotStatusRow(SQLModel, table=True):
    """The robot link's latest status and live sample, written by the worker holding the link
    for the other workers' dashboards (one row)."""

    __tablename__ = "robot_status"

    id: int = Field(default=1, primary_key=True)
    holder: str | None = Field(default=None, max_length=120)
    status: dict[str, Any] = Field(default_factory=dict, sa_column=Column(JSON, nullable=False))
    sample: dict[str, Any] | None = Field(default=None, sa_column=Column(JSON))
    sample_seq: int = Field(default=0)
    session_seq: int = Field(default=0, description="counts session changes")
    session_id: int | None = Field(default=None, description="the session changed last")
    updated_at_s: float = Field(default=0.0, description="epoch seconds")


class ForwardedRequest(SQLModel, table=True):
    """A robot step a worker without the robot link hands to the worker that holds it.

    The request (with its login cookie, so the holder checks the login again) is kept only until
    the holder has answered it; then headers and body are cleared and only the answer stays for
    the waiting worker, which deletes the row.
    """

    __tablename__ = "forwarded_request"

    id: int | None = Field(default=None, primary_key=True)
    method: str = Field(max_length=10)
    path: str = Field(max_length=2000)
    query: str = Field(default="", max_length=4000)
    headers: list[list[str]] = Field(default_factory=list, sa_column=Column(JSON, nullable=False))
    body: bytes = Field(default=b"", sa_column=Column(LargeBinary, nullable=False))
    state: str = Field(default="pending", max_length=10, index=True)
    created_at_s: float = Field(default=0.0)
    taken_by: str | None = Field(default=None, max_length=120)
    response_status: int | None = None
    response_headers: list[list[str]] = Field(
        default_factory=list, sa_column=Column(JSON, nullable=False)
    )
    response_body: bytes = Field(default=b"", sa_column=Column(LargeBinary, nullable=False))


# Tables whose ids name rows to people and to the audit log (links, bookmarks, audit targets,
# exports): an id is never given to a second row. PostgreSQL's sequences never reuse one;
# SQLite gives the highest deleted id to the next insert unless the table says AUTOINCREMENT
# (migration 6e1a9c4b2f83). The audit log itself is left out: its rows cannot be deleted.
NEVER_REUSED_IDS = (
    "study",
    "participant",
    "study_session",
    "task",
    "robot_command",
    "telemetry_sample",
    "crossing_metrics",
    "questionnaire_response",
    "item_answer",
    "interview_note",
    "experimenter",
    "observed_crossing",
    "flag_review",
)
for _table_name in NEVER_REUSED_IDS:
    SQLModel.metadata.tables[_table_name].dialect_options["sqlite"]["autoincrement"] = True


@event.listens_for(Table, "before_create")
def _ids_never_reused(table: Table, connection: Any, **_kw: Any) -> None:
    """A migration's batch copy of one of these tables (``_alembic_tmp_<name>``, built from
    the reflected table, which does not carry AUTOINCREMENT) stays AUTOINCREMENT on SQLite:
    a later migration adding a column must not make SQLite reuse ids again (it did once).
    The counter it had is put back by ``migrations/env.py``."""
    name = table.name.removeprefix("_alembic_tmp_")
    if connection.dialect.name == "sqlite" and name in NEVER_REUSED_IDS:
        table.dialect_options["sqlite"]["autoincrement"] = True

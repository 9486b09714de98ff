"""Every status a stored row can have, as `StrEnum`s.

The models store them as plain strings (``StatusColumn``), the services compare and assign the
enum members, the routes answer them, and the templates compare them by value (a `StrEnum`
member equals its string, so ``{% if s.status == "running" %}`` keeps working). One place to
read what a participant, a session, a task or a questionnaire can be.
"""

from __future__ import annotations

from enum import StrEnum
from typing import Any

from sqlalchemy import String
from sqlalchemy.engine import Dialect
from sqlalchemy.types import TypeDecorator


class ParticipantStatus(StrEnum):
    ENROLLED = "enrolled"  # sessions not started yet
    ACTIVE = "active"  # at least one session started
    COMPLETED = "completed"  # final interview written
    EXCLUDED = "excluded"  # out of the analysis; the order slot goes to the next enrolled
    WITHDRAWN = "withdrawn"  # left the study on their own wish (data kept or deleted)


class SessionStatus(StrEnum):
    PENDING = "pending"  # not started
    RUNNING = "running"  # condition sent to the robot, tasks under way
    QUESTIONNAIRE = "questionnaire"  # last task done; questionnaire link open
    INTERVIEW = "interview"  # questionnaire submitted; experimenter writes the note
    COMPLETED = "completed"
    ABORTED = "aborted"


class TaskStatus(StrEnum):
    PENDING = "pending"
    RUNNING = "running"
    DONE = "done"
    FAILED = "failed"


class ResponseStatus(StrEnum):
    OPEN = "open"
    SUBMITTED = "submitted"


class Role(StrEnum):
    EXPERIMENTER = "experimenter"  # runs sessions, changes data
    ANALYST = "analyst"  # reads


class RobotLeg(StrEnum):
    """Where the robot is with respect to the current task's place (from the go_to records)."""

    NOT_SENT = "not_sent"  # no accepted go_to for this task yet
    ON_ITS_WAY = "on_its_way"  # go_to acknowledged, no arrival yet
    ARRIVED = "arrived"  # waiting at the task's place
    INTERRUPTED = "interrupted"  # stopped, faulted or refused on the way: send it again


class FlagState(StrEnum):
    OPEN = "open"  # to be looked at
    RESOLVED = "resolved"  # looked at, kept in the data, with a note by whom and when
    EXCLUDED = "excluded"  # led to the participant's exclusion


class WithdrawalData(StrEnum):
    """A withdrawn participant's choice for the data collected so far."""

    KEPT = "kept"
    DELETED = "deleted"


class StatusColumn(TypeDecorator[str]):
    """A status stored as a short string, read back as its `StrEnum` member.

    Writing a value that is not a member fails before it reaches the database, so a typo in a
    service cannot store a status nobody knows.
    """

    impl = String(20)
    cache_ok = True

    def __init__(self, enum: type[StrEnum], length: int = 20) -> None:
        super().__init__(length)
        self.enum = enum

    def process_bind_param(self, value: Any, dialect: Dialect) -> str | None:
        if value is None:
            return None
        return str(self.enum(value).value)

    def process_result_value(self, value: Any, dialect: Dialect) -> StrEnum | None:
        if value is None:
            return None
        return self.enum(value)

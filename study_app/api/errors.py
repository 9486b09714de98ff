"""Domain errors to HTTP statuses, in one place.

The services raise their own error types; `install_error_handlers` maps each to a status once
(no try/except ladders in the routes), and `status_of` gives the dashboard's form posts the
same mapping so a refused form shows the same sentence as the JSON API.
"""

from __future__ import annotations

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse

from study_app.services import flags, participants
from study_app.services import questionnaire as questionnaires
from study_app.services.robot_link import RobotUnavailableError
from study_app.services.sessions.errors import NotFoundError, StepRefusedError

# Most specific first: the first matching type decides.
STATUS_OF: tuple[tuple[type[Exception], int], ...] = (
    (StepRefusedError, 409),
    (NotFoundError, 404),
    (participants.DuplicateCodeError, 409),
    (participants.ParticipantNotFoundError, 404),
    (participants.ParticipantStateError, 409),
    (participants.ParticipantError, 422),
    (questionnaires.InterviewTargetNotFoundError, 404),
    (questionnaires.InterviewNoteError, 422),
    (flags.FlagError, 404),
    (flags.FlagNoteError, 422),
    (RobotUnavailableError, 502),
)
HANDLED = tuple(kind for kind, _status in STATUS_OF)


def status_of(exc: Exception) -> int | None:
    """The HTTP status of a domain error, or None for an error that is a bug."""
    for kind, status in STATUS_OF:
        if isinstance(exc, kind):
            return status
    return None


def detail_of(exc: Exception) -> str:
    text = str(exc)
    if isinstance(exc, RobotUnavailableError):
        return f"robot: {text}"
    return text


async def _handle(_request: Request, exc: Exception) -> JSONResponse:
    status = status_of(exc)
    assert status is not None  # only registered for the types above
    return JSONResponse({"detail": detail_of(exc)}, status_code=status)


def install_error_handlers(app: FastAPI) -> None:
    for kind, _status in STATUS_OF:
        app.add_exception_handler(kind, _handle)

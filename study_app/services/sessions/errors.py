"""What a session step can fail with; the app's exception handlers map each to one status."""

from __future__ import annotations


class StepRefusedError(ValueError):
    """A step not allowed in the session's state (409); the message says what must happen first."""


class NotFoundError(LookupError):
    """No such session, task or participant (404)."""

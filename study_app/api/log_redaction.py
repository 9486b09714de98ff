"""No questionnaire token in the logs: a link's token is the participant's only credential.

uvicorn's access log writes every request's path, and the questionnaire's paths carry the token
(``/q/{token}``, ``/api/q/{token}/answers``): anyone reading the server's log could open and
change a participant's answers. `RedactTokens` rewrites those paths in every record of the
loggers it is installed on to ``/q/[token]``; `redacted` does the same for a path the app logs
itself.
"""

from __future__ import annotations

import logging
import re

# A path segment after /q/ (the page) or /api/q/ (its API), up to the next / ? or #.
_TOKEN_IN_PATH = re.compile(r"(/(?:api/)?q/)[^/?#\s\"]+")
REDACTED = r"\1[token]"
ACCESS_LOGGER = "uvicorn.access"


def redacted(text: str) -> str:
    """``text`` with every questionnaire token in a path replaced by ``[token]``."""
    return _TOKEN_IN_PATH.sub(REDACTED, text)


class RedactTokens(logging.Filter):
    """Rewrites the message and the string arguments of a record; drops nothing."""

    def filter(self, record: logging.LogRecord) -> bool:
        if isinstance(record.msg, str):
            record.msg = redacted(record.msg)
        if isinstance(record.args, tuple):
            record.args = tuple(redacted(a) if isinstance(a, str) else a for a in record.args)
        return True


def install(logger_name: str = ACCESS_LOGGER) -> None:
    """Add the filter to ``logger_name`` (once, however many apps a process makes)."""
    logger = logging.getLogger(logger_name)
    if not any(isinstance(f, RedactTokens) for f in logger.filters):
        logger.addFilter(RedactTokens())

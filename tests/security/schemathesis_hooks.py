"""schemathesis hooks (``SCHEMATHESIS_HOOKS``) of ``test_schemathesis.py``: bodies under wrong
and meaningless Content-Types.

Every generated request with a body goes out, in turn, with its declared Content-Type, as
``text/plain``, as ``application/octet-stream``, with an empty Content-Type and as JSON in a
charset it is not in. The app parses every body at its edge whatever the header says
(``api/edge.py``), so each of them must still be a declared 2xx/4xx, never a 5xx.
"""

from __future__ import annotations

import itertools
import os
from pathlib import Path
from typing import Any

import schemathesis
from schemathesis.core import NotSet

WRONG_CONTENT_TYPES = (
    None,  # as declared
    "text/plain",
    "application/octet-stream",
    "",
    "application/json; charset=latin-1",
)
_turns = itertools.cycle(WRONG_CONTENT_TYPES)
# One line per request sent with a changed Content-Type, so the test sees the hook worked.
LOG_ENV = "STUDY_APP_SCHEMATHESIS_HOOK_LOG"


@schemathesis.hook
def before_call(context: Any, case: Any, kwargs: dict[str, Any]) -> None:
    if isinstance(case.body, NotSet) or case.method.upper() in ("GET", "HEAD"):
        return
    content_type = next(_turns)
    if content_type is not None:
        case.headers["Content-Type"] = content_type
        log = os.environ.get(LOG_ENV)
        if log:
            with Path(log).open("a", encoding="utf-8") as handle:
                handle.write(f"{case.method} {case.path} {content_type!r}\n")

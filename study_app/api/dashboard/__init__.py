"""The experimenter's dashboard: server-rendered pages and their form posts, one module per
resource like the JSON routes, combined here.

Pages read through the same builders as the JSON API (``participants.overview``,
``sessions.session_state``) and their forms post to routes that call the same services and
state-machine steps, then redirect back (post/redirect/get) with a flash message
(``_forms``). Every form carries the session's CSRF token; analysts see no buttons that change
data, and their posts are refused like the API's.
"""

from __future__ import annotations

from fastapi import APIRouter

from study_app.api.dashboard import (
    accounts,
    audit_log,
    flags,
    live,
    observations,
    overview,
    participants,
    results,
    sessions,
)

router = APIRouter(include_in_schema=False)
for _module in (
    overview,
    audit_log,
    participants,
    sessions,
    accounts,
    flags,
    live,
    observations,
    results,
):
    router.include_router(_module.router)

"""HTTP routers, one module per resource, combined here."""

from __future__ import annotations

from fastapi import APIRouter, Depends

from study_app.api import (
    auth,
    dashboard,
    exports,
    health,
    live,
    mcap,
    observations,
    participants,
    sessions,
)
from study_app.api import participant as participant_api
from study_app.api.roles import authorize
from study_app.api.scope import in_current_study

# Before any route runs: its callers are checked against one table (api/roles.py), then the
# ids in its path against the study the app serves (api/scope.py).
api_router = APIRouter(dependencies=[Depends(authorize), Depends(in_current_study)])
# The participants' tablets first: their answers are the app's busiest requests, and every route
# listed before theirs is tried first on each one (routing cost 20 ms of CPU per answer when they
# came last; issue 11's load benchmark). Their paths (/q/..., /api/q/..., a session's
# questionnaire and notes) overlap no other router's.
api_router.include_router(participant_api.router)
api_router.include_router(health.router)
api_router.include_router(auth.router)
api_router.include_router(participants.router)
api_router.include_router(sessions.router)
api_router.include_router(live.router)
api_router.include_router(observations.router)
api_router.include_router(exports.router)
api_router.include_router(mcap.router)
api_router.include_router(dashboard.router)

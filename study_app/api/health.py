"""Liveness: is the app up and can it reach its database?"""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse
from pydantic import BaseModel, Field
from sqlalchemy import text
from sqlalchemy.exc import SQLAlchemyError

from study_app import __version__
from study_app.api.deps import DbDep

router = APIRouter(tags=["health"])


class Health(BaseModel):
    status: str
    database: str
    version: str
    audit_log: str = Field(
        "unchecked",
        description="start-up check of the audit log's hash chain: ok, or its first broken link",
    )


@router.get("/healthz", response_model=Health)
def healthz(db: DbDep, request: Request) -> Health | JSONResponse:
    """200 when the database answers, 503 (with the reason) when it does not; says what the
    start-up check found in the audit log."""
    audit_log = str(getattr(request.app.state, "audit_log", "unchecked"))
    try:
        db.exec(text("SELECT 1"))  # type: ignore[call-overload]
    except SQLAlchemyError as exc:
        body = Health(
            status="error",
            database=f"unreachable: {type(exc).__name__}",
            version=__version__,
            audit_log=audit_log,
        )
        return JSONResponse(status_code=503, content=body.model_dump())
    return Health(status="ok", database="ok", version=__version__, audit_log=audit_log)

"""Observation coding of human-human crossings (paper Sec. 3) and its Table 1, as JSON.

* ``GET    /api/observations``         every coding of the current study
* ``POST   /api/observations``         ``{"pair", "role", "pattern", "crossing_number"?, "note"?}``
* ``DELETE /api/observations/{id}``    remove a mistaken coding
* ``GET    /api/observations/table1``  pattern x role counts with totals (``?format=markdown``
  or ``csv`` for text)
"""

from __future__ import annotations

import csv
import io
from datetime import datetime
from typing import Literal

from fastapi import APIRouter, HTTPException, Query
from fastapi.responses import PlainTextResponse, Response
from pydantic import BaseModel, ConfigDict, Field

from analysis.spreadsheet_safe import safe_cell
from study_app.api.auth import ApiExperimenter, ApiUser
from study_app.api.deps import DbDep, StudyDep
from study_app.models import ObservedCrossing
from study_app.services import observations as service

router = APIRouter(prefix="/api/observations", tags=["observations"])


class ObservationIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    pair: str = Field(min_length=1, max_length=40)
    role: Literal["clerk", "customer"]
    pattern: Literal["step-slide-rotate", "step-noslide-rotate", "step-noslide-norotate"]
    crossing_number: int = Field(1, ge=1, le=10_000)
    note: str | None = Field(None, max_length=1000)


class ObservationOut(BaseModel):
    id: int
    pair: str
    crossing_number: int
    role: str
    pattern: str
    note: str | None
    observer: str | None
    recorded_at: datetime


class Table1Out(BaseModel):
    rows: list[dict[str, object]]
    total: int
    crossings: int
    paper: dict[str, dict[str, int]]


def _out(row: ObservedCrossing) -> ObservationOut:
    assert row.id is not None
    return ObservationOut(
        id=row.id,
        pair=row.pair,
        crossing_number=row.crossing_number,
        role=row.role,
        pattern=row.pattern,
        note=row.note,
        observer=row.observer,
        recorded_at=row.recorded_at,
    )


@router.get("", response_model=list[ObservationOut])
def list_observations(db: DbDep, study: StudyDep, _user: ApiUser) -> list[ObservationOut]:
    """Every coded person-crossing of the study, in the order recorded."""
    assert study.id is not None
    return [_out(r) for r in service.list_observations(db=db, study_id=study.id)]


@router.post("", response_model=ObservationOut, status_code=201)
def add_observation(
    body: ObservationIn, db: DbDep, study: StudyDep, user: ApiExperimenter
) -> ObservationOut:
    """Record one person's pattern in one crossing."""
    assert study.id is not None
    try:
        row = service.record(
            db=db,
            study_id=study.id,
            pair=body.pair,
            role=body.role,
            pattern=body.pattern,
            crossing_number=body.crossing_number,
            note=body.note,
            observer=user.username,
        )
    except service.ObservationError as exc:
        db.rollback()
        raise HTTPException(status_code=409, detail=str(exc)) from exc
    out = _out(row)
    db.commit()
    return out


@router.delete("/{observation_id}", status_code=204)
def delete_observation(
    observation_id: int, db: DbDep, study: StudyDep, user: ApiExperimenter
) -> Response:
    """Remove one coding."""
    assert study.id is not None
    try:
        service.delete(db=db, study_id=study.id, observation_id=observation_id, actor=user.username)
    except service.ObservationError as exc:
        db.rollback()
        raise HTTPException(status_code=404, detail=str(exc)) from exc
    db.commit()
    return Response(status_code=204)


@router.get(
    "/table1",
    response_model=Table1Out,
    responses={200: {"content": {"text/csv": {}, "text/markdown": {}}}},
)
def get_table1(
    db: DbDep,
    study: StudyDep,
    _user: ApiUser,
    format: Literal["json", "markdown", "csv"] = Query("json"),
) -> Table1Out | Response:
    """The paper's Table 1 (pattern x role, with totals) for the recorded codings."""
    assert study.id is not None
    table = service.table1(service.list_observations(db=db, study_id=study.id))
    if format == "markdown":
        return PlainTextResponse(table.to_markdown(), media_type="text/markdown")
    if format == "csv":
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, fieldnames=["pattern", "clerk", "customer", "total"])
        writer.writeheader()
        for row in table.as_rows():
            writer.writerow(
                {k: safe_cell(row[k]) for k in ("pattern", "clerk", "customer", "total")}
            )
        return Response(
            buffer.getvalue(),
            media_type="text/csv",
            headers={"Content-Disposition": 'attachment; filename="table1.csv"'},
        )
    return Table1Out(
        rows=table.as_rows(),
        total=table.total,
        crossings=table.crossings,
        paper=service.PAPER_TABLE1,
    )

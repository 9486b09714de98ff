"""A task's telemetry as an MCAP file, for Foxglove or ``ros2 bag`` (services/mcap_export.py).

* ``GET /api/tasks/{task_id}/telemetry.mcap[?encoding=ros2|json]`` - robot pose, commands,
  people, phase, metrics; ROS 2 messages (CDR, for ``ros2 bag play``) by default, JSON with
  ``encoding=json``. Refused in blind mode (the file names the condition).
"""

from __future__ import annotations

import io
from typing import Annotated

from fastapi import APIRouter, HTTPException, Query, Request
from fastapi.responses import Response

from study_app.api.auth import ApiUser, is_blind
from study_app.api.deps import DbDep
from study_app.services.mcap_export import (
    DEFAULT_ENCODING,
    McapEncoding,
    TaskNotFoundError,
    mcap_file_name,
    write_task_mcap,
)

router = APIRouter(prefix="/api", tags=["exports"])


@router.get(
    "/tasks/{task_id}/telemetry.mcap",
    response_class=Response,
    responses={200: {"content": {"application/octet-stream": {}}, "description": "MCAP file"}},
)
def download_task_mcap(
    task_id: int,
    request: Request,
    db: DbDep,
    _user: ApiUser,
    encoding: Annotated[
        McapEncoding,
        Query(description="ros2: ROS 2 messages (CDR), as ros2 bag play wants; json: JSON"),
    ] = DEFAULT_ENCODING,
) -> Response:
    """The task's stored telemetry as one .mcap file."""
    if is_blind(request):
        raise HTTPException(
            status_code=403, detail="the telemetry file names the condition; switch blind mode off"
        )
    buffer = io.BytesIO()
    try:
        name = mcap_file_name(db=db, task_id=task_id)
        write_task_mcap(db=db, task_id=task_id, out=buffer, encoding=encoding)
    except TaskNotFoundError as exc:
        raise HTTPException(status_code=404, detail=str(exc)) from None
    return Response(
        buffer.getvalue(),
        media_type="application/octet-stream",
        headers={
            "Content-Disposition": f'attachment; filename="{name}"',
            "Cache-Control": "no-store",
        },
    )

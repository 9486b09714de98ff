"""A task's telemetry as an MCAP file, for Foxglove or ``ros2 bag`` (services/mcap_export.py).

* ``GET /api/tasks/{task_id}/telemetry.mcap`` - robot pose, commands, people, phase, metrics.
  Refused in blind mode (the file names the condition).
"""

from __future__ import annotations

import io

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import Response

from study_app.api.auth import ApiUser, is_blind
from study_app.api.deps import DbDep
from study_app.services.mcap_export import TaskNotFoundError, mcap_file_name, write_task_mcap

router = APIRouter(prefix="/api", tags=["exports"])


@router.get(
    "/tasks/{task_id}/telemetry.mcap",
    response_class=Response,
    responses={200: {"content": {"application/octet-stream": {}}, "description": "MCAP file"}},
)
def download_task_mcap(task_id: int, request: Request, db: DbDep, _user: ApiUser) -> Response:
    """The task's stored telemetry as one .mcap file."""
    if is_blind(request):
        raise HTTPException(
            status_code=403, detail="the telemetry file names the condition; switch blind mode off"
        )
    buffer = io.BytesIO()
    try:
        name = mcap_file_name(db=db, task_id=task_id)
        write_task_mcap(db=db, task_id=task_id, out=buffer)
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

"""The live view's data: the store's map, the robot's status, a WebSocket of live samples.

* ``GET /api/live/world``       walls, shelves, aisles and places of the study's map, and the
  robot's footprint, for drawing the store top-down
* ``GET /api/live/status``      the robot link's connection status
* ``GET /api/live/last-task``   the most recently finished task (id, session, number), for replay
* ``WS  /api/live/ws``          JSON messages: ``{"type": "status", ...}`` twice a second,
  ``{"type": "sample", "sample": {...}}`` at the robot's 10 Hz, ``{"type": "session",
  "session_id"}`` when a session's state changed. Needs the dashboard's login cookie and an
  ``Origin`` of this server (a page elsewhere cannot open it with the experimenter's cookie);
  closed with 4401 when the login ends (checked every few seconds), 4403 for a foreign
  origin. For a blind viewer (``_blind.is_blind``) samples carry only the allowlisted fields.
"""

from __future__ import annotations

import asyncio
import contextlib
from functools import lru_cache
from typing import Any
from urllib.parse import urlsplit

from fastapi import APIRouter, HTTPException, WebSocket, WebSocketDisconnect
from pydantic import BaseModel
from sqlmodel import Session, col, select
from starlette.concurrency import run_in_threadpool

from study_app.api import _blind
from study_app.api.auth import ApiUser, user_of_connection
from study_app.api.deps import DbDep, StudyDep
from study_app.api.sessions import RobotDep
from study_app.models import Participant, StudySession, Task
from study_app.services.studies import protocol_of

router = APIRouter(prefix="/api/live", tags=["live"])


@lru_cache(maxsize=8)
def _world_json(map_ref: str) -> dict[str, Any]:
    from study_app.robot.world import load_world

    world = load_world(map_ref)
    boundary, *shelves = world.polygons
    return {
        "name": world.name,
        "bounds": list(world.bounds),
        "boundary": {"name": boundary.name, "points": [list(p) for p in boundary.points]},
        "shelves": [{"name": s.name, "points": [list(p) for p in s.points]} for s in shelves],
        "aisles": [
            {
                "name": a.name,
                "top": list(a.top),
                "bottom": list(a.bottom),
                "width_m": a.width_m,
            }
            for a in (world.aisle(n) for n in world.aisle_names)
        ],
        "places": [
            {
                "name": p.name,
                "x_m": p.pose.x_m,
                "y_m": p.pose.y_m,
                "theta_rad": p.pose.theta_rad,
                "kind": p.kind,
            }
            for p in (world.place(n) for n in world.place_names)
        ],
    }


class WorldOut(BaseModel):
    name: str
    bounds: list[float]
    boundary: dict[str, Any]
    shelves: list[dict[str, Any]]
    aisles: list[dict[str, Any]]
    places: list[dict[str, Any]]
    robot_radius_m: float


class LastTaskOut(BaseModel):
    task_id: int | None
    session_id: int | None
    participant_code: str | None
    session_position: int | None
    task_number: int | None
    aisle: str | None


@router.get("/world", response_model=WorldOut)
def get_world(study: StudyDep, _user: ApiUser) -> WorldOut:
    """The study's map for the top-down drawing (metres, y up)."""
    protocol = protocol_of(study)
    try:
        data = _world_json(str(protocol.robot.map))
    except ValueError as exc:
        raise HTTPException(status_code=500, detail=str(exc)) from exc
    return WorldOut(**data, robot_radius_m=protocol.robot.body.footprint_radius_m)


@router.get("/status")
def get_status(link: RobotDep, _user: ApiUser) -> dict[str, Any]:
    """Is the robot controller connected, what is it doing."""
    return link.status()


def last_task(db: Session, study_id: int) -> LastTaskOut:
    statement = (
        select(Task, StudySession, Participant)
        .join(StudySession, col(StudySession.id) == Task.session_id)
        .join(Participant, col(Participant.id) == StudySession.participant_id)
        .where(Participant.study_id == study_id, Task.status == "done")
        .order_by(col(Task.ended_at).desc(), col(Task.id).desc())
        .limit(1)
    )
    row = db.exec(statement).first()
    if row is None:
        return LastTaskOut(
            task_id=None,
            session_id=None,
            participant_code=None,
            session_position=None,
            task_number=None,
            aisle=None,
        )
    task, session, participant = row
    return LastTaskOut(
        task_id=task.id,
        session_id=session.id,
        participant_code=participant.code,
        session_position=session.position,
        task_number=task.number,
        aisle=task.aisle,
    )


@router.get("/last-task", response_model=LastTaskOut)
def get_last_task(db: DbDep, study: StudyDep, _user: ApiUser) -> LastTaskOut:
    """The task that finished last (its telemetry: ``GET /api/tasks/{id}/telemetry``)."""
    assert study.id is not None
    return last_task(db, study.id)


LOGIN_RECHECK_S = 5.0  # a revoked login stops receiving within this time


def _logged_in(websocket: WebSocket) -> bool:
    with Session(websocket.app.state.engine) as db:
        return user_of_connection(websocket, db) is not None


def origin_allowed(websocket: WebSocket) -> bool:
    """True when the socket is opened by a page of this server (same host and port)."""
    origin = websocket.headers.get("origin")
    if origin is None:
        return True  # not a browser (browsers always send Origin on WebSockets)
    parts = urlsplit(origin)
    if parts.scheme not in ("http", "https"):
        return False
    if parts.netloc.lower() == websocket.headers.get("host", "").lower():
        return True
    # Behind a reverse proxy the Host may be rewritten; the public address is ours too.
    public = websocket.app.state.settings.public_base_url
    return bool(public) and urlsplit(public)._replace(
        path="", query="", fragment=""
    ) == parts._replace(path="", query="", fragment="")


@router.websocket("/ws")
async def live_socket(websocket: WebSocket) -> None:
    """Stream status and samples to one dashboard page."""
    link = getattr(websocket.app.state, "robot_link", None)
    if not origin_allowed(websocket):
        await websocket.close(code=4403)
        return
    if link is None or not await run_in_threadpool(_logged_in, websocket):
        await websocket.close(code=4401)
        return
    blind = _blind.is_blind(websocket)
    await websocket.accept()
    queue = link.subscribe()

    async def drain_incoming() -> None:
        # The page sends nothing; reading notices a closed socket promptly.
        with contextlib.suppress(WebSocketDisconnect, RuntimeError):
            while True:
                await websocket.receive_text()

    reader = asyncio.get_running_loop().create_task(drain_incoming())
    checked_at = asyncio.get_running_loop().time()
    try:
        while not reader.done():
            loop_time = asyncio.get_running_loop().time()
            if loop_time - checked_at > LOGIN_RECHECK_S:
                checked_at = loop_time
                if not await run_in_threadpool(_logged_in, websocket):
                    await websocket.close(code=4401)
                    break
            try:
                message = await asyncio.wait_for(queue.get(), 1.0)
            except TimeoutError:
                continue
            batch = [message]
            while not queue.empty():
                batch.append(queue.get_nowait())
            # Fast robots send samples faster than a page can draw: keep only the newest.
            samples = [m for m in batch if m.get("type") == "sample"]
            others = [m for m in batch if m.get("type") != "sample"]
            for item in others + samples[-1:]:
                await websocket.send_json(_blind.live_message(item, blind=blind))
    except (WebSocketDisconnect, RuntimeError):
        pass
    finally:
        link.unsubscribe(queue)
        reader.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await reader

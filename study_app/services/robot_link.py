"""The app's one link to the robot controller: commands, events, storage, live broadcast.

`RobotLink` owns the `RobotClient` (in-process simulator or remote controller) for the life of
the app. A background task reads the client's events in order:

- ``telemetry`` samples of a running task are buffered and broadcast to the live view;
- ``arrived`` is recorded on the ``go_to`` command that asked for it;
- ``task_done`` stores the task's telemetry and crossing metrics, checks the condition, flags
  the task if needed and moves the session on (``session_runner.complete_task``), then sends the
  robot to the next task's place;
- ``fault`` for a running task and ``connection_lost`` during a task fail and flag the task;
- ``connection_lost`` / ``connection_restored`` / ``heartbeat`` update the connection status,
  which is broadcast twice a second so a dashboard sees a drop within 2 s.

Session steps (``session_runner``) and event handling are serialised by `RobotLink.lock`: a
route takes the lock, runs the step, commits, and only then can the next event be handled, so a
fast robot's ``task_done`` never overtakes the commit of the ``start_task`` that caused it.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from typing import Any

from sqlalchemy.engine import Engine
from sqlmodel import Session

from study_app.models import RobotCommand, utcnow
from study_app.robot.link.interface import RobotClient, RobotError, RobotEvent

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class RobotLinkConfig:
    """Timing of the link (the drop itself is detected by the client)."""

    command_timeout_s: float = 10.0
    status_interval_s: float = 0.5
    # No heartbeat or other event for this long while "connected" counts as a stale link.
    stale_after_s: float = 2.0
    subscriber_queue_size: int = 200

    def __post_init__(self) -> None:
        for name in ("command_timeout_s", "status_interval_s", "stale_after_s"):
            if getattr(self, name) <= 0:
                raise ValueError(f"RobotLinkConfig.{name} must be > 0")
        if self.subscriber_queue_size < 1:
            raise ValueError("RobotLinkConfig.subscriber_queue_size must be >= 1")


@dataclass
class ActiveTask:
    """The task whose telemetry is being collected."""

    task_ref: str
    task_id: int
    session_id: int
    samples: list[dict[str, Any]] = field(default_factory=list)


class RobotUnavailableError(RuntimeError):
    """A command the robot refused or did not acknowledge; the message says which and why."""


class RobotLink:
    """Owner of the robot client; see the module docstring."""

    def __init__(
        self,
        *,
        client: RobotClient,
        engine: Engine,
        config: RobotLinkConfig | None = None,
    ) -> None:
        self.client = client
        self.engine = engine
        self.config = config or RobotLinkConfig()
        self.lock = asyncio.Lock()
        self.active: ActiveTask | None = None
        self.last_sample: dict[str, Any] | None = None
        self.last_state: dict[str, Any] = {}
        self.place: str | None = None
        self.connect_error: str | None = None
        self._last_event_at: float | None = None
        self._lost = False
        self._subscribers: set[asyncio.Queue[dict[str, Any]]] = set()
        self._tasks: list[asyncio.Task[None]] = []
        self._started = False

    # ------------------------------------------------------------------------ lifecycle
    async def start(self) -> None:
        """Connect the client (a failure is shown as 'not connected') and start listening."""
        if self._started:
            return
        self._started = True
        try:
            await self.client.connect()
            self._last_event_at = time.monotonic()
        except Exception as exc:  # shown on the dashboard; the app keeps serving
            self.connect_error = f"{type(exc).__name__}: {exc}"
            logger.warning("robot controller not reachable: %s", exc)
        loop = asyncio.get_running_loop()
        self._tasks.append(loop.create_task(self._consume()))
        await self._recover()
        self._tasks.append(loop.create_task(self._status_ticker()))

    async def _recover(self) -> None:
        from study_app.services import session_runner

        try:
            async with self.lock:
                await session_runner.recover_after_restart(link=self)
        except Exception:  # no database yet (first start): nothing to recover
            logger.info("no running sessions recovered", exc_info=True)

    async def close(self) -> None:
        """Close the client and stop the background tasks."""
        for task in self._tasks:
            task.cancel()
        with contextlib.suppress(Exception):
            await self.client.close()
        for task in self._tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task
        self._tasks.clear()

    # ------------------------------------------------------------------------ status
    @property
    def connected(self) -> bool:
        return self.client.connected and not self._lost

    def status(self) -> dict[str, Any]:
        """Connection status for the dashboard (never the condition: blind mode)."""
        age = None if self._last_event_at is None else time.monotonic() - self._last_event_at
        connected = self.connected
        stale = connected and age is not None and age > self.config.stale_after_s
        state = self.last_state
        return {
            "type": "status",
            "connected": connected and not stale,
            "state": "stale" if stale else ("connected" if connected else "disconnected"),
            "last_event_age_s": None if age is None else round(age, 2),
            "controller": state.get("controller"),
            "activity": state.get("activity"),
            "place": self.place,
            "task_ref": None if self.active is None else self.active.task_ref,
            "task_id": None if self.active is None else self.active.task_id,
            "session_id": None if self.active is None else self.active.session_id,
            "error": self.connect_error if not connected else None,
        }

    # ------------------------------------------------------------------------ live view
    def subscribe(self) -> asyncio.Queue[dict[str, Any]]:
        """A queue receiving every live message from now on (status first)."""
        queue: asyncio.Queue[dict[str, Any]] = asyncio.Queue(self.config.subscriber_queue_size)
        queue.put_nowait(self.status())
        if self.last_sample is not None:
            queue.put_nowait(self._sample_message(self.last_sample))
        self._subscribers.add(queue)
        return queue

    def unsubscribe(self, queue: asyncio.Queue[dict[str, Any]]) -> None:
        self._subscribers.discard(queue)

    def broadcast(self, message: dict[str, Any]) -> None:
        """Send ``message`` to every subscriber; a slow one loses its oldest messages."""
        for queue in list(self._subscribers):
            if queue.full():
                with contextlib.suppress(asyncio.QueueEmpty):
                    queue.get_nowait()
            queue.put_nowait(message)

    def notify_session(self, session_id: int | None) -> None:
        """Tell the dashboards that a session's state changed (they reload their panel)."""
        self.broadcast({"type": "session", "session_id": session_id})

    def _sample_message(self, sample: dict[str, Any]) -> dict[str, Any]:
        active = self.active
        return {
            "type": "sample",
            "task_id": None if active is None else active.task_id,
            "session_id": None if active is None else active.session_id,
            "sample": sample,
        }

    # ------------------------------------------------------------------------ commands
    async def send(
        self,
        *,
        db: Session,
        kind: str,
        payload: dict[str, Any],
        call: Callable[[], Awaitable[dict[str, Any]]],
        session_id: int | None = None,
        task_id: int | None = None,
    ) -> RobotCommand:
        """Send one command, record it with its acknowledgement in ``db`` (flushed).

        Raises `RobotUnavailableError` after recording a refused or unanswered command; the caller
        commits either way, so the attempt is kept.
        """
        command = RobotCommand(session_id=session_id, task_id=task_id, kind=kind, payload=payload)
        problem: str | None = None
        if not self.connected:
            problem = "the robot controller is not connected"
        else:
            try:
                ack = await asyncio.wait_for(call(), self.config.command_timeout_s)
            except TimeoutError:
                problem = f"no acknowledgement within {self.config.command_timeout_s:g} s"
            except RobotError as exc:
                problem = str(exc)
            else:
                command.ack = _jsonable(ack)
                command.acked_at = utcnow()
                command.ok = True
        if problem is not None:
            command.ok = False
            command.ack = {"error": problem}
        db.add(command)
        db.flush()
        if problem is not None:
            raise RobotUnavailableError(f"{kind}: {problem}")
        return command

    def begin_task(self, *, task_ref: str, task_id: int, session_id: int) -> None:
        """Collect the telemetry of ``task_ref`` from now on."""
        self.active = ActiveTask(task_ref=task_ref, task_id=task_id, session_id=session_id)

    def end_task(self) -> list[dict[str, Any]]:
        """Stop collecting; the samples collected."""
        active, self.active = self.active, None
        return [] if active is None else active.samples

    # ------------------------------------------------------------------------ events
    async def _status_ticker(self) -> None:
        while True:
            await asyncio.sleep(self.config.status_interval_s)
            self.broadcast(self.status())

    async def _consume(self) -> None:
        from study_app.services import session_runner

        async for event in self.client.events():
            self._last_event_at = time.monotonic()
            try:
                if event.kind == "telemetry":
                    self._on_telemetry(event)
                    continue
                if event.kind == "heartbeat":
                    self.last_state = dict(event.payload)
                    self.place = self.last_state.get("place", self.place)
                    continue
                async with self.lock:
                    await session_runner.handle_robot_event(link=self, event=event)
            except Exception:  # one bad event must not stop the link
                logger.exception("handling robot event %s failed", event.kind)
            if event.kind in ("connection_lost", "connection_restored"):
                self.broadcast(self.status())

    def _on_telemetry(self, event: RobotEvent) -> None:
        sample = event.payload.get("sample", event.payload)
        if not isinstance(sample, dict):
            return
        if "activity" in event.payload:
            self.last_state["activity"] = event.payload["activity"]
        active = self.active
        if active is not None and event.payload.get("task_ref") == active.task_ref:
            active.samples.append(sample)
        self.last_sample = sample
        self.broadcast(self._sample_message(sample))

    def mark_connection(self, *, lost: bool) -> None:
        """Record a drop or a reconnection reported by the client."""
        self._lost = lost
        if not lost:
            self.connect_error = None

    def new_db(self) -> Session:
        """A database session on the app's engine (for event handling)."""
        return Session(self.engine)


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, float) and value != value:  # NaN is not JSON
        return None
    return value


def build_robot_client(
    *,
    settings: Any,
    engine: Engine,
    realtime: bool = True,
    perception_level: str | None = None,
) -> RobotClient:
    """The robot the settings ask for: remote at ``robot_url``, else the simulator in the
    current study's map with its protocol's robot parameters (the default protocol's if the
    database has no study yet). ``perception_level`` overrides the protocol's
    ``perception.level`` of the simulated robot (the rehearsal runs the fast ``model``)."""
    from study_app.protocol import load_protocol
    from study_app.robot.link.client import make_robot_client
    from study_app.robot.world import load_world
    from study_app.services.studies import current_study, protocol_of

    protocol = None
    try:
        with Session(engine) as db:
            study = current_study(db=db)
            if study is not None:
                protocol = protocol_of(study)
    except Exception:  # no database yet: the app still serves /healthz
        logger.warning("no study in the database; the robot uses the default protocol")
    if protocol is None:
        protocol = load_protocol(settings.protocol_path).protocol
    robot = protocol.robot
    params = robot.params()
    if perception_level is not None:
        # validated like a protocol value: an unknown level is refused here
        perception = type(params.perception).model_validate(
            {**params.perception.model_dump(), "level": perception_level}
        )
        params = params.model_copy(update={"perception": perception})
    return make_robot_client(
        robot_url=settings.robot_url,
        world=load_world(robot.map),
        params=params,
        realtime=realtime,
    )

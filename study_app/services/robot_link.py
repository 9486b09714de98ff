"""The app's one link to the robot controller: commands, events, live broadcast.

`RobotLink` owns the `RobotClient` (in-process simulator or remote controller) for the life of
the app. A background task reads the client's events in order:

- ``telemetry`` samples of a running task are buffered and broadcast to the live view;
- ``heartbeat`` updates the controller state shown on the dashboard;
- every other event (``arrived``, ``task_done``, ``fault``, ``connection_lost`` ...) goes to the
  ``on_event`` callback the app's lifespan gives the link (``services.sessions.events``), run
  in a worker thread so its database work never blocks the event loop;
- the connection status is broadcast twice a second so a dashboard sees a drop within 2 s.

The link knows nothing about sessions: it gets its two callbacks (``on_event``, ``on_start``)
from the app, so there is no import cycle with the state machine. Session steps and event
handling are serialised by `RobotLink.lock` (a thread lock): a step takes it in its worker
thread, sends its commands (`call` runs them on the event loop and waits for the reply),
commits, and only then can the next event be handled - a fast robot's ``task_done`` never
overtakes the commit of the ``start_task`` that caused it.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import threading
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from typing import Any

import anyio.to_thread
from sqlalchemy.engine import Engine
from sqlmodel import Session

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


EventHandler = Callable[["RobotLink", RobotEvent], None]
StartHandler = Callable[["RobotLink"], object]


def _ignore_event(_link: RobotLink, _event: RobotEvent) -> None:
    return None


def _nothing_to_recover(_link: RobotLink) -> None:
    return None


class RobotLink:
    """Owner of the robot client; see the module docstring."""

    def __init__(
        self,
        *,
        client: RobotClient,
        engine: Engine,
        config: RobotLinkConfig | None = None,
        on_event: EventHandler = _ignore_event,
        on_start: StartHandler = _nothing_to_recover,
    ) -> None:
        self.client = client
        self.engine = engine
        self.config = config or RobotLinkConfig()
        self.on_event = on_event
        self.on_start = on_start
        # A thread lock: steps run in worker threads, events are handled in worker threads.
        self.lock = threading.Lock()
        self._loop: asyncio.AbstractEventLoop | None = None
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
        self._loop = asyncio.get_running_loop()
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
        try:
            await anyio.to_thread.run_sync(self._locked, self.on_start)
        except Exception:  # no database yet (first start): nothing to recover
            logger.info("no running sessions recovered", exc_info=True)

    def _locked(self, work: Callable[..., object], *args: Any) -> None:
        with self.lock:
            work(self, *args)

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
        """Send ``message`` to every subscriber; a slow one loses its oldest messages.

        Safe from worker threads: the queues are only touched on the event loop.
        """
        loop = self._loop
        if loop is not None and not _on_loop(loop):
            with contextlib.suppress(RuntimeError):  # the loop closed: nobody is listening
                loop.call_soon_threadsafe(self._broadcast_here, message)
            return
        self._broadcast_here(message)

    def _broadcast_here(self, message: dict[str, Any]) -> None:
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
    def call(self, command: Callable[[], Awaitable[dict[str, Any]]]) -> dict[str, Any]:
        """Run one robot command from a worker thread and wait for its acknowledgement.

        The command runs on the event loop (where the client lives) with the command timeout.
        Raises `RobotUnavailableError` when the robot is not connected, refuses or does not
        answer in time; returns the acknowledgement, made JSON-able.
        """
        if not self.connected:
            raise RobotUnavailableError("the robot controller is not connected")
        loop = self._loop
        if loop is None:
            raise RobotUnavailableError("the robot link is not running")
        if _on_loop(loop):
            raise RuntimeError("RobotLink.call blocks: call it from a worker thread")
        future = asyncio.run_coroutine_threadsafe(self._acknowledged(command), loop)
        return future.result()

    async def _acknowledged(
        self, command: Callable[[], Awaitable[dict[str, Any]]]
    ) -> dict[str, Any]:
        try:
            ack = await asyncio.wait_for(command(), self.config.command_timeout_s)
        except TimeoutError as exc:
            raise RobotUnavailableError(
                f"no acknowledgement within {self.config.command_timeout_s:g} s"
            ) from exc
        except RobotError as exc:
            raise RobotUnavailableError(str(exc)) from exc
        result: dict[str, Any] = _jsonable(ack)
        return result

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
                await anyio.to_thread.run_sync(self._locked, self.on_event, event)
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


def _on_loop(loop: asyncio.AbstractEventLoop) -> bool:
    try:
        return asyncio.get_running_loop() is loop
    except RuntimeError:
        return False


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, float) and value != value:  # NaN is not JSON
        return None
    return value


def build_robot_client(*, settings: Any, engine: Engine, realtime: bool = True) -> RobotClient:
    """The robot the settings ask for: remote at ``robot_url``, else the simulator in the
    current study's map with its protocol's robot parameters (the default protocol's if the
    database has no study yet)."""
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
    return make_robot_client(
        robot_url=settings.robot_url,
        world=load_world(robot.map),
        params=params,
        # STUDY_APP_ROBOT_SPEED=fast: the simulator as fast as the CPU allows (demos, load).
        realtime=realtime and getattr(settings, "robot_speed", "realtime") != "fast",
    )

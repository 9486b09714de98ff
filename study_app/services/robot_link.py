"""The app's one link to the robot controller: commands, events, live broadcast.

`RobotLink` owns the `RobotClient` (in-process simulator or remote controller) for the life of
the app. A background task reads the client's events in order:

- ``telemetry`` samples of a running task are buffered and broadcast to the live view;
- ``heartbeat`` updates the controller state shown on the dashboard;
- every other event (``arrived``, ``task_done``, ``fault``, ``connection_lost`` ...) goes to the
  ``on_event`` callback the app's lifespan gives the link (``services.sessions.events``), run
  in a worker thread so its database work never blocks the event loop;
- the connection status is broadcast twice a second so a dashboard sees a drop within 2 s.

Before the session code sees an event, the link's edge (the functions under "the link's
edge" below; ``docs/robot-protocol.md``, "What the app checks") holds the app to what the
protocol document promises: a ``task_done`` for a task that is not running, or one that comes
before the crossing, is refused; missing or partial crossing metrics are computed from the
stored telemetry with the one `crossing_metrics` function; a ``fault`` without ``task_ref``
fails the running task; messages the client refused (``message_refused``) and events lost for
good (``events_missed``) go to the audit log and flag the task they belong to; another
controller instance answering (a restart or a swapped robot) is recorded and shown.

When the link drops during a task, the task fails at once, but its telemetry is *held*
(`RobotLink.held`): the robot runs the crossing to its end and replays its events when the link
is back. A late ``task_done`` of the held task is handed on (marked ``late``) only when it is
genuine - the same controller instance, within ``late_result_window_s`` of the drop, no events
lost, the telemetry whole and continuous across the drop (`late_report_problem`) - and the
session code then asks the state machine whether the task still waits for it
(``accept_late_result``: not repeated, stopped or aborted since). Every refusal is audited
(``task.late_result_refused``).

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
import itertools
import logging
import math
import threading
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import anyio.to_thread
from sqlalchemy.engine import Engine
from sqlmodel import Session

from study_app.models import utcnow
from study_app.robot.link.interface import (
    ConnectionLost,
    ConnectionRestored,
    EventsMissed,
    Fault,
    Heartbeat,
    MessageRefused,
    RobotClient,
    RobotError,
    RobotEvent,
    Stopped,
    TaskDone,
    Telemetry,
)

logger = logging.getLogger(__name__)


# A sample older than this, with no task running, is not shown to a page that opens (s).
FRESH_SAMPLE_S = 1.0


@dataclass(frozen=True)
class RobotLinkConfig:
    """Timing of the link (the drop itself is detected by the client)."""

    command_timeout_s: float = 10.0
    status_interval_s: float = 0.5
    # No heartbeat or other event for this long while "connected" counts as a stale link.
    stale_after_s: float = 2.0
    subscriber_queue_size: int = 200
    # How long after a drop the robot's own report of the task that was running still counts
    # (the rest of a crossing is ~20 s; reconnection takes at most a few seconds more).
    late_result_window_s: float = 120.0

    def __post_init__(self) -> None:
        for name in (
            "command_timeout_s",
            "status_interval_s",
            "stale_after_s",
            "late_result_window_s",
        ):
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
    # Protocol problems seen during the task (refused messages, lost events): they flag it.
    problems: list[str] = field(default_factory=list)
    # The controller instance that runs it (a late report must come from the same one).
    instance_id: str | None = None
    # Set when the link dropped during the task (`RobotLink.held`): when, how many samples
    # had come, whether events of the task were lost for good afterwards.
    lost_at_s: float | None = None  # time.monotonic()
    samples_before_drop: int = 0
    events_missed: bool = False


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
        # The task whose link dropped while the robot drove it: its telemetry is kept for the
        # robot's late report (see the module docstring).
        self.held: ActiveTask | None = None
        self.last_sample: dict[str, Any] | None = None
        self._last_sample_at = 0.0  # monotonic
        self.last_state: dict[str, Any] = {}
        self.place: str | None = None
        self.connect_error: str | None = None
        self._last_event_at: float | None = None
        self._lost = False
        self._subscribers: set[asyncio.Queue[dict[str, Any]]] = set()
        self._session_subscribers: set[asyncio.Queue[dict[str, Any]]] = set()
        self._tasks: list[asyncio.Task[None]] = []
        self._started = False
        # The controller instance last connected, and the last protocol problems (shown on the
        # dashboard beside the connection state).
        self.instance_id: str | None = None
        self.instance_changed: dict[str, Any] | None = None
        self.problems: list[dict[str, Any]] = []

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
            "instance_id": self.client.instance_id,
            "instance_changed": self.instance_changed,
            "problems": self.problems[-5:],
        }

    # ------------------------------------------------------------------------ live view
    def subscribe(self) -> asyncio.Queue[dict[str, Any]]:
        """A queue receiving every live message from now on (status first)."""
        queue: asyncio.Queue[dict[str, Any]] = asyncio.Queue(self.config.subscriber_queue_size)
        queue.put_nowait(self.status())
        # The newest sample draws the page at once - unless it is an old one: after a task the
        # robot goes quiet, and the previous participant's last crossing stayed on the next
        # session's page as if it were now.
        fresh = time.monotonic() - self._last_sample_at <= FRESH_SAMPLE_S
        if self.last_sample is not None and (self.active is not None or fresh):
            queue.put_nowait(self._sample_message(self.last_sample))
        self._subscribers.add(queue)
        return queue

    def subscribe_sessions(self) -> asyncio.Queue[dict[str, Any]]:
        """A queue receiving only the "a session changed" messages (`notify_session`).

        A long poll waits for these alone: fed every telemetry sample too, it woke for each
        of a fast simulated robot's ~1000 samples a second and dropped session messages when
        its queue overflowed. Unsubscribe with `unsubscribe`.
        """
        queue: asyncio.Queue[dict[str, Any]] = asyncio.Queue(self.config.subscriber_queue_size)
        self._session_subscribers.add(queue)
        return queue

    def unsubscribe(self, queue: asyncio.Queue[dict[str, Any]]) -> None:
        self._subscribers.discard(queue)
        self._session_subscribers.discard(queue)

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
        queues = list(self._subscribers)
        if message.get("type") == "session":
            queues += self._session_subscribers
        for queue in queues:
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
        """Collect the telemetry of ``task_ref`` from now on.

        A crossing still held from a lost link no longer counts: the robot runs one task at a
        time, so a new task (or the repeat of the held one) means that crossing is over."""
        if self.held is not None:
            logger.info("the held crossing of %s is dropped: a task starts", self.held.task_ref)
            self.held = None
        self.active = ActiveTask(
            task_ref=task_ref,
            task_id=task_id,
            session_id=session_id,
            instance_id=self.client.instance_id,
        )

    def end_task(self) -> list[dict[str, Any]]:
        """Stop collecting; the samples collected."""
        active, self.active = self.active, None
        return [] if active is None else active.samples

    def hold_task(self) -> ActiveTask | None:
        """The link dropped: keep the running task's telemetry for the robot's late report."""
        active, self.active = self.active, None
        if active is not None:
            active.lost_at_s = time.monotonic()
            active.samples_before_drop = len(active.samples)
            self.held = active
        return active

    def take_samples(self, task_ref: str) -> list[dict[str, Any]]:
        """The samples of ``task_ref``, running or held; it is no longer collected."""
        if self.active is not None and self.active.task_ref == task_ref:
            return self.end_task()
        if self.held is not None and self.held.task_ref == task_ref:
            held, self.held = self.held, None
            return held.samples
        return []

    def _collecting(self, task_ref: str | None) -> ActiveTask | None:
        """The running or held task whose events carry ``task_ref`` (None: none)."""
        for task in (self.active, self.held):
            if task is not None and task_ref == task.task_ref:
                return task
        return None

    # ------------------------------------------------------------------------ events
    async def _status_ticker(self) -> None:
        while True:
            await asyncio.sleep(self.config.status_interval_s)
            self.broadcast(self.status())

    async def _consume(self) -> None:
        async for event in self.client.events():
            self._last_event_at = time.monotonic()
            try:
                if isinstance(event, Telemetry):
                    self._on_telemetry(event)
                    continue
                if isinstance(event, Heartbeat):
                    self.last_state = dict(event.state)
                    self.place = self.last_state.get("place", self.place)
                    continue
                await anyio.to_thread.run_sync(self._locked, RobotLink._handle_at_edge, event)
                if isinstance(event, ConnectionRestored) and event.first_contact:
                    # The robot came up after the app: recover running sessions now.
                    await self._recover()
            except Exception:  # one bad event must not stop the link
                logger.exception("handling robot event %s failed", event.kind)
            if event.kind in ("connection_lost", "connection_restored"):
                self.broadcast(self.status())

    def _on_telemetry(self, event: Telemetry) -> None:
        sample = event.sample
        self.last_state["activity"] = event.activity
        collecting = self._collecting(event.task_ref)
        if collecting is not None and (
            collecting is self.active or collecting.instance_id == self.client.instance_id
        ):
            collecting.samples.append(sample)
        self.last_sample = sample
        self._last_sample_at = time.monotonic()
        self.broadcast(self._sample_message(sample))

    # ------------------------------------------------------------------ the link's edge
    # What the protocol document promises the app does with a robot's events, before the
    # session code (``on_event``) sees them; runs in the event's worker thread, lock held.
    def _handle_at_edge(self, event: RobotEvent) -> None:
        if isinstance(event, MessageRefused | EventsMissed):
            self._on_protocol_problem(event)
            return
        if isinstance(event, ConnectionRestored):
            self._on_restored(event)
        if isinstance(event, ConnectionLost):
            self.hold_task()
        checked = self._admit(event)
        if checked is None:
            return
        problems = self._task_problems(checked)
        self.on_event(self, checked)
        if problems:
            self._flag_task_problems(checked, problems)

    def _admit(self, event: RobotEvent) -> RobotEvent | None:
        """The event to hand to the session code, normalised; None when it is refused."""
        if isinstance(event, TaskDone):
            return self._admit_task_done(event)
        held = self.held
        if (
            isinstance(event, Fault | Stopped)
            and held is not None
            and self.active is None
            and event.task_ref in (None, held.task_ref)
        ):
            # The robot gave the held crossing up after all: no report of it will come.
            logger.info("the held crossing of %s ended with %s", held.task_ref, event.kind)
            self.held = None
        if isinstance(event, Fault) and event.task_ref is None and self.active is not None:
            # A fault that names no task concerns whatever runs: the running task fails with
            # the fault's text rather than staying "running" for ever.
            return replace(event, task_ref=self.active.task_ref)
        return event

    def _admit_task_done(self, event: TaskDone) -> TaskDone | Fault | None:
        active = self.active
        held = self.held
        if held is not None and event.task_ref == held.task_ref and active is None:
            return self._admit_late_task_done(event, held)
        if active is None or event.task_ref != active.task_ref:
            running = "no task is running" if active is None else f"{active.task_ref!r} is running"
            self._record_problem(
                action="robot.task_done_refused",
                reason=f"task_done for {event.task_ref!r} refused: {running}",
                task_id=None if active is None else active.task_id,
            )
            return None
        verdict = normalise_task_done(
            event, samples=active.samples, context=self._task_context(active.task_id)
        )
        if isinstance(verdict, str):
            self._record_problem(
                action="robot.task_done_refused",
                reason=f"task_done for {event.task_ref!r} refused: {verdict}",
                task_id=active.task_id,
            )
            # The session code fails the task with this text (it can be repeated).
            return Fault(
                message=f"task_done refused by the app: {verdict}", task_ref=event.task_ref
            )
        return verdict

    def _admit_late_task_done(self, event: TaskDone, held: ActiveTask) -> TaskDone | None:
        """The held task's report after a drop: handed on, marked ``late``, when genuine."""
        context = self._task_context(held.task_id)
        now_s = time.monotonic()
        reason = late_report_problem(
            event,
            held,
            instance_id=self.client.instance_id,
            now_s=now_s,
            window_s=self.config.late_result_window_s,
            context=context,
        )
        verdict: TaskDone | str | None = None
        if reason is None:
            verdict = normalise_task_done(event, samples=held.samples, context=context)
            if isinstance(verdict, str):
                reason = verdict
        if reason is not None or not isinstance(verdict, TaskDone):
            self.held = None
            self._record_problem(
                action="task.late_result_refused",
                reason=f"the late task_done for {event.task_ref!r} refused: {reason}",
                task_id=held.task_id,
            )
            return None
        lost_for_s = now_s - (held.lost_at_s or now_s)
        return replace(
            verdict,
            late={
                "lost_for_s": round(lost_for_s, 3),
                "samples_before_drop": held.samples_before_drop,
                "samples_after_drop": len(held.samples) - held.samples_before_drop,
                "instance_id": held.instance_id,
            },
        )

    def _task_context(self, task_id: int) -> TaskContext | None:
        try:
            with self.new_db() as db:
                return task_context(db=db, task_id=task_id)
        except Exception:  # no study or map: the robot's metrics are used as they are
            logger.warning("no context to compute the metrics of task %s", task_id, exc_info=True)
            return None

    def _task_problems(self, event: RobotEvent) -> list[str]:
        if not isinstance(event, TaskDone):
            return []
        active = self._collecting(event.task_ref)
        if active is None:
            return []
        problems = list(active.problems)
        if event.metrics_source == "app" and event.robot_metrics is not None:
            # Not a fault of the crossing: shown so the lab can fix its robot's metrics.
            logger.info("task %s: the robot's metrics were incomplete", event.task_ref)
        return problems

    def _flag_task_problems(self, event: RobotEvent, problems: list[str]) -> None:
        from study_app.models import StudySession, Task

        task_id = _task_id_of(getattr(event, "task_ref", None))
        if task_id is None:
            return
        summary = protocol_problem_summary(problems)
        with self.new_db() as db:
            task = db.get(Task, task_id)
            if task is None or task.status != "done":
                return
            check = dict(task.check or {})
            check["protocol_problems"] = problems[:50]
            task.check = check
            task.flag_reason = "; ".join(r for r in (task.flag_reason, summary) if r)[:1000]
            db.add(task)
            session = db.get(StudySession, task.session_id)
            if session is not None:
                reasons = [r for r in (session.flag_reason or "").split("\n") if r]
                line = f"task {task.number}: {summary}"
                if line not in reasons:
                    reasons.append(line)
                session.flag_reason = "\n".join(reasons)[:1000]
                db.add(session)
            db.commit()
        self.notify_session(None)

    def _on_protocol_problem(self, event: MessageRefused | EventsMissed) -> None:
        if isinstance(event, MessageRefused):
            reason = f"refused a message from the robot: {event.reason}"
            action = "robot.message_refused"
        else:
            reason = (
                f"{event.count} robot events after #{event.after_seq} were lost (the robot "
                "could not replay them)"
            )
            action = "robot.events_missed"
        active = self.active or self.held
        belongs = active is not None and event.task_ref in (None, active.task_ref)
        if active is not None and belongs:
            active.problems.append(reason)
            if isinstance(event, EventsMissed):
                active.events_missed = True
        self._record_problem(
            action=action,
            reason=reason,
            task_id=active.task_id if active is not None and belongs else None,
        )

    def _record_problem(self, *, action: str, reason: str, task_id: int | None) -> None:
        """Keep a protocol problem for the dashboard and write it to the audit log."""
        logger.warning("%s", reason)
        entry = {"action": action, "reason": reason[:500], "task_id": task_id}
        # The same problem ten times a second would flood the log: count repeats instead.
        if self.problems and self.problems[-1]["reason"] == entry["reason"]:
            self.problems[-1]["repeats"] = self.problems[-1].get("repeats", 1) + 1
            return
        self.problems = [*self.problems[-19:], entry]
        audit_link_problem(self, action=action, reason=reason, task_id=task_id)
        self.broadcast(self.status())

    def _on_restored(self, event: ConnectionRestored) -> None:
        self.instance_id = event.instance_id or self.client.instance_id
        if event.controller_restarted and event.previous_instance_id:
            self.instance_changed = {
                "from": event.previous_instance_id,
                "to": event.instance_id,
                "at": utcnow().isoformat(),
            }
            self._record_problem(
                action="robot.instance_changed",
                reason=(
                    f"another robot controller answered at the robot's address (instance "
                    f"{event.instance_id}, was {event.previous_instance_id}): it restarted or "
                    "a different robot is connected"
                ),
                task_id=None,
            )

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


# ------------------------------------------------------------------ the edge, as functions
@dataclass(frozen=True)
class TaskContext:
    """What the app knows of a task to compute its crossing metrics itself."""

    world: Any  # study_app.robot.world.World
    aisle: str
    condition: Any  # study_app.robot.types.Condition (the session's)
    robot_radius_m: float
    # study_app.robot.params.RobotParams: the protocol's robot, before the condition's
    # overrides (None: the defaults); the rotation the metrics judge comes from it
    params: Any = None


def _task_id_of(ref: Any) -> int | None:
    if isinstance(ref, str) and ref.startswith("task-") and ref[5:].isdigit():
        return int(ref[5:])
    return None


_worlds: dict[tuple[str, int | None], Any] = {}
_worlds_lock = threading.Lock()


def world_of(map_ref: str) -> Any:
    """The loaded map ``map_ref`` (a `World`), built once per version of its file.

    Building one (walls, lookup buckets, geometry checks) took ~25 ms, and every stored task
    needs it; a world is only read after it is built. A map file changed on disk (its
    modification time) is loaded again.
    """
    from study_app.robot.world import load_world

    path = Path(map_ref)
    stamp = path.stat().st_mtime_ns if path.is_file() else None
    key = (map_ref, stamp)
    with _worlds_lock:
        world = _worlds.get(key)
    if world is None:
        world = load_world(map_ref)
        with _worlds_lock:
            _worlds[key] = world
    return world


def task_context(*, db: Session, task_id: int) -> TaskContext | None:
    """The map, aisle, condition and robot radius of a task (None if it is gone)."""
    from study_app.models import Participant, Study, StudySession, Task
    from study_app.robot.types import Condition
    from study_app.services.studies import design_of, protocol_of

    task = db.get(Task, task_id)
    if task is None:
        return None
    session = db.get(StudySession, task.session_id)
    participant = None if session is None else db.get(Participant, session.participant_id)
    study = None if participant is None else db.get(Study, participant.study_id)
    if session is None or study is None:
        return None
    levels = dict(session.condition_levels or {})
    design = design_of(study)
    try:
        overrides = design.overrides_for(levels)
    except ValueError:
        return None  # levels the design does not know: the robot's metrics are used as they are
    robot = protocol_of(study).robot
    return TaskContext(
        world=world_of(robot.map),
        aisle=task.aisle,
        condition=Condition(label=design.full_label(levels), overrides=tuple(overrides.items())),
        robot_radius_m=robot.params().body.footprint_radius_m,
        params=robot.params(),
    )


def normalise_task_done(
    event: TaskDone, *, samples: list[dict[str, Any]], context: TaskContext | None
) -> TaskDone | str:
    """The task_done to store, or why it is refused (a text).

    The app measures the crossing from the telemetry it stored with the one
    ``crossing_metrics`` function. A task_done is early - refused - when that telemetry shows
    neither the person getting past the robot nor the robot reaching its goal (the crossing
    never happened). When the robot sent no metrics or only some of them, the app's are
    stored and the robot's kept beside them under ``provenance``.
    """
    from study_app.robot.link.messages import METRIC_NAMES
    from study_app.robot.metrics import crossing_metrics
    from study_app.robot.params import RobotParams
    from study_app.robot.types import TelemetrySample

    robot_metrics = event.metrics
    complete = robot_metrics is not None and all(k in robot_metrics for k in METRIC_NAMES)
    if context is None:
        return event
    if len(samples) < 2:
        return (
            f"it came with {len(samples)} telemetry sample(s) of the task; the crossing cannot "
            "have happened"
        )
    condition = event.condition or context.condition
    try:
        # the robot the condition made: its rotation (angle, on or off) is what is judged
        planner = condition.params(context.params or RobotParams()).planner
        computed = crossing_metrics(
            [TelemetrySample.from_dict(s) for s in samples],
            world=context.world,
            aisle=event.aisle or context.aisle,
            condition=condition,
            robot_radius_m=context.robot_radius_m,
            rotation_angle_deg=planner.rotation_angle_deg,
            rotation_enabled=planner.rotation_enabled,
        )
    except (ValueError, KeyError) as exc:
        if complete:
            return event
        return f"its crossing metrics could not be computed from the telemetry: {exc}"
    duration_s = float(samples[-1]["t_s"]) - float(samples[0]["t_s"])
    if not (computed.person_got_past or _at_far_end(samples[-1], context)):
        return (
            f"it came after {duration_s:.1f} s and {len(samples)} samples, before the crossing "
            "was over (the telemetry shows neither the person getting past the robot nor the "
            "robot at the far end of the aisle)"
        )
    if complete:
        return event
    app_metrics = computed.to_dict()
    missing = [k for k in METRIC_NAMES if robot_metrics is None or k not in robot_metrics]
    app_metrics["provenance"] = {
        "computed_by": "app",
        "from_samples": len(samples),
        "robot_metrics": robot_metrics,
        "missing_from_robot": missing if robot_metrics is not None else None,
    }
    return replace(event, metrics=app_metrics, robot_metrics=robot_metrics, metrics_source="app")


def late_report_problem(
    event: TaskDone,
    held: ActiveTask,
    *,
    instance_id: str | None,
    now_s: float,
    window_s: float,
    context: TaskContext | None,
    max_gap_s: float = 1.0,
    max_speed_mps: float = 5.0,
) -> str | None:
    """None when a ``task_done`` that came after the link dropped during its task is the
    robot's genuine report of that crossing, else why not (a sentence).

    Genuine: the controller instance that ran the task sent it, within ``window_s`` of the
    drop; no event of the task was lost; the telemetry the app holds - the samples from before
    the drop and the replayed ones after it - is the whole crossing: as many samples as the
    robot says it sent, ``t_s`` rising with no hole longer than ``max_gap_s`` (10 Hz telemetry;
    a hole means samples are missing), no jump faster than ``max_speed_mps`` (the plausible
    range), and the aisle and condition the task was started with.
    """
    if held.instance_id is None or instance_id != held.instance_id:
        return (
            f"it came from another controller instance ({instance_id}) than the one that ran "
            f"the task ({held.instance_id}): that controller restarted or another robot answered"
        )
    age_s = now_s - (held.lost_at_s if held.lost_at_s is not None else now_s)
    if age_s > window_s:
        return (
            f"it came {age_s:.0f} s after the link was lost; a late report counts for "
            f"{window_s:g} s"
        )
    if held.events_missed:
        return "events of the task were lost for good while the link was down"
    if context is not None:
        if event.aisle is not None and event.aisle != context.aisle:
            return f"it names the {event.aisle} aisle; the task ran in the {context.aisle} aisle"
        if event.condition is not None and not event.condition.same_robot_as(context.condition):
            return (
                f"it ran the condition {event.condition.to_dict()}; the session's is "
                f"{context.condition.to_dict()}"
            )
    samples = held.samples
    if event.samples is not None and event.samples != len(samples):
        return (
            f"the robot says it sent {event.samples} samples of the task; {len(samples)} arrived "
            f"({held.samples_before_drop} before the drop)"
        )
    if len(samples) < 2:
        return f"only {len(samples)} telemetry sample(s) of the task arrived"
    for before, after in itertools.pairwise(samples):
        dt_s = float(after["t_s"]) - float(before["t_s"])
        if dt_s <= 0.0:
            return f"its telemetry's t_s went from {before['t_s']} to {after['t_s']} s"
        if dt_s > max_gap_s:
            return (
                f"its telemetry has a hole of {dt_s:.1f} s after t_s {before['t_s']} s (samples "
                "are missing)"
            )
        a, b = before.get("robot_pose") or {}, after.get("robot_pose") or {}
        jump_m = math.hypot(
            float(b.get("x_m", 0.0)) - float(a.get("x_m", 0.0)),
            float(b.get("y_m", 0.0)) - float(a.get("y_m", 0.0)),
        )
        if jump_m > max_speed_mps * dt_s + 0.3:
            return f"the robot jumped {jump_m:.2f} m in {dt_s:.1f} s at t_s {after['t_s']} s"
    span_s = float(samples[-1]["t_s"]) - float(samples[0]["t_s"])
    if event.duration_s is not None and abs(event.duration_s - span_s) > 1.0:
        return f"it says the task took {event.duration_s:g} s; its telemetry spans {span_s:.1f} s"
    return None


def _at_far_end(sample: dict[str, Any], context: TaskContext, *, margin_m: float = 0.5) -> bool:
    """The robot stands within ``margin_m`` of the end of the aisle (or past it)."""
    lane = context.world.aisle(context.aisle)
    pose = sample.get("robot_pose") or {}
    along_m, _ = lane.to_frame(float(pose.get("x_m", 0.0)), float(pose.get("y_m", 0.0)))
    return bool(along_m >= lane.length_m - margin_m)


def protocol_problem_summary(problems: list[str]) -> str:
    """One line for a task's flag: how many problems, and the first one."""
    first = problems[0]
    if len(problems) == 1:
        return f"robot protocol problem: {first}"
    return f"{len(problems)} robot protocol problems, the first: {first}"


def audit_link_problem(link: RobotLink, *, action: str, reason: str, task_id: int | None) -> None:
    """An audit log entry for a protocol problem (on the task if it concerns one)."""
    from sqlmodel import col, select

    from study_app.models import Study, Task
    from study_app.services import audit

    try:
        with link.new_db() as db:
            study = db.exec(select(Study).order_by(col(Study.id).desc())).first()
            task = db.get(Task, task_id) if task_id is not None else None
            audit.log(
                db,
                actor="robot",
                action=action,
                about=task or audit.ROBOT,
                study_id=study.id if study else None,
                details={"reason": reason[:500], "instance_id": link.client.instance_id},
            )
            db.commit()
    except Exception:  # no database yet: the log line above is all there is
        logger.warning("could not write %s to the audit log", action, exc_info=True)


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
        # STUDY_APP_ROBOT_SPEED=fast: the simulator as fast as the CPU allows (demos, load).
        realtime=realtime and getattr(settings, "robot_speed", "realtime") != "fast",
        token=getattr(settings, "robot_token", None),
    )

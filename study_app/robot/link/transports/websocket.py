"""`RemoteRobot`: a robot controller reached over a WebSocket.

It speaks the JSON protocol of ``docs/robot-protocol.md`` to ``study-app robot`` or a lab's real
robot: commands matched to their acks by id with a timeout, a heartbeat every second, a dropped
link noticed within 2 s (``connection_lost``), reconnection with back-off, and on reconnection
the last condition is sent again *before anything else*, then ``connection_restored``, then the
events missed while away.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
import uuid
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass
from typing import Any

from study_app.robot.link import messages as m
from study_app.robot.link.edge import EventEdge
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
    TaskSpec,
)
from study_app.robot.link.transports.common import (
    CLOSED,
    CommandRefusedError,
    check_configure_ack,
    configure_body,
    event_stream,
)
from study_app.robot.types import Condition

logger = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class RemoteTiming:
    """Timing rules of the remote link (see ``docs/robot-protocol.md``)."""

    ack_timeout_s: float = 5.0
    heartbeat_interval_s: float = 1.0
    # No message at all from the controller for this long = the link is down. Heartbeats are
    # answered within milliseconds, so 1.5 s of silence after a 1 s heartbeat is a dead link;
    # checked every `watchdog_period_s`, a drop is reported within 2 s.
    drop_timeout_s: float = 1.5
    watchdog_period_s: float = 0.1
    connect_timeout_s: float = 3.0
    reconnect_initial_delay_s: float = 0.1
    reconnect_max_delay_s: float = 2.0

    def __post_init__(self) -> None:
        for name in (
            "ack_timeout_s",
            "heartbeat_interval_s",
            "drop_timeout_s",
            "watchdog_period_s",
            "connect_timeout_s",
            "reconnect_initial_delay_s",
            "reconnect_max_delay_s",
        ):
            if getattr(self, name) <= 0:
                raise ValueError(f"RemoteTiming.{name} must be > 0")
        if self.drop_timeout_s <= self.heartbeat_interval_s:
            raise ValueError("RemoteTiming.drop_timeout_s must be longer than the heartbeat")


class _Link:
    """One WebSocket connection and its reader, heartbeat and watchdog tasks."""

    def __init__(self, ws: Any) -> None:
        self.ws = ws
        self.down = asyncio.Event()
        self.reason = ""
        self.tasks: list[asyncio.Task[None]] = []

    def fail(self, reason: str) -> None:
        if not self.down.is_set():
            self.reason = reason
            self.down.set()
            with contextlib.suppress(Exception):
                self.ws.transport.abort()


class RemoteRobot(RobotClient):
    """A robot controller reached over a WebSocket at ``url`` (``ws://host:port``).

    Parameters
    ----------
    url
        The controller's address.
    timing
        Acknowledgement timeout, heartbeat period, drop detection, reconnection back-off.
    client_id
        Identifies this client across reconnections (the controller lets the same client
        take over its old connection); a fresh one by default.
    client_name
        Shown in the controller's log.
    token
        The shared secret the controller asks for (``STUDY_APP_ROBOT_TOKEN``); sent in
        ``hello`` only when set.
    """

    def __init__(
        self,
        url: str,
        *,
        timing: RemoteTiming | None = None,
        client_id: str | None = None,
        client_name: str = "study-app",
        token: str | None = None,
    ) -> None:
        if not url.startswith(("ws://", "wss://")):
            raise ValueError(f"robot url must start with ws:// or wss://, got {url!r}")
        self.url = url
        self.timing = timing or RemoteTiming()
        self.client_id = client_id or uuid.uuid4().hex
        self.client_name = client_name
        self._token = token or None
        self._events: asyncio.Queue[Any] = asyncio.Queue()
        self._pending: dict[int, asyncio.Future[m.Ack]] = {}
        self._on_reply: dict[int, Callable[[m.Ack], None]] = {}
        self._next_id = 0
        self._link: _Link | None = None
        self._connected = False
        self._closed = False
        self._supervisor: asyncio.Task[None] | None = None
        self._condition: Condition | None = None
        self._instance_id: str | None = None
        self._last_seq = 0
        self._last_heard = 0.0
        self._task_in_progress: str | None = None
        self._lost_at: float | None = None
        self._lost_count = 0
        self._first_contact_pending = False
        self._edge = EventEdge()
        # Seq gap recovery: a resume is in flight / the last_seq a resume was asked for.
        self._resume_pending = False
        self._gap_resumed_for: int | None = None
        self._last_failure: str | None = None
        self.hello: dict[str, Any] = {}
        self._robot_revision: int | None = None  # from the last hello reply

    # ------------------------------------------------------------------------- public
    @property
    def connected(self) -> bool:
        return self._connected

    @property
    def condition(self) -> Condition | None:
        """The last condition asked for (sent again on every reconnection)."""
        return self._condition

    @property
    def robot_revision(self) -> int:
        """The protocol revision of the robot last connected (its hello reply's
        ``protocol_revision``, 1 when it does not say); ours before any hello."""
        return m.PROTOCOL_REVISION if self._robot_revision is None else self._robot_revision

    @property
    def instance_id(self) -> str | None:
        """The identity of the controller process last connected (changes on restart/swap)."""
        return self._instance_id

    async def connect(self) -> None:
        """Connect, then keep the link up in the background until `close`.

        If the controller cannot be reached, `RobotError` is raised *and* the client keeps
        trying with back-off, so a robot switched on after the app is connected when it comes
        up (a `ConnectionRestored` with ``first_contact`` says so). Called again while it
        keeps trying, it returns at once: watch ``connected`` or the events."""
        if self._closed:
            raise RobotError("the robot client is closed")
        if self._supervisor is not None:
            return
        loop = asyncio.get_running_loop()
        try:
            await self._open_link()
        except Exception as exc:
            self._lost_at = time.monotonic()
            self._first_contact_pending = True
            self._supervisor = loop.create_task(self._supervise())
            if isinstance(exc, RobotError):
                raise
            raise RobotError(f"cannot reach the robot controller at {self.url}: {exc}") from exc
        self._supervisor = loop.create_task(self._supervise())

    async def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._connected = False
        if self._supervisor is not None:
            self._supervisor.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._supervisor
        if self._link is not None:
            await self._shutdown_link(self._link, "client closed")
        self._fail_pending("the robot client was closed")
        self._events.put_nowait(CLOSED)

    async def configure(self, condition: Condition) -> dict[str, Any]:
        body = configure_body(condition, revision=self.robot_revision)
        # Remembered first: if the link drops before the ack, the reconnection sends it.
        self._condition = condition
        reply = await self._command("configure", condition=body)
        check_configure_ack(condition, reply, body)
        return reply

    async def go_to(self, place: str) -> dict[str, Any]:
        return await self._command("go_to", place=place)

    async def start_task(self, task: TaskSpec) -> dict[str, Any]:
        reply = await self._command("start_task", **task.to_dict())
        self._task_in_progress = task.task_ref
        return reply

    async def stop(self) -> dict[str, Any]:
        return await self._command("stop")

    async def heartbeat(self) -> dict[str, Any]:
        return await self._command("heartbeat")

    def events(self) -> AsyncIterator[RobotEvent]:
        return event_stream(self._events)

    # -------------------------------------------------------------------------- commands
    async def _command(self, message_type: str, **fields: Any) -> dict[str, Any]:
        link = self._link
        if not self._connected or link is None:
            raise RobotError(f"not connected to the robot controller at {self.url}")
        return (await self._request(link, message_type, **fields)).body()

    async def _request(
        self,
        link: _Link,
        message_type: str,
        *,
        timeout_s: float | None = None,
        on_reply: Callable[[m.Ack], None] | None = None,
        **fields: Any,
    ) -> m.Ack:
        """Send one command and wait for its ack. ``on_reply`` runs in the reader the moment
        the ack arrives, before any message behind it is read (the resume ack must take
        effect before the replayed events)."""
        self._next_id += 1
        message_id = self._next_id
        text = m.encode(m.command_message(message_type, message_id, **fields))
        future: asyncio.Future[m.Ack] = asyncio.get_running_loop().create_future()
        self._pending[message_id] = future
        if on_reply is not None:
            self._on_reply[message_id] = on_reply
        timeout_s = self.timing.ack_timeout_s if timeout_s is None else timeout_s
        try:
            try:
                await link.ws.send(text)
            except Exception as exc:
                link.fail(f"send failed: {exc}")
                raise RobotError(
                    f"{message_type}: the link to the robot controller is down"
                ) from exc
            try:
                reply = await asyncio.wait_for(future, timeout_s)
            except TimeoutError as exc:
                raise RobotError(
                    f"{message_type}: the robot controller did not acknowledge within "
                    f"{timeout_s:g} s"
                ) from exc
        finally:
            self._pending.pop(message_id, None)
            self._on_reply.pop(message_id, None)
        if not reply.ok:
            raise CommandRefusedError(f"the robot controller refused {message_type}: {reply.error}")
        return reply

    def _fail_pending(self, reason: str) -> None:
        for future in self._pending.values():
            if not future.done():
                future.set_exception(RobotError(reason))
        self._pending.clear()

    # ------------------------------------------------------------------------- the link
    async def _hello(self, link: _Link) -> m.HelloAck:
        fields: dict[str, Any] = {
            "protocol_version": m.PROTOCOL_VERSION,
            "client_id": self.client_id,
            "client": self.client_name,
        }
        if self._token is not None:
            fields["token"] = self._token
        reply = await self._request(link, "hello", **fields)
        try:
            checked = m.check_ack("hello", reply)
        except m.MessageError as exc:
            raise RobotError(
                f"the robot controller's hello reply breaks the protocol: {exc}"
            ) from None
        assert isinstance(checked, m.HelloAck)
        self.hello = reply.body()
        self._robot_revision = checked.protocol_revision or 1
        return checked

    async def _open_link(self) -> None:
        """Connect, say hello, re-send the condition, then resume the events."""
        from websockets.asyncio.client import connect

        ws = await asyncio.wait_for(
            connect(
                self.url,
                open_timeout=self.timing.connect_timeout_s,
                ping_interval=None,  # the protocol's heartbeats do this job
                close_timeout=1.0,
                max_size=m.MAX_MESSAGE_BYTES,
                proxy=None,
            ),
            self.timing.connect_timeout_s + 1.0,
        )
        link = _Link(ws)
        loop = asyncio.get_running_loop()
        self._last_heard = time.monotonic()
        link.tasks.append(loop.create_task(self._reader(link)))
        try:
            hello = await self._hello(link)
            instance_id = hello.instance_id
            previous = self._instance_id
            restarted = previous is not None and instance_id != previous
            if previous is None:
                # First contact: what the controller did before we came is not ours.
                self._last_seq = hello.state.last_seq
            elif restarted:
                # Another controller process (restarted, or a different robot on this
                # address): it numbers its events from 1 and its clock starts again.
                logger.warning(
                    "the robot controller at %s is another instance (%s, was %s)",
                    self.url,
                    instance_id,
                    previous,
                )
                self._last_seq = 0
                self._edge.reset()
            self._instance_id = instance_id
            # The rule of the protocol: the condition goes before anything else.
            resent = None
            condition_error = None
            if self._condition is not None:
                try:
                    # the robot that answered may speak another revision than the last one
                    body = configure_body(self._condition, revision=self.robot_revision)
                    reply = await self._request(link, "configure", condition=body)
                    check_configure_ack(self._condition, reply.body(), body)
                    resent = body
                except CommandRefusedError as exc:
                    # e.g. a task of another condition still runs: connect anyway and say so,
                    # rather than retrying for ever
                    condition_error = str(exc)
            self._link = link
            self._connected = True
            self._last_failure = None
            if self._lost_at is not None:
                downtime_s = time.monotonic() - self._lost_at
                self._lost_at = None
                self._events.put_nowait(
                    ConnectionRestored(
                        url=self.url,
                        condition_resent=resent,
                        condition_error=condition_error,
                        downtime_s=round(downtime_s, 3),
                        controller_restarted=restarted,
                        state=self.hello.get("state"),
                        instance_id=instance_id,
                        previous_instance_id=previous,
                        first_contact=self._first_contact_pending,
                    )
                )
                self._first_contact_pending = False
            await self._resume(link, self._last_seq)
        except BaseException:
            self._connected = False
            if self._link is link:
                self._link = None
            await self._shutdown_link(link, "handshake failed")
            raise
        link.tasks.append(loop.create_task(self._heartbeats(link)))
        link.tasks.append(loop.create_task(self._watchdog(link)))

    async def _resume(self, link: _Link, after_seq: int) -> None:
        """Ask for the events after ``after_seq``; report those the controller cannot replay."""

        def on_reply(reply: m.Ack) -> None:
            self._resume_pending = False
            if not reply.ok:
                return
            try:
                checked = m.check_ack("resume", reply)
            except m.MessageError as exc:
                self._events.put_nowait(MessageRefused(reason=str(exc), message_kind="ack"))
                return
            assert isinstance(checked, m.ResumeAck)
            if checked.missed > 0:
                self._events.put_nowait(
                    EventsMissed(
                        after_seq=after_seq, count=checked.missed, task_ref=self._task_in_progress
                    )
                )
                self._last_seq = max(self._last_seq, after_seq + checked.missed)

        self._resume_pending = True
        try:
            await self._request(link, "resume", after_seq=after_seq, on_reply=on_reply)
        finally:
            self._resume_pending = False

    async def _resume_gap(self, link: _Link, after_seq: int) -> None:
        try:
            await self._resume(link, after_seq)
        except RobotError as exc:
            logger.warning("resume after a gap in the events failed: %s", exc)

    async def _shutdown_link(self, link: _Link, reason: str) -> None:
        link.fail(reason)
        current = asyncio.current_task()
        for task in link.tasks:
            if task is not current:
                task.cancel()
        for task in link.tasks:
            if task is not current:
                with contextlib.suppress(asyncio.CancelledError, Exception):
                    await task

    async def _reader(self, link: _Link) -> None:
        from websockets.exceptions import ConnectionClosed

        try:
            async for raw in link.ws:
                self._last_heard = time.monotonic()
                try:
                    message = m.parse_server_message(raw)
                except m.MessageError as exc:
                    logger.warning("refused a message from the robot controller: %s", exc)
                    envelope = m.event_envelope(raw)
                    if envelope is not None:
                        # An event after all: it keeps its place in the seq sequence.
                        self._on_event(link, None, refused=(*envelope, str(exc)))
                        continue
                    self._events.put_nowait(
                        MessageRefused(
                            reason=f"the controller sent a bad message: {exc}",
                            task_ref=self._task_in_progress,
                        )
                    )
                    continue
                if isinstance(message, m.Ack):
                    hook = (
                        self._on_reply.pop(message.id, None)
                        if isinstance(message.id, int)
                        else None
                    )
                    if hook is not None:
                        hook(message)
                    future = self._pending.get(message.id) if isinstance(message.id, int) else None
                    if future is not None and not future.done():
                        future.set_result(message)
                    elif not message.ok:
                        logger.warning("robot controller error: %s", message.error)
                else:
                    self._on_event(link, message)
            link.fail("the controller closed the connection")
        except ConnectionClosed as exc:
            link.fail(f"connection closed ({exc})")
        except Exception as exc:
            link.fail(f"connection failed ({exc})")

    def _on_event(
        self,
        link: _Link,
        event: m.WireEvent | None,
        *,
        refused: tuple[str, int, str | None, str] | None = None,
    ) -> None:
        """One event in ``seq`` order: duplicates dropped, gaps resumed, payload checked.

        ``refused`` (kind, seq, task_ref, reason) stands for an event whose text was refused
        (not JSON: NaN, say); it counts in the sequence and is reported, never delivered.
        """
        seq = event.seq if event is not None else refused[1] if refused else 0
        if seq <= self._last_seq:
            return  # already delivered before a reconnection
        if seq > self._last_seq + 1:
            if self._resume_pending:
                return  # the replay that was asked for brings it again, in order
            if self._gap_resumed_for != self._last_seq:
                # A gap: ask for what is missing once; the replay brings this one again.
                self._gap_resumed_for = self._last_seq
                self._resume_pending = True  # from now: the events after the gap come again
                logger.warning(
                    "events %d..%d from the robot controller are missing; asking to resume",
                    self._last_seq + 1,
                    seq - 1,
                )
                link.tasks.append(
                    asyncio.get_running_loop().create_task(self._resume_gap(link, self._last_seq))
                )
                return
            # Asked already and still missing: the controller cannot replay them.
            self._events.put_nowait(
                EventsMissed(
                    after_seq=self._last_seq,
                    count=seq - self._last_seq - 1,
                    task_ref=self._task_in_progress,
                )
            )
        self._last_seq = seq
        typed: RobotEvent
        if event is None:
            assert refused is not None
            kind, _, ref, reason = refused
            typed = MessageRefused(
                reason=f"{kind} #{seq}: {reason}",
                message_kind=kind,
                seq=seq,
                task_ref=ref or self._task_in_progress,
            )
        else:
            typed = self._edge.admit(event.kind, event.payload, event.seq)
        if isinstance(typed, MessageRefused):
            logger.warning("refused a robot event: %s", typed.reason)
        elif typed.kind == "task_started":
            self._task_in_progress = typed.payload.get("task_ref")
        elif (
            typed.kind in ("task_done", "stopped")
            or isinstance(typed, Fault)
            and typed.task_ref in (None, self._task_in_progress)
        ):
            self._task_in_progress = None
        self._events.put_nowait(typed)

    async def _heartbeats(self, link: _Link) -> None:
        while not link.down.is_set():
            await asyncio.sleep(self.timing.heartbeat_interval_s)
            try:
                reply = await self._request(link, "heartbeat", timeout_s=self.timing.drop_timeout_s)
            except RobotError:
                continue  # the watchdog decides whether the link is down
            self._events.put_nowait(Heartbeat(state=dict(reply.body().get("state") or {})))

    async def _watchdog(self, link: _Link) -> None:
        while not link.down.is_set():
            await asyncio.sleep(self.timing.watchdog_period_s)
            silent_s = time.monotonic() - self._last_heard
            if silent_s > self.timing.drop_timeout_s:
                link.fail(f"no message from the controller for {silent_s:.1f} s")

    async def _supervise(self) -> None:
        while not self._closed:
            link = self._link
            if link is not None:
                await link.down.wait()
                self._mark_lost(link)
                await self._shutdown_link(link, link.reason)
                self._link = None
            delay_s = self.timing.reconnect_initial_delay_s
            while not self._closed:
                await asyncio.sleep(delay_s)
                try:
                    await self._open_link()
                    break
                except asyncio.CancelledError:
                    raise
                except Exception as exc:
                    failure = f"{type(exc).__name__}: {exc}"
                    if failure != self._last_failure:  # once per kind of failure, not per try
                        logger.warning("connecting to %s failed: %s", self.url, failure)
                        self._last_failure = failure
                delay_s = min(delay_s * 2.0, self.timing.reconnect_max_delay_s)

    def _mark_lost(self, link: _Link) -> None:
        self._connected = False
        self._lost_at = time.monotonic()
        self._lost_count += 1
        self._fail_pending(f"the connection to the robot controller was lost ({link.reason})")
        self._events.put_nowait(
            ConnectionLost(
                url=self.url,
                reason=link.reason,
                task_ref=self._task_in_progress,
                silent_s=round(time.monotonic() - self._last_heard, 3),
            )
        )

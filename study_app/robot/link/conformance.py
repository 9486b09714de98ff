"""Conformance checks of a robot controller against ``docs/robot-protocol.md``.

`run_checks` plays the study app's side over a real WebSocket - hello, resume, configure,
go_to, one task's crossing, heartbeats throughout, a deliberate drop and resume, stop, bad
messages, refused hellos - and returns one `CheckResult` per rule: passed or not, what was
measured, and for a failure the fix, in the words of the document. ``study-app robot-check``
prints them as a table; a lab runs it against its own robot before a study.

Everything the robot sends is checked with the app's own edge (`EventEdge`, the payload
models of ``messages``): a robot that passes is one the app will accept. The crossing is
measured from the telemetry with the app's ``crossing_metrics`` and checked with its
``check_condition``, so "passed" also means the task would be checked, not flagged
"could not be checked".
"""

from __future__ import annotations

import asyncio
import contextlib
import statistics
import time
import uuid
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

from study_app.robot.link import messages as m
from study_app.robot.link.edge import EventEdge
from study_app.robot.link.interface import MessageRefused, TaskDone, Telemetry
from study_app.robot.types import Condition

DOC = "docs/robot-protocol.md"


@dataclass
class CheckResult:
    """One rule of the protocol, checked."""

    name: str
    passed: bool
    detail: str
    fix: str | None = None
    skipped: bool = False
    seconds: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class CheckOptions:
    """What to ask the robot for, and how long to wait."""

    url: str
    token: str | None = None
    condition: Condition = field(
        default_factory=lambda: Condition.from_switches(rotation=True, slide=True)
    )
    task_place: str = "top_of_left_aisle"
    task_aisle: str = "left"
    other_place: str = "top_of_right_aisle"
    go_to_timeout_s: float = 120.0
    task_timeout_s: float = 180.0
    ack_timeout_s: float = 5.0
    # The store map and robot radius to measure the crossing with (the app's protocol).
    world: Any = None
    robot_radius_m: float = 0.27
    # The protocol's robot parameters (RobotParams) before the condition's overrides (None:
    # the defaults): the rotation the crossing is checked for comes from them
    params: Any = None

    def robot_params(self) -> Any:
        """The parameters the condition asks the robot to run with."""
        from study_app.robot.params import RobotParams

        return self.condition.params(self.params or RobotParams())


class CheckFailedError(Exception):
    """A rule broken: the message says what was seen, ``fix`` what to change."""

    def __init__(self, detail: str, fix: str) -> None:
        super().__init__(detail)
        self.fix = fix


@dataclass
class _Received:
    at: float
    kind: str
    seq: int
    payload: dict[str, Any]


class _Wire:
    """One WebSocket to the robot: commands matched to acks by id, events recorded."""

    def __init__(self, ws: Any, *, ack_timeout_s: float) -> None:
        self.ws = ws
        self.ack_timeout_s = ack_timeout_s
        self.events: list[_Received] = []
        self.bad: list[str] = []
        self.replies: dict[Any, m.Ack] = {}
        self._waiters: dict[Any, asyncio.Future[m.Ack]] = {}
        self._event_added = asyncio.Event()
        self._next = 0
        self.closed = asyncio.Event()
        self.reader = asyncio.get_running_loop().create_task(self._read())

    async def _read(self) -> None:
        try:
            async for raw in self.ws:
                try:
                    message = m.parse_server_message(raw)
                except m.MessageError as exc:
                    self.bad.append(str(exc))
                    continue
                if isinstance(message, m.Ack):
                    self.replies[message.id] = message
                    waiter = self._waiters.pop(message.id, None)
                    if waiter is not None and not waiter.done():
                        waiter.set_result(message)
                else:
                    self.events.append(
                        _Received(time.monotonic(), message.kind, message.seq, message.payload)
                    )
                    self._event_added.set()
        except Exception:  # closed: the checks see it as missing replies
            pass
        finally:
            self.closed.set()

    async def send_raw(self, text: str | bytes) -> None:
        await self.ws.send(text)

    async def request(self, message_type: str, message_id: Any = None, **fields: Any) -> m.Ack:
        if message_id is None:
            self._next += 1
            message_id = self._next
        future: asyncio.Future[m.Ack] = asyncio.get_running_loop().create_future()
        self._waiters[message_id] = future
        await self.ws.send(m.encode({"type": message_type, "id": message_id, **fields}))
        try:
            return await asyncio.wait_for(future, self.ack_timeout_s)
        except TimeoutError:
            raise CheckFailedError(
                f"no reply to {message_type} within {self.ack_timeout_s:g} s",
                f"answer every command with one ack carrying its id ({DOC}, Timing rule 3)",
            ) from None
        finally:
            self._waiters.pop(message_id, None)

    async def reply_to_raw(self, text: str | bytes, *message_ids: Any) -> m.Ack:
        """Send a deliberately bad message; the reply carrying one of ``message_ids`` (None
        for a message whose id cannot be read)."""
        loop = asyncio.get_running_loop()
        future: asyncio.Future[m.Ack] = loop.create_future()
        for message_id in message_ids:
            self.replies.pop(message_id, None)
            self._waiters[message_id] = future
        await self.ws.send(text)
        try:
            return await asyncio.wait_for(future, self.ack_timeout_s)
        finally:
            for message_id in message_ids:
                self._waiters.pop(message_id, None)

    async def wait_event(
        self, match: Callable[[_Received], bool], *, timeout_s: float, start: int = 0
    ) -> _Received:
        deadline = time.monotonic() + timeout_s
        index = start
        while True:
            while index < len(self.events):
                event = self.events[index]
                index += 1
                if match(event):
                    return event
            remaining = deadline - time.monotonic()
            if remaining <= 0 or self.closed.is_set():
                raise TimeoutError
            self._event_added.clear()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._event_added.wait(), min(remaining, 0.5))

    def abort(self) -> None:
        with contextlib.suppress(Exception):
            self.ws.transport.abort()

    async def close(self) -> None:
        with contextlib.suppress(Exception):
            await asyncio.wait_for(self.ws.close(), 2.0)
        self.reader.cancel()
        with contextlib.suppress(asyncio.CancelledError, Exception):
            await self.reader


async def _open(url: str, ack_timeout_s: float) -> _Wire:
    from websockets.asyncio.client import connect

    ws = await asyncio.wait_for(
        connect(
            url, open_timeout=5.0, ping_interval=None, max_size=m.MAX_MESSAGE_BYTES, proxy=None
        ),
        6.0,
    )
    return _Wire(ws, ack_timeout_s=ack_timeout_s)


class _Session:
    """The app's side of one check run (state shared by the checks)."""

    def __init__(self, options: CheckOptions) -> None:
        self.options = options
        self.client_id = f"robot-check-{uuid.uuid4().hex[:12]}"
        self.wire: _Wire | None = None
        self.hello: m.HelloAck | None = None
        self.instance_id: str | None = None
        self.seen: list[_Received] = []  # every event delivered, across connections
        self.heartbeat_latencies_s: list[float] = []
        self.heartbeat_failures: list[str] = []
        self._beats: asyncio.Task[None] | None = None
        self.task_ref = f"robot-check-{uuid.uuid4().hex[:6]}"
        self.condition_wire: dict[str, Any] | None = None  # the condition as configured

    @property
    def revision(self) -> int:
        """The robot's protocol revision (its hello reply; 1 when it does not say)."""
        return (self.hello.protocol_revision if self.hello else None) or 1

    def hello_fields(self, **overrides: Any) -> dict[str, Any]:
        fields: dict[str, Any] = {
            "protocol_version": m.PROTOCOL_VERSION,
            "client_id": self.client_id,
            "client": "study-app robot-check",
        }
        if self.options.token:
            fields["token"] = self.options.token
        fields.update(overrides)
        return {k: v for k, v in fields.items() if v is not None}

    def collect(self) -> None:
        """Take the new events of the current connection into ``seen`` (each seq once)."""
        wire = self.wire
        if wire is None:
            return
        last = self.seen[-1].seq if self.seen else 0
        for event in wire.events:
            if event.seq > last:
                self.seen.append(event)
                last = event.seq

    def seen_last_seq(self) -> int:
        self.collect()
        if self.seen:
            return self.seen[-1].seq
        return self.hello.state.last_seq if self.hello else 0

    def start_heartbeats(self) -> None:
        self.stop_heartbeats()
        self._beats = asyncio.get_running_loop().create_task(self._heartbeats())

    def stop_heartbeats(self) -> None:
        if self._beats is not None:
            self._beats.cancel()
            self._beats = None

    async def _heartbeats(self) -> None:
        while True:
            await asyncio.sleep(1.0)
            wire = self.wire
            if wire is None:
                continue
            sent = time.monotonic()
            try:
                reply = await wire.request("heartbeat")
            except CheckFailedError as exc:
                self.heartbeat_failures.append(str(exc))
                continue
            except Exception:
                return
            self.heartbeat_latencies_s.append(time.monotonic() - sent)
            if not reply.ok:
                self.heartbeat_failures.append(f"heartbeat refused: {reply.error}")
                continue
            try:
                m.check_ack("heartbeat", reply)
            except m.MessageError as exc:
                self.heartbeat_failures.append(str(exc))


def _ok_or_fail(reply: m.Ack, command: str, fix: str) -> m.Ack:
    if not reply.ok:
        raise CheckFailedError(f"{command} refused: {reply.error}", fix)
    return reply


def _checked(command: str, reply: m.Ack) -> Any:
    try:
        return m.check_ack(command, reply)
    except m.MessageError as exc:
        raise CheckFailedError(
            str(exc), f"the {command} reply must carry the fields of ack.{command}.schema.json"
        ) from None


# ------------------------------------------------------------------------------------ checks
async def _check_connect(s: _Session) -> str:
    try:
        s.wire = await _open(s.options.url, s.options.ack_timeout_s)
    except Exception as exc:
        raise CheckFailedError(
            f"cannot open a WebSocket to {s.options.url}: {exc}",
            "start the robot's server and check the address, port and firewall (a robot "
            "without a token only serves its own machine: give it --token for others)",
        ) from None
    return f"WebSocket open to {s.options.url}"


async def _check_hello(s: _Session) -> str:
    assert s.wire is not None
    reply = await s.wire.request("hello", **s.hello_fields())
    _ok_or_fail(reply, "hello", f"accept hello with protocol_version 1 ({DOC}, hello)")
    hello = _checked("hello", reply)
    s.hello = hello
    s.instance_id = hello.instance_id
    missing = [p for p in (s.options.task_place, s.options.other_place) if p not in hello.places]
    if missing or s.options.task_aisle not in hello.aisles:
        raise CheckFailedError(
            f"hello lists places {hello.places} and aisles {hello.aisles}; the study needs "
            f"{s.options.task_place}, {s.options.other_place} and aisle {s.options.task_aisle}",
            "name the map's places as the study protocol does (the map's place names)",
        )
    return f"protocol 1, instance {hello.instance_id}, {len(hello.places)} places"


async def _check_resume(s: _Session) -> str:
    assert s.wire is not None and s.hello is not None
    after = s.hello.state.last_seq
    reply = _ok_or_fail(
        await s.wire.request("resume", after_seq=after), "resume", f"implement resume ({DOC})"
    )
    ack = _checked("resume", reply)
    return f"resume after #{after}: replayed {ack.replayed}, missed {ack.missed}"


async def _check_configure(s: _Session) -> str:
    assert s.wire is not None
    try:
        condition = m.condition_wire(
            s.options.condition, revision=min(s.revision, m.PROTOCOL_REVISION)
        )
    except ValueError as exc:
        raise CheckFailedError(
            str(exc),
            f"implement revision {m.OVERRIDES_REVISION} of configure (label and overrides; "
            f"{DOC}, configure) or check a condition that only sets rotation and slide",
        ) from None
    s.condition_wire = condition
    start = len(s.wire.events)
    reply = _ok_or_fail(
        await s.wire.request("configure", condition=condition),
        "configure",
        "accept configure while idle",
    )
    ack = _checked("configure", reply)
    if ack.condition.wire() != condition:
        raise CheckFailedError(
            f"the ack says {ack.condition.wire()} for {condition}",
            "echo in the configure ack the condition you applied; the app refuses a mismatch",
        )
    try:
        event = await s.wire.wait_event(
            lambda e: e.kind == "condition_set", timeout_s=5.0, start=start
        )
    except TimeoutError:
        raise CheckFailedError(
            "no condition_set event within 5 s", "send condition_set after each configure"
        ) from None
    if event.payload.get("condition") != condition:
        raise CheckFailedError(
            f"condition_set says {event.payload.get('condition')}",
            "condition_set must carry the condition applied",
        )
    return (
        f"condition {s.options.condition.label} acknowledged and reported "
        f"(revision {s.revision} form)"
    )


async def _check_overrides(s: _Session) -> str:
    """Revision 3: a configure whose overrides the robot cannot take is refused, naming the
    parameter, and the condition set before stays."""
    assert s.wire is not None
    if s.revision < m.OVERRIDES_REVISION:
        return (
            f"the robot speaks revision {s.revision}: it takes the rotation and slide switches "
            "only (the app refuses other conditions for it)"
        )
    bad = [
        ("planner.no_such_parameter_mps", 0.5, "an unknown parameter"),
        ("planner.cruise_speed_mps", -0.5, "a negative speed"),
        ("planner.rotation_enabled", "yes", "a string for a switch"),
    ]
    for key, value, what in bad:
        condition = {"label": "robot-check: bad override", "overrides": {key: value}}
        reply = await s.wire.request("configure", condition=condition)
        if reply.ok:
            raise CheckFailedError(
                f"configure with {what} ({key} = {value!r}) was accepted",
                "validate every override against your parameters and refuse a bad one "
                f"({DOC}, configure: overrides)",
            )
        if key not in (reply.error or ""):
            raise CheckFailedError(
                f"configure with {what} was refused without naming {key}: {reply.error}",
                "name the parameter in the error (the experimenter sees it)",
            )
    state = _checked("heartbeat", await s.wire.request("heartbeat")).state
    if state.condition is None or state.condition.wire() != s.condition_wire:
        raise CheckFailedError(
            f"after the refused configures the state says condition {state.condition}",
            "a refused configure must leave the condition set before unchanged",
        )
    return f"{len(bad)} bad overrides refused, naming the parameter; condition kept"


async def _go_to(s: _Session, place: str) -> float:
    assert s.wire is not None
    start = len(s.wire.events)
    began = time.monotonic()
    reply = _ok_or_fail(
        await s.wire.request("go_to", place=place),
        "go_to",
        "accept go_to a named place while idle",
    )
    ack = _checked("go_to", reply)
    if ack.place != place:
        raise CheckFailedError(
            f"the go_to ack names {ack.place!r}", "echo the place in the go_to ack"
        )
    try:
        await s.wire.wait_event(
            lambda e: e.kind in ("arrived", "fault"),
            timeout_s=s.options.go_to_timeout_s,
            start=start,
        )
    except TimeoutError:
        raise CheckFailedError(
            f"no arrived event for {place} within {s.options.go_to_timeout_s:.0f} s",
            "send arrived (place, pose) when a go_to is done",
        ) from None
    last = s.wire.events[-1] if s.wire.events else None
    arrived = next((e for e in s.wire.events[start:] if e.kind in ("arrived", "fault")), last)
    if arrived is None or arrived.kind != "arrived" or arrived.payload.get("place") != place:
        raise CheckFailedError(
            f"instead of arrived at {place}: {arrived.kind if arrived else 'nothing'} "
            f"{arrived.payload if arrived else ''}",
            "drive to the place and send arrived with its name",
        )
    return time.monotonic() - began


async def _check_go_to(s: _Session) -> str:
    seconds = await _go_to(s, s.options.task_place)
    return f"arrived at {s.options.task_place} after {seconds:.1f} s"


@dataclass
class _TaskRecord:
    done: _Received | None = None
    samples: list[dict[str, Any]] = field(default_factory=list)
    refused: list[str] = field(default_factory=list)
    wall_s: float = 0.0


async def _check_task(s: _Session, record: _TaskRecord) -> str:
    assert s.wire is not None
    start = len(s.wire.events)
    began = time.monotonic()
    reply = _ok_or_fail(
        await s.wire.request(
            "start_task",
            task_ref=s.task_ref,
            aisle=s.options.task_aisle,
            robot_waits_at=s.options.task_place,
        ),
        "start_task",
        "accept start_task at the place the task waits at, once a condition is set",
    )
    ack = _checked("start_task", reply)
    if ack.task_ref != s.task_ref:
        raise CheckFailedError(
            f"the ack names task_ref {ack.task_ref!r}", "echo the task_ref exactly as sent"
        )
    try:
        done = await s.wire.wait_event(
            lambda e: (
                e.kind in ("task_done", "fault") and e.payload.get("task_ref") in (s.task_ref, None)
            ),
            timeout_s=s.options.task_timeout_s,
            start=start,
        )
    except TimeoutError:
        raise CheckFailedError(
            f"no task_done within {s.options.task_timeout_s:.0f} s",
            "send task_done (task_ref, samples, duration_s, metrics or null) when the task ends",
        ) from None
    record.wall_s = time.monotonic() - began
    events = s.wire.events[start:]
    if not any(
        e.kind == "task_started" and e.payload.get("task_ref") == s.task_ref for e in events
    ):
        raise CheckFailedError(
            "no task_started event", "send task_started after the start_task ack"
        )
    started = next(e for e in events if e.kind == "task_started")
    if started.payload.get("condition") != s.condition_wire:
        raise CheckFailedError(
            f"task_started says condition {started.payload.get('condition')}",
            "run the task with the condition set by configure and report it in task_started",
        )
    if done.kind == "fault":
        raise CheckFailedError(
            f"the robot reported a fault: {done.payload.get('message')}",
            "the task must run to its end",
        )
    record.done = done
    edge = EventEdge()
    for event in events:
        if event.kind != "telemetry" or event.payload.get("task_ref") != s.task_ref:
            continue
        typed = edge.admit("telemetry", event.payload, event.seq)
        if isinstance(typed, MessageRefused):
            record.refused.append(typed.reason)
        elif isinstance(typed, Telemetry):
            record.samples.append(typed.sample)
    count = done.payload.get("samples")
    if count != len(record.samples) + len(record.refused):
        raise CheckFailedError(
            f"task_done says {count} samples; {len(record.samples) + len(record.refused)} "
            "telemetry events of the task arrived",
            "count in task_done.samples the telemetry events you sent with this task_ref",
        )
    return (
        f"task {s.task_ref}: {len(record.samples)} samples in {record.wall_s:.1f} s, "
        f"task_done #{done.seq}"
    )


def _check_telemetry(s: _Session, record: _TaskRecord) -> str:
    if record.done is None:
        raise CheckFailedError("no task ran", "make the task check pass first")
    if record.refused:
        raise CheckFailedError(
            f"{len(record.refused)} telemetry samples would be refused by the app; the first: "
            f"{record.refused[0]}",
            "send samples as in event.telemetry.schema.json: finite numbers in range, known "
            "phases, t_s increasing",
        )
    times = [float(sample["t_s"]) for sample in record.samples]
    if len(times) < 10:
        raise CheckFailedError(
            f"only {len(times)} telemetry samples in the task",
            "send telemetry at 10 Hz for the whole task",
        )
    median_dt = statistics.median(b - a for a, b in zip(times, times[1:], strict=False))
    if not 0.05 <= median_dt <= 0.2:
        raise CheckFailedError(
            f"samples are {median_dt:.3f} s apart in t_s (median)",
            "send one sample every 0.1 s of robot time (10 Hz)",
        )
    rate_wall = len(times) / record.wall_s if record.wall_s > 0 else float("inf")
    return f"{len(times)} valid samples, {1 / median_dt:.1f} Hz in t_s ({rate_wall:.0f} per wall s)"


def _check_metrics(s: _Session, record: _TaskRecord) -> str:
    from study_app.robot.condition_check import check_condition
    from study_app.robot.metrics import crossing_metrics
    from study_app.robot.types import TelemetrySample

    if record.done is None:
        raise CheckFailedError("no task ran", "make the task check pass first")
    edge = EventEdge()
    done = edge.admit("task_done", record.done.payload, record.done.seq)
    if isinstance(done, MessageRefused):
        raise CheckFailedError(done.reason, "send task_done as in event.task_done.schema.json")
    assert isinstance(done, TaskDone)
    sent = "no metrics (the app computes them)"
    if done.metrics is not None:
        missing = [k for k in m.METRIC_NAMES if k not in done.metrics]
        sent = f"{len(m.METRIC_NAMES) - len(missing)} of {len(m.METRIC_NAMES)} metrics"
    if s.options.world is None or len(record.samples) < 2:
        return sent + "; crossing not measured (no map given)"
    samples = [TelemetrySample.from_dict(x) for x in record.samples]
    params = s.options.robot_params()
    metrics = crossing_metrics(
        samples,
        world=s.options.world,
        aisle=s.options.task_aisle,
        condition=s.options.condition,
        robot_radius_m=s.options.robot_radius_m,
        rotation_angle_deg=params.planner.rotation_angle_deg,
        rotation_enabled=params.planner.rotation_enabled,
    )
    if not (metrics.person_got_past or metrics.reached_goal):
        raise CheckFailedError(
            f"{sent}; the telemetry shows no crossing: the app would refuse this task_done",
            "send the tracked person in people[] of every sample and end the task with "
            "the robot at its goal (phase idle) after the person got past",
        )
    check = check_condition(
        condition=s.options.condition, metrics=metrics, samples=samples, params=s.options.params
    )
    if not check.shown:
        raise CheckFailedError(
            f"{sent}; the app's check says: {'; '.join(check.reasons)}",
            "show the condition's behaviour (docs: What the app checks) and report it in "
            "phase, rotation_state, robot_pose and people[]",
        )
    return f"{sent}; the app's check: condition {s.options.condition.label} shown"


async def _check_drop_and_resume(s: _Session) -> str:
    assert s.wire is not None
    s.collect()
    mark = len(s.seen)
    _ok_or_fail(
        await s.wire.request("go_to", place=s.options.other_place),
        "go_to",
        "accept go_to while idle",
    )
    # Dropped at once, while the robot drives: it must keep going and buffer the events.
    s.collect()
    last_seq = s.seen_last_seq()
    s.stop_heartbeats()
    s.wire.abort()
    await s.wire.close()
    s.wire = None
    await asyncio.sleep(1.0)  # the robot keeps going while nobody listens
    wire = await _open(s.options.url, s.options.ack_timeout_s)
    s.wire = wire
    hello = _checked("hello", await wire.request("hello", **s.hello_fields()))
    if hello.instance_id != s.instance_id:
        raise CheckFailedError(
            f"the instance_id changed from {s.instance_id} to {hello.instance_id}",
            "keep instance_id for the life of the controller process",
        )
    s.start_heartbeats()
    ack = _checked(
        "resume",
        _ok_or_fail(await wire.request("resume", after_seq=last_seq), "resume", "implement resume"),
    )
    deadline = time.monotonic() + s.options.go_to_timeout_s
    while not any(e.kind in ("arrived", "fault") for e in s.seen[mark:]):
        if time.monotonic() > deadline or wire.closed.is_set():
            raise CheckFailedError(
                f"no arrived at {s.options.other_place} after the reconnection",
                "keep driving when the client drops; buffer the events and replay them on resume",
            )
        await asyncio.sleep(0.1)
        s.collect()
    seqs = [e.seq for e in wire.events]
    if seqs and seqs[0] != last_seq + 1:
        raise CheckFailedError(
            f"after resume {last_seq} the first event was #{seqs[0] if seqs else None}",
            "on resume send every buffered event with seq > after_seq, in order",
        )
    return f"dropped after #{last_seq}; replayed {ack.replayed}, missed {ack.missed}, arrived"


async def _check_stop(s: _Session) -> str:
    assert s.wire is not None
    start = len(s.wire.events)
    _ok_or_fail(await s.wire.request("go_to", place=s.options.task_place), "go_to", "accept go_to")
    ack = _checked("stop", _ok_or_fail(await s.wire.request("stop"), "stop", "always accept stop"))
    try:
        await s.wire.wait_event(lambda e: e.kind == "stopped", timeout_s=5.0, start=start)
    except TimeoutError:
        raise CheckFailedError("no stopped event after stop", "send stopped after a stop") from None
    state = _checked("heartbeat", await s.wire.request("heartbeat")).state
    if state.activity != "idle" or state.busy:
        raise CheckFailedError(
            f"after stop the state is {state.activity} (busy {state.busy})",
            "stop the robot where it is and be idle",
        )
    return f"stopped while {ack.was}; idle"


async def _check_bad_messages(s: _Session) -> str:
    assert s.wire is not None
    wire = s.wire
    # (what, text, the ids its refusal may carry: null when the id cannot be read)
    cases: list[tuple[str, str | bytes, tuple[Any, ...]]] = [
        ("not JSON", "not json", (None,)),
        ("NaN", '{"type": "go_to", "id": "c1", "place": NaN}', (None, "c1")),
        ("unknown type", m.encode({"type": "fly", "id": "c2"}), ("c2",)),
        ("missing field", m.encode({"type": "go_to", "id": "c3"}), ("c3",)),
        ("unknown field", m.encode({"type": "heartbeat", "id": "c4", "bogus": 1}), ("c4",)),
        ("unknown place", m.encode({"type": "go_to", "id": "c5", "place": "kitchen-xyz"}), ("c5",)),
    ]
    for name, text, message_ids in cases:
        try:
            reply = await wire.reply_to_raw(text, *message_ids)
        except TimeoutError:
            raise CheckFailedError(
                f"{name}: no reply with id {' or '.join(repr(i) for i in message_ids)}",
                "answer a bad message with ok false and an error (id null if unreadable)",
            ) from None
        if reply.ok or not reply.error:
            raise CheckFailedError(
                f"{name}: answered ok", "refuse it with ok false and an error naming the problem"
            )
    alive = await wire.request("heartbeat")
    if not alive.ok:
        raise CheckFailedError("the connection did not survive", "keep the connection open")
    return f"{len(cases)} bad messages refused with a reason; connection still open"


async def _expect_refused_hello(s: _Session, first: dict[str, Any], what: str) -> None:
    wire = await _open(s.options.url, s.options.ack_timeout_s)
    try:
        reply = await wire.reply_to_raw(m.encode(first), first.get("id"), None)
        if reply.ok:
            raise CheckFailedError(f"{what}: accepted", f"refuse {what} with ok false ({DOC})")
        try:
            await asyncio.wait_for(wire.closed.wait(), 3.0)
        except TimeoutError:
            raise CheckFailedError(
                f"{what}: refused but the connection stayed open",
                "close the connection after refusing the hello",
            ) from None
    finally:
        await wire.close()


async def _check_refused_hellos(s: _Session) -> str:
    checked = []
    await _expect_refused_hello(
        s, {"type": "heartbeat", "id": 1}, "a first message other than hello"
    )
    checked.append("not hello first")
    await _expect_refused_hello(
        s, {"type": "hello", "id": 1, **s.hello_fields(protocol_version=99)}, "protocol_version 99"
    )
    checked.append("version 99")
    other = {**s.hello_fields(), "client_id": "robot-check-intruder"}
    await _expect_refused_hello(s, {"type": "hello", "id": 1, **other}, "a second client")
    checked.append("second client")
    if s.options.token:
        await _expect_refused_hello(
            s,
            {"type": "hello", "id": 1, **s.hello_fields(token="wrong-" + uuid.uuid4().hex)},
            "a wrong token",
        )
        no_token = s.hello_fields()
        no_token.pop("token", None)
        no_token["client_id"] = s.client_id
        await _expect_refused_hello(s, {"type": "hello", "id": 1, **no_token}, "a missing token")
        checked.append("wrong and missing token")
    return "refused: " + ", ".join(checked)


async def _check_heartbeats(s: _Session) -> str:
    assert s.wire is not None
    for _ in range(5):  # besides the ones sent every second throughout
        sent = time.monotonic()
        _checked("heartbeat", _ok_or_fail(await s.wire.request("heartbeat"), "heartbeat", "answer"))
        s.heartbeat_latencies_s.append(time.monotonic() - sent)
        await asyncio.sleep(0.1)
    if s.heartbeat_failures:
        raise CheckFailedError(
            f"{len(s.heartbeat_failures)} heartbeats failed; the first: {s.heartbeat_failures[0]}",
            "answer heartbeat at once with the state (replies ahead of queued telemetry)",
        )
    if not s.heartbeat_latencies_s:
        raise CheckFailedError("no heartbeat was answered", "answer heartbeat")
    worst = max(s.heartbeat_latencies_s)
    if worst > 0.5:
        raise CheckFailedError(
            f"the slowest heartbeat reply took {worst:.2f} s",
            "send replies ahead of queued events; the app declares a link dead after 1.5 s",
        )
    return (
        f"{len(s.heartbeat_latencies_s)} answered, median "
        f"{statistics.median(s.heartbeat_latencies_s) * 1000:.0f} ms, max {worst * 1000:.0f} ms"
    )


def _check_seq(s: _Session) -> str:
    s.collect()
    seqs = [e.seq for e in s.seen]
    if not seqs:
        raise CheckFailedError("no events", "number events with seq")
    problems = [(a, b) for a, b in zip(seqs, seqs[1:], strict=False) if b != a + 1]
    if problems:
        a, b = problems[0]
        raise CheckFailedError(
            f"seq went from {a} to {b} ({len(problems)} breaks)",
            "count seq up by one per event over the controller's life",
        )
    return f"events #{seqs[0]}..#{seqs[-1]} without a gap or a repeat"


# ------------------------------------------------------------------------------------ runner
async def run_checks(
    options: CheckOptions, *, progress: Callable[[CheckResult], None] | None = None
) -> list[CheckResult]:
    """Run every check in order; a check whose prerequisite failed is reported as skipped."""
    s = _Session(options)
    record = _TaskRecord()
    results: list[CheckResult] = []
    steps: list[tuple[str, Any, tuple[str, ...]]] = [
        ("connect", lambda: _check_connect(s), ()),
        ("hello", lambda: _check_hello(s), ("connect",)),
        ("resume", lambda: _check_resume(s), ("hello",)),
        ("configure", lambda: _check_configure(s), ("resume",)),
        ("overrides", lambda: _check_overrides(s), ("configure",)),
        ("go_to", lambda: _check_go_to(s), ("configure",)),
        ("task", lambda: _check_task(s, record), ("go_to",)),
        ("telemetry", lambda: _check_telemetry(s, record), ("task",)),
        ("crossing checked", lambda: _check_metrics(s, record), ("task",)),
        ("drop and resume", lambda: _check_drop_and_resume(s), ("task",)),
        ("stop", lambda: _check_stop(s), ("drop and resume",)),
        ("bad messages", lambda: _check_bad_messages(s), ("hello",)),
        ("refused hellos", lambda: _check_refused_hellos(s), ("hello",)),
        ("heartbeats", lambda: _check_heartbeats(s), ("hello",)),
        ("seq", lambda: _check_seq(s), ("hello",)),
    ]
    passed: set[str] = set()
    try:
        for name, step, needs in steps:
            began = time.monotonic()
            blocked = [n for n in needs if n not in passed]
            if blocked:
                result = CheckResult(
                    name, False, f"not run: {', '.join(blocked)} failed", skipped=True
                )
            else:
                try:
                    outcome = step()
                    if asyncio.iscoroutine(outcome):
                        outcome = await outcome
                    result = CheckResult(name, True, str(outcome))
                    passed.add(name)
                except CheckFailedError as exc:
                    result = CheckResult(name, False, str(exc), fix=exc.fix)
                except Exception as exc:  # the robot broke the link: a failure, not a crash
                    result = CheckResult(
                        name,
                        False,
                        f"{type(exc).__name__}: {exc}",
                        fix="keep the connection open and answer as the document says",
                    )
                if name == "hello" and result.passed:
                    s.start_heartbeats()
            result.seconds = round(time.monotonic() - began, 2)
            results.append(result)
            if progress is not None:
                progress(result)
    finally:
        s.stop_heartbeats()
        if s.wire is not None:
            await s.wire.close()
    return results

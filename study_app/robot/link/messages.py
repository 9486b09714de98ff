"""The JSON messages of the robot protocol, validated at the edge (``docs/robot-protocol.md``).

Three kinds of message travel over the WebSocket, each one JSON object per text frame:

- **commands**, client -> controller: ``{"type": "configure" | "go_to" | "start_task" | "stop" |
  "heartbeat" | "hello" | "resume", "id": <client message id>, ...}``;
- **replies**, controller -> client, one per command: ``{"type": "ack", "id": <same id>,
  "ok": true | false, "error": null | "what was wrong", ...}``;
- **events**, controller -> client: ``{"type": "event", "kind": ..., "payload": {...},
  "seq": n}`` with ``seq`` counting up from 1 over the controller's lifetime, so a client that
  reconnects can ask for what it missed (``resume``).

Both sides parse what they receive with the functions here; whatever fails comes back as a
`MessageError` whose text names the field and the problem in plain words.
"""

from __future__ import annotations

import json
from typing import Annotated, Any, Literal, get_args

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PlainValidator,
    StrictBool,
    StrictInt,
    StrictStr,
    TypeAdapter,
    ValidationError,
)

from study_app.robot.link.interface import EventKind, TaskSpec
from study_app.robot.types import Condition

PROTOCOL_NAME = "study-app-robot"
PROTOCOL_VERSION = 1

MAX_MESSAGE_BYTES = 1_048_576
EVENT_KINDS: tuple[str, ...] = get_args(EventKind)
# Kinds the controller emits; the two connection kinds are made by the client itself.
CONTROLLER_EVENT_KINDS: tuple[str, ...] = tuple(
    k for k in EVENT_KINDS if k not in ("connection_lost", "connection_restored")
)


def _check_message_id(value: Any) -> int | str:
    if isinstance(value, bool) or not isinstance(value, int | str):
        raise ValueError("must be a non-negative integer or a string")
    if isinstance(value, int) and value < 0:
        raise ValueError("must be a non-negative integer or a string")
    if isinstance(value, str) and len(value) > 100:
        raise ValueError("must be at most 100 characters")
    return value


MessageId = Annotated[int | str, PlainValidator(_check_message_id)]
PlaceName = Annotated[StrictStr, Field(min_length=1, max_length=200)]


class MessageError(ValueError):
    """A message that is not valid JSON or does not follow the protocol.

    ``message_id`` is the sender's ``id`` when it could be read (so the error reply can carry it).
    """

    def __init__(self, problem: str, *, message_id: int | str | None = None) -> None:
        super().__init__(problem)
        self.message_id = message_id


class _Message(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class ConditionBody(_Message):
    """The two switches of the 2 x 2 design (paper Sec. 5.2.3)."""

    rotation: StrictBool
    slide: StrictBool

    def to_condition(self) -> Condition:
        return Condition(rotation=self.rotation, slide=self.slide)


# ----------------------------------------------------------------------------------- commands
class Hello(_Message):
    """First message on every connection: who is speaking, which protocol version."""

    type: Literal["hello"]
    id: MessageId
    protocol_version: StrictInt
    client_id: Annotated[StrictStr, Field(min_length=1, max_length=100)]
    client: Annotated[StrictStr, Field(max_length=200)] = ""


class Configure(_Message):
    """Set the condition for the tasks that follow."""

    type: Literal["configure"]
    id: MessageId
    condition: ConditionBody


class GoTo(_Message):
    """Drive to a named place of the map; an ``arrived`` event follows."""

    type: Literal["go_to"]
    id: MessageId
    place: PlaceName


class StartTask(_Message):
    """Start one task's crossing; ``telemetry`` events and one ``task_done`` follow."""

    type: Literal["start_task"]
    id: MessageId
    task_ref: Annotated[StrictStr, Field(min_length=1, max_length=200)]
    aisle: PlaceName
    robot_waits_at: PlaceName
    pedestrian: dict[str, Any] | None = None
    faults: dict[str, Any] | None = None
    seed: Annotated[StrictInt, Field(ge=0)] | None = None

    def to_task_spec(self) -> TaskSpec:
        return TaskSpec(
            task_ref=self.task_ref,
            aisle=self.aisle,
            robot_waits_at=self.robot_waits_at,
            pedestrian=self.pedestrian,
            faults=self.faults,
            seed=self.seed,
        )


class Stop(_Message):
    """Stop where the robot is and abandon the task in progress."""

    type: Literal["stop"]
    id: MessageId


class Heartbeat(_Message):
    """Once a second from the client; the reply carries the controller's state."""

    type: Literal["heartbeat"]
    id: MessageId


class Resume(_Message):
    """Start (or restart) event delivery with the events after ``after_seq``."""

    type: Literal["resume"]
    id: MessageId
    after_seq: Annotated[StrictInt, Field(ge=0)] = 0


Command = Annotated[
    Hello | Configure | GoTo | StartTask | Stop | Heartbeat | Resume,
    Field(discriminator="type"),
]
COMMAND_TYPES: tuple[str, ...] = (
    "hello",
    "configure",
    "go_to",
    "start_task",
    "stop",
    "heartbeat",
    "resume",
)
_COMMAND_ADAPTER: TypeAdapter[Any] = TypeAdapter(Command)


# ------------------------------------------------------------------------- replies and events
class Ack(BaseModel):
    """The controller's reply to one command; extra fields carry what the command returns."""

    model_config = ConfigDict(extra="allow", frozen=True)

    type: Literal["ack"]
    id: MessageId | None
    ok: StrictBool
    error: StrictStr | None = None

    def body(self) -> dict[str, Any]:
        """The reply as a plain dict (what the client's command coroutines return)."""
        return self.model_dump()


class Event(_Message):
    """Something the controller reports, numbered by ``seq``."""

    type: Literal["event"]
    kind: Literal[CONTROLLER_EVENT_KINDS]  # type: ignore[valid-type]
    payload: dict[str, Any] = Field(default_factory=dict)
    seq: Annotated[StrictInt, Field(ge=1)]


ServerMessage = Annotated[Ack | Event, Field(discriminator="type")]
_SERVER_ADAPTER: TypeAdapter[Any] = TypeAdapter(ServerMessage)


# ------------------------------------------------------------------------------------ parsing
def _describe(exc: ValidationError, *, what: str) -> str:
    problems = []
    for error in exc.errors(include_url=False):
        kind = error["type"]
        loc = [str(part) for part in error["loc"]]
        if kind == "union_tag_not_found":
            problems.append(f"{what} has no 'type'")
            continue
        if kind == "union_tag_invalid":
            expected = error.get("ctx", {}).get("expected_tags", "")
            tag = error.get("ctx", {}).get("tag", "?")
            problems.append(f"unknown {what} type {tag!r} (expected one of {expected})")
            continue
        # The first element of the location is the union tag (the message type).
        prefix = loc[0] if loc else what
        field = ".".join(loc[1:])
        if kind == "missing":
            problems.append(f"{prefix}: field '{field}' is required")
        elif kind == "extra_forbidden":
            problems.append(f"{prefix}: unknown field '{field}'")
        else:
            where = f"field '{field}'" if field else "message"
            problems.append(f"{prefix}: {where}: {error['msg'].removeprefix('Value error, ')}")
    return "; ".join(problems) or f"invalid {what}"


def _load_object(text: str | bytes) -> dict[str, Any]:
    if isinstance(text, bytes):
        if len(text) > MAX_MESSAGE_BYTES:
            raise MessageError(f"message is larger than {MAX_MESSAGE_BYTES} bytes")
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise MessageError(f"message is not UTF-8 text: {exc}") from exc
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MessageError(f"message is not valid JSON: {exc}") from exc
    if not isinstance(data, dict):
        raise MessageError(f"message must be a JSON object, got {type(data).__name__}")
    return data


def _readable_id(data: dict[str, Any]) -> int | str | None:
    value = data.get("id")
    if isinstance(value, bool):
        return None
    if isinstance(value, int) and value >= 0:
        return value
    if isinstance(value, str) and len(value) <= 100:
        return value
    return None


def parse_command(text: str | bytes) -> Any:
    """Parse one client message into its command model.

    Raises
    ------
    MessageError
        If the text is not a JSON object or not a valid command; the message names the problem
        and ``message_id`` holds the command's ``id`` when it was readable.
    """
    data = _load_object(text)
    try:
        return _COMMAND_ADAPTER.validate_python(data)
    except ValidationError as exc:
        raise MessageError(_describe(exc, what="command"), message_id=_readable_id(data)) from exc


def parse_server_message(text: str | bytes) -> Ack | Event:
    """Parse one controller message (a reply or an event)."""
    data = _load_object(text)
    try:
        return _SERVER_ADAPTER.validate_python(data)  # type: ignore[no-any-return,unused-ignore]
    except ValidationError as exc:
        raise MessageError(_describe(exc, what="controller message")) from exc


# ----------------------------------------------------------------------------------- building
def encode(message: dict[str, Any]) -> str:
    """Serialise one message (no NaN or infinity: they are not JSON)."""
    return json.dumps(message, ensure_ascii=False, allow_nan=False, separators=(",", ":"))


def ack(message_id: int | str | None, **fields: Any) -> dict[str, Any]:
    """A successful reply to command ``message_id`` with extra ``fields``."""
    return {"type": "ack", "id": message_id, "ok": True, "error": None, **fields}


def error_reply(message_id: int | str | None, problem: str, **fields: Any) -> dict[str, Any]:
    """A refusal of command ``message_id``, saying why."""
    return {"type": "ack", "id": message_id, "ok": False, "error": problem, **fields}


def event_message(kind: str, payload: dict[str, Any], seq: int) -> dict[str, Any]:
    """An event as it goes over the wire."""
    if kind not in CONTROLLER_EVENT_KINDS:
        raise ValueError(f"unknown event kind {kind!r}; expected one of {CONTROLLER_EVENT_KINDS}")
    return {"type": "event", "kind": kind, "payload": payload, "seq": seq}


def command_message(message_type: str, message_id: int | str, **fields: Any) -> dict[str, Any]:
    """A command as it goes over the wire (validated, so a client bug fails before sending)."""
    message = {"type": message_type, "id": message_id, **fields}
    try:
        _COMMAND_ADAPTER.validate_python(message)
    except ValidationError as exc:
        raise ValueError(_describe(exc, what="command")) from exc
    return message

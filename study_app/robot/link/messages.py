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
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PlainValidator,
    Strict,
    StrictBool,
    StrictInt,
    StrictStr,
    TypeAdapter,
    ValidationError,
    model_validator,
)

from study_app.robot.link.interface import TaskSpec
from study_app.robot.overrides import OverrideError, validate_overrides
from study_app.robot.types import ROTATION_KEY, SLIDE_KEY, Condition

PROTOCOL_NAME = "study-app-robot"
PROTOCOL_VERSION = 1
# Revisions of version 1 only add optional fields and checks a robot written to an earlier
# revision already satisfies (see "Versions" in docs/robot-protocol.md).
PROTOCOL_REVISION = 3
# The first revision whose configure carries a label and parameter overrides (issue 24); a
# robot that does not say its revision in the hello reply speaks revision 1.
OVERRIDES_REVISION = 3

MAX_MESSAGE_BYTES = 1_048_576
# The event kinds that travel over the wire (the client makes the others itself).
CONTROLLER_EVENT_KINDS: tuple[str, ...] = (
    "condition_set",
    "arrived",
    "task_started",
    "telemetry",
    "task_done",
    "stopped",
    "fault",
)

# Plausible ranges of the numbers a robot reports: anything outside is a bug or a unit error
# (mm for m, deg for rad), refused at the edge rather than stored and analysed.
MAX_COORDINATE_M = 1000.0
MAX_ANGLE_RAD = 100.0  # unwrapped angles are allowed, up to about 16 turns
MAX_SPEED_MPS = 5.0  # per component; an omni base in a shop does well under 2 m/s
MAX_ANGULAR_SPEED_RADPS = 10.0
MAX_TIME_S = 1e7  # about 115 days of controller uptime
MAX_CLEARANCE_M = 1000.0
MIN_CLEARANCE_M = -10.0  # negative = overlap
MAX_BODY_SIZE_M = 3.0
# Planner phases and rotation states (``study_app.robot.planner.Phase``; the values are the
# contract, so they are spelt out here rather than imported).
PHASES: tuple[str, ...] = (
    "idle",
    "free",
    "approach",
    "slow_down",
    "step",
    "slide",
    "wait",
    "yield",
    "pass",
    "return",
    # beyond the scripted crossing (issue 9, study_app.robot.planner.Phase)
    "let_pass",
    "wait_standing",
    "yield_outside",
    "back_out",
    "blocked",
)
ROTATION_STATES: tuple[str, ...] = ("none", "rotating", "rotated", "unwinding")
STEP_SIDES: tuple[str, ...] = ("left", "right")
ACTIVITIES: tuple[str, ...] = ("idle", "going_to", "task")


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
TaskRef = Annotated[StrictStr, Field(min_length=1, max_length=200)]


# Finite JSON numbers in a plausible range (an integer is fine: 0 for 0.0).
_F = {"allow_inf_nan": False}
Coordinate = Annotated[float, Strict(), Field(ge=-MAX_COORDINATE_M, le=MAX_COORDINATE_M, **_F)]
Angle = Annotated[float, Strict(), Field(ge=-MAX_ANGLE_RAD, le=MAX_ANGLE_RAD, **_F)]
Speed = Annotated[float, Strict(), Field(ge=-MAX_SPEED_MPS, le=MAX_SPEED_MPS, **_F)]
AngularSpeed = Annotated[
    float, Strict(), Field(ge=-MAX_ANGULAR_SPEED_RADPS, le=MAX_ANGULAR_SPEED_RADPS, **_F)
]
Time = Annotated[float, Strict(), Field(ge=0.0, le=MAX_TIME_S, **_F)]
SignedTime = Annotated[float, Strict(), Field(ge=-MAX_TIME_S, le=MAX_TIME_S, **_F)]
Clearance = Annotated[float, Strict(), Field(ge=MIN_CLEARANCE_M, le=MAX_CLEARANCE_M, **_F)]
Distance = Annotated[float, Strict(), Field(ge=0.0, le=MAX_COORDINATE_M, **_F)]
SignedDistance = Annotated[float, Strict(), Field(ge=-MAX_COORDINATE_M, le=MAX_COORDINATE_M, **_F)]
BodySize = Annotated[float, Strict(), Field(ge=0.0, le=MAX_BODY_SIZE_M, **_F)]
Degrees = Annotated[float, Strict(), Field(ge=0.0, le=360.0, **_F)]
SignedDegrees = Annotated[float, Strict(), Field(ge=-360.0, le=360.0, **_F)]
GroundSpeed = Annotated[float, Strict(), Field(ge=0.0, le=MAX_SPEED_MPS, **_F)]
ShortText = Annotated[StrictStr, Field(max_length=200)]
# A parameter override's value; its range is the parameter's own (robot/overrides.py)
OverrideValue = StrictBool | StrictInt | Annotated[float, Strict(), Field(**_F)] | ShortText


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
    """The condition of the tasks that follow, in one of two forms.

    - the paper's 2 x 2 cell (every revision): ``{"rotation": bool, "slide": bool}``;
    - revision 3: ``{"label": str, "overrides": {dotted key: value}}``, the parameters of
      ``study_app.robot.params`` the condition sets (``planner.rotation_enabled`` and
      ``planner.slide_enabled`` are the switches), validated by ``robot/overrides.py``.
    """

    rotation: StrictBool | None = None
    slide: StrictBool | None = None
    label: Annotated[StrictStr, Field(min_length=1, max_length=200)] | None = None
    overrides: dict[StrictStr, OverrideValue] | None = None

    @model_validator(mode="after")
    def _one_form(self) -> ConditionBody:
        switches = self.rotation is not None or self.slide is not None
        if self.label is None and self.overrides is None:
            for name in ("rotation", "slide"):
                if getattr(self, name) is None:
                    raise ValueError(f"field '{name}' is required (or give label and overrides)")
            return self
        if switches:
            raise ValueError(
                "give either rotation and slide or (revision 3) label and overrides, not both"
            )
        if self.label is None or self.overrides is None:
            missing = "label" if self.label is None else "overrides"
            raise ValueError(f"field '{missing}' is required with the other")
        try:
            validate_overrides(self.overrides)
        except OverrideError as error:
            raise ValueError(f"overrides: {error}") from None
        return self

    def to_condition(self) -> Condition:
        if self.overrides is None:
            return Condition.from_switches(rotation=bool(self.rotation), slide=bool(self.slide))
        return Condition(label=str(self.label), overrides=tuple(self.overrides.items()))

    @classmethod
    def from_condition(
        cls, condition: Condition, *, revision: int = PROTOCOL_REVISION
    ) -> ConditionBody:
        """``condition`` as a robot of ``revision`` takes it: label and overrides from
        revision 3 on; before, the switches only (a switch the condition leaves alone is on,
        the robot's default), and a condition that changes anything else is refused."""
        if revision >= OVERRIDES_REVISION:
            return cls(label=condition.label, overrides=condition.override_map())
        other = [k for k, _ in condition.overrides if k not in (ROTATION_KEY, SLIDE_KEY)]
        if other:
            raise ValueError(
                f"the robot speaks protocol revision {revision}, which takes only the rotation "
                f"and slide switches; condition {condition.label!r} also sets "
                f"{', '.join(other)} (revision {OVERRIDES_REVISION} carries them)"
            )
        return cls(rotation=condition.rotation, slide=condition.slide)

    def wire(self) -> dict[str, Any]:
        """The JSON object (the form it was given in)."""
        return self.model_dump(exclude_none=True)


def condition_wire(condition: Condition, *, revision: int = PROTOCOL_REVISION) -> dict[str, Any]:
    """``condition`` as the wire carries it to a robot of ``revision`` (``ValueError`` when
    that robot cannot take it)."""
    return ConditionBody.from_condition(condition, revision=revision).wire()


# ----------------------------------------------------------------------------------- commands
class Hello(_Message):
    """First message on every connection: who is speaking, which protocol version."""

    type: Literal["hello"]
    id: MessageId
    protocol_version: StrictInt
    client_id: Annotated[StrictStr, Field(min_length=1, max_length=100)]
    client: Annotated[StrictStr, Field(max_length=200)] = ""
    # The shared secret (``STUDY_APP_ROBOT_TOKEN``); sent only when one is set, so a robot of
    # revision 1 (which refuses unknown fields) keeps working without one.
    token: Annotated[StrictStr, Field(min_length=1, max_length=200)] | None = None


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
    task_ref: TaskRef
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


class WireEvent(BaseModel):
    """The envelope of an event: its payload is checked separately, by kind (`parse_payload`),
    so that an event with a bad payload still counts in the ``seq`` sequence."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    type: Literal["event"]
    kind: Literal[CONTROLLER_EVENT_KINDS]  # type: ignore[valid-type]
    payload: dict[str, Any] = Field(default_factory=dict)
    seq: Annotated[StrictInt, Field(ge=1)]


# The payload models below accept unknown fields and drop them (a robot may send more than the
# app reads); what the app stores is the validated model, never the raw text.
class _Payload(BaseModel):
    model_config = ConfigDict(extra="ignore", frozen=True)


class PoseBody(_Payload):
    """A planar pose in the world frame (metres; radians counter-clockwise from +x)."""

    x_m: Coordinate
    y_m: Coordinate
    theta_rad: Angle


class TwistBody(_Payload):
    """A velocity: world frame in ``robot_velocity``, body frame (x forward, y left) in
    ``command``."""

    vx_mps: Speed
    vy_mps: Speed
    omega_radps: AngularSpeed


class TrackedPersonBody(_Payload):
    """One person as the robot's people tracker sees them (world frame)."""

    track_id: Annotated[StrictInt, Field(ge=0)]
    x_m: Coordinate
    y_m: Coordinate
    vx_mps: Speed
    vy_mps: Speed
    position_std_m: Distance
    time_since_detection_s: Time = 0.0


class PersonTruthBody(_Payload):
    """Where the person really was (simulator, motion capture, or the best estimate): the
    crossing is measured from it. An ellipse of ``breadth_m`` x ``depth_m``."""

    x_m: Coordinate
    y_m: Coordinate
    heading_rad: Angle
    vx_mps: Speed
    vy_mps: Speed
    shoulder_turn_rad: Angle = 0.0
    breadth_m: BodySize = 0.45
    depth_m: BodySize = 0.25
    behaviour: Annotated[StrictStr, Field(max_length=50)] = "walk"


class TelemetrySampleBody(_Payload):
    """One 10 Hz tick of the robot (``study_app.robot.types.TelemetrySample``)."""

    t_s: Time
    robot_pose: PoseBody
    robot_velocity: TwistBody
    command: TwistBody
    phase: Literal[PHASES]  # type: ignore[valid-type]
    rotation_state: Literal[ROTATION_STATES] = "none"  # type: ignore[valid-type]
    goal: PoseBody | None = None
    t_cross_s: SignedTime | None = None
    step_side: Literal[STEP_SIDES] | None = None  # type: ignore[valid-type]
    people: Annotated[list[TrackedPersonBody], Field(max_length=100)] = Field(default_factory=list)
    person_truth: PersonTruthBody | None = None
    localisation: PoseBody | None = None
    clearance_person_m: Clearance | None = None
    clearance_wall_m: Clearance | None = None
    tracking_lost: StrictBool = False
    localisation_jump: StrictBool = False
    safety_stop: StrictBool = False
    safety_reason: ShortText | None = None
    faults_active: Annotated[list[ShortText], Field(max_length=50)] = Field(default_factory=list)


class CrossingMetricsBody(_Payload):
    """The measures of one crossing (``study_app.robot.types.CrossingMetrics``). Every field
    may be left out or null: the app then computes the whole set from the telemetry it stored
    and keeps what the robot sent beside it."""

    condition: ConditionBody | None = None
    collision: StrictBool | None = None
    min_clearance_m: Clearance | None = None
    min_wall_clearance_m: Clearance | None = None
    step_start_s: Time | None = None
    step_start_distance_m: Distance | None = None
    step_side: Literal[STEP_SIDES] | None = None  # type: ignore[valid-type]
    step_end_s: Time | None = None
    rotation_start_s: Time | None = None
    rotation_start_t_cross_s: SignedTime | None = None
    crossing_s: Time | None = None
    heading_at_crossing_deg: SignedDegrees | None = None
    max_heading_deg: Degrees | None = None
    rotation_done_before_crossing_s: SignedTime | None = None
    robot_speed_at_crossing_mps: GroundSpeed | None = None
    slide_distance_m: SignedDistance | None = None
    robot_stopped_s: Time | None = None
    lateral_jitter_m: Distance | None = None
    returned_to_middle: StrictBool | None = None
    reached_goal: StrictBool | None = None
    time_to_goal_s: Time | None = None
    person_min_speed_mps: GroundSpeed | None = None
    person_waited_s: Time | None = None
    person_max_shoulder_turn_deg: Degrees | None = None
    person_got_past: StrictBool | None = None
    tracking_lost_s: Time | None = None
    localisation_jumps: Annotated[StrictInt, Field(ge=0)] | None = None
    safety_stops_s: Time | None = None


METRIC_NAMES: tuple[str, ...] = tuple(CrossingMetricsBody.model_fields)


class ConditionSetPayload(_Payload):
    condition: ConditionBody
    label: ShortText = ""


class ArrivedPayload(_Payload):
    place: PlaceName
    pose: PoseBody | None = None


class TaskStartedPayload(_Payload):
    task_ref: TaskRef
    aisle: PlaceName
    condition: ConditionBody


class TelemetryPayload(_Payload):
    task_ref: TaskRef | None = None
    activity: Literal[ACTIVITIES]  # type: ignore[valid-type]
    sample: TelemetrySampleBody


class TaskDonePayload(_Payload):
    task_ref: TaskRef
    aisle: PlaceName | None = None
    condition: ConditionBody | None = None
    samples: Annotated[StrictInt, Field(ge=0)] | None = None
    duration_s: Time | None = None
    metrics: CrossingMetricsBody | None = None


class StoppedPayload(_Payload):
    task_ref: TaskRef | None = None
    was: Literal[ACTIVITIES]  # type: ignore[valid-type]
    reason: Annotated[StrictStr, Field(max_length=2000)] = ""


class FaultPayload(_Payload):
    message: Annotated[StrictStr, Field(min_length=1, max_length=2000)]
    task_ref: TaskRef | None = None


PAYLOAD_MODELS: dict[str, type[_Payload]] = {
    "condition_set": ConditionSetPayload,
    "arrived": ArrivedPayload,
    "task_started": TaskStartedPayload,
    "telemetry": TelemetryPayload,
    "task_done": TaskDonePayload,
    "stopped": StoppedPayload,
    "fault": FaultPayload,
}


# Reply bodies, for the schemas and for the client's checks of what it relies on.
class RobotStateBody(_Payload):
    """The controller's state (hello and heartbeat replies); other keys are allowed."""

    model_config = ConfigDict(extra="allow", frozen=True)

    activity: Literal[ACTIVITIES]  # type: ignore[valid-type]
    busy: StrictBool
    condition: ConditionBody | None
    last_seq: Annotated[StrictInt, Field(ge=0)]
    instance_id: Annotated[StrictStr, Field(min_length=1, max_length=100)] | None = None
    place: PlaceName | None = None
    goal_place: PlaceName | None = None
    task_ref: TaskRef | None = None
    pose: PoseBody | None = None
    phase: Literal[PHASES] | None = None  # type: ignore[valid-type]
    controller: ShortText | None = None


class _AckBody(BaseModel):
    model_config = ConfigDict(extra="allow", frozen=True)

    type: Literal["ack"]
    id: MessageId
    ok: Literal[True]
    error: None = None


class HelloAck(_AckBody):
    protocol: Literal["study-app-robot"]
    protocol_version: Literal[1]
    # the robot's revision of version 1; a robot that does not say speaks revision 1
    protocol_revision: Annotated[StrictInt, Field(ge=1)] | None = None
    instance_id: Annotated[StrictStr, Field(min_length=1, max_length=100)]
    connection: Annotated[StrictInt, Field(ge=1)] | None = None
    state: RobotStateBody
    places: list[PlaceName]
    aisles: list[PlaceName]


class ConfigureAck(_AckBody):
    condition: ConditionBody
    unchanged: StrictBool | None = None


class GoToAck(_AckBody):
    place: PlaceName


class StartTaskAck(_AckBody):
    task_ref: TaskRef


class StopAck(_AckBody):
    was: Literal[ACTIVITIES]  # type: ignore[valid-type]
    task_ref: TaskRef | None = None


class HeartbeatAck(_AckBody):
    state: RobotStateBody


class ResumeAck(_AckBody):
    replayed: Annotated[StrictInt, Field(ge=0)]
    missed: Annotated[StrictInt, Field(ge=0)] = 0
    last_seq: Annotated[StrictInt, Field(ge=0)]


class ErrorReply(BaseModel):
    """A refusal: ``id`` is null when the command's id could not be read."""

    model_config = ConfigDict(extra="allow", frozen=True)

    type: Literal["ack"]
    id: MessageId | None
    ok: Literal[False]
    error: Annotated[StrictStr, Field(min_length=1)]


ACK_MODELS: dict[str, type[BaseModel]] = {
    "hello": HelloAck,
    "configure": ConfigureAck,
    "go_to": GoToAck,
    "start_task": StartTaskAck,
    "stop": StopAck,
    "heartbeat": HeartbeatAck,
    "resume": ResumeAck,
}
COMMAND_MODELS: dict[str, type[BaseModel]] = {
    "hello": Hello,
    "configure": Configure,
    "go_to": GoTo,
    "start_task": StartTask,
    "stop": Stop,
    "heartbeat": Heartbeat,
    "resume": Resume,
}


# ------------------------------------------------------------------------------------ parsing
def _describe(exc: ValidationError, *, what: str, tagged: bool = True) -> str:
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
        # With a tagged union the first element of the location is the message type.
        prefix = (loc[0] if loc else what) if tagged else what
        field = ".".join(loc[1:] if tagged else loc)
        if kind == "missing":
            problems.append(f"{prefix}: field '{field}' is required")
        elif kind == "extra_forbidden":
            problems.append(f"{prefix}: unknown field '{field}'")
        else:
            where = f"field '{field}'" if field else "message"
            problems.append(f"{prefix}: {where}: {error['msg'].removeprefix('Value error, ')}")
    return "; ".join(problems) or f"invalid {what}"


def _refuse_constant(name: str) -> Any:
    raise ValueError(f"{name} is not JSON; send null for a value that is not known")


def _finite_float(text: str) -> float:
    value = float(text)
    if value != value or value in (float("inf"), float("-inf")):
        raise ValueError(f"the number {text} is out of range (not a finite double)")
    return value


def load_json(text: str | bytes) -> Any:
    """Parse strict JSON: NaN, Infinity and numbers that overflow a double are refused
    (Python's ``json`` would accept them and a database column would then hold invalid JSON).
    """
    if isinstance(text, bytes):
        if len(text) > MAX_MESSAGE_BYTES:
            raise MessageError(f"message is larger than {MAX_MESSAGE_BYTES} bytes")
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise MessageError(f"message is not UTF-8 text: {exc}") from exc
    try:
        return json.loads(text, parse_constant=_refuse_constant, parse_float=_finite_float)
    except json.JSONDecodeError as exc:
        raise MessageError(f"message is not valid JSON: {exc}") from exc
    except ValueError as exc:
        raise MessageError(f"message is not valid JSON: {exc}") from exc


def _load_object(text: str | bytes) -> dict[str, Any]:
    data = load_json(text)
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


def parse_server_message(text: str | bytes) -> Ack | WireEvent:
    """Parse one controller message (a reply, or an event envelope whose payload is checked
    with `parse_payload`)."""
    data = _load_object(text)
    kind = data.get("type")
    model: type[Ack] | type[WireEvent]
    if kind == "ack":
        model = Ack
    elif kind == "event":
        model = WireEvent
        if data.get("kind") not in CONTROLLER_EVENT_KINDS:
            raise MessageError(
                f"unknown event kind {data.get('kind')!r} (expected one of "
                f"{', '.join(CONTROLLER_EVENT_KINDS)})"
            )
    else:
        raise MessageError(f"unknown controller message type {kind!r} (expected 'ack' or 'event')")
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise MessageError(_describe(exc, what=str(kind), tagged=False)) from exc


def event_envelope(text: str | bytes) -> tuple[str, int, str | None] | None:
    """``(kind, seq, task_ref)`` of an event that `parse_server_message` refused (NaN in its
    payload, say), read leniently so the event still counts in the ``seq`` sequence; None
    when even that cannot be read."""
    try:
        data = json.loads(text)
    except (ValueError, TypeError):
        return None
    if not isinstance(data, dict) or data.get("type") != "event":
        return None
    kind, seq, payload = data.get("kind"), data.get("seq"), data.get("payload")
    if not isinstance(kind, str) or isinstance(seq, bool) or not isinstance(seq, int) or seq < 1:
        return None
    ref = payload.get("task_ref") if isinstance(payload, dict) else None
    return kind[:50], seq, ref if isinstance(ref, str) and len(ref) <= 200 else None


def parse_payload(kind: str, payload: dict[str, Any]) -> Any:
    """Validate an event's payload against the model of its kind.

    Raises
    ------
    MessageError
        Naming each bad field (``sample.robot_pose.x_m: ...``).
    """
    model = PAYLOAD_MODELS.get(kind)
    if model is None:
        raise MessageError(f"unknown event kind {kind!r}")
    try:
        return model.model_validate(payload)
    except ValidationError as exc:
        raise MessageError(_describe(exc, what=kind, tagged=False)) from exc


def check_ack(command_type: str, reply: Ack) -> BaseModel:
    """Check a successful reply carries what the document promises for ``command_type``."""
    model = ACK_MODELS[command_type]
    try:
        return model.model_validate(reply.model_dump())
    except ValidationError as exc:
        raise MessageError(_describe(exc, what=f"{command_type} ack", tagged=False)) from exc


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


# ------------------------------------------------------------------------------------ schemas
def _event_schema(kind: str, payload: type[BaseModel]) -> dict[str, Any]:
    envelope = {
        "type": "object",
        "title": f"event {kind}",
        "properties": {
            "type": {"const": "event"},
            "kind": {"const": kind},
            "seq": {"type": "integer", "minimum": 1},
            "payload": {"$ref": "#/$defs/payload"},
        },
        "required": ["type", "kind", "seq", "payload"],
        "additionalProperties": False,
    }
    body = payload.model_json_schema(ref_template="#/$defs/{model}")
    defs = body.pop("$defs", {})
    defs["payload"] = body
    return {**envelope, "$defs": defs}


def protocol_schemas() -> dict[str, dict[str, Any]]:
    """A JSON Schema (draft 2020-12) per message, named ``command.<type>``, ``ack.<type>``,
    ``ack.error`` and ``event.<kind>`` (what ``study-app robot schema`` prints)."""
    dialect = "https://json-schema.org/draft/2020-12/schema"
    out: dict[str, dict[str, Any]] = {}
    for name, command in COMMAND_MODELS.items():
        out[f"command.{name}"] = command.model_json_schema()
    for name, reply in ACK_MODELS.items():
        out[f"ack.{name}"] = reply.model_json_schema()
    out["ack.error"] = ErrorReply.model_json_schema()
    for kind, payload in PAYLOAD_MODELS.items():
        out[f"event.{kind}"] = _event_schema(kind, payload)
    return {
        name: {
            "$schema": dialect,
            "$id": f"{PROTOCOL_NAME}/v{PROTOCOL_VERSION}/{name}.schema.json",
            **schema,
        }
        for name, schema in out.items()
    }

"""Plain value types of the robot side: poses, commands, telemetry and crossing metrics.

Every type is a frozen, slotted dataclass (cheap enough to build 10 times a second in the
control loop) with ``to_dict()`` returning JSON-able builtins and ``from_dict()`` reading the
same back, so the app can store telemetry and stream it to a browser unchanged.

Frames and units
----------------
- World frame: metres, x/y as in the map file, angles in radians counter-clockwise from +x.
- ``VelocityCommand`` is in the robot's *body* frame (x forward, y to the left), what an
  omni-directional base takes; ``Twist`` is a velocity in the *world* frame.
- "Left"/"right" of a crossing are always seen from the robot, in its direction of travel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from study_app.robot.params import RobotParams


def _opt(value: Any, cls: Any) -> Any:
    return None if value is None else cls.from_dict(value)


@dataclass(frozen=True, slots=True)
class Pose:
    """A planar pose in the world frame."""

    x_m: float
    y_m: float
    theta_rad: float = 0.0

    def to_dict(self) -> dict[str, float]:
        return {"x_m": self.x_m, "y_m": self.y_m, "theta_rad": self.theta_rad}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Pose:
        return cls(float(data["x_m"]), float(data["y_m"]), float(data.get("theta_rad", 0.0)))

    def distance_to(self, other: Pose) -> float:
        """Euclidean distance between the two positions, in metres."""
        return math.hypot(other.x_m - self.x_m, other.y_m - self.y_m)


@dataclass(frozen=True, slots=True)
class VelocityCommand:
    """A velocity command in the robot's body frame (x forward, y left)."""

    vx_mps: float = 0.0
    vy_mps: float = 0.0
    omega_radps: float = 0.0

    def to_dict(self) -> dict[str, float]:
        return {"vx_mps": self.vx_mps, "vy_mps": self.vy_mps, "omega_radps": self.omega_radps}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> VelocityCommand:
        return cls(float(data["vx_mps"]), float(data["vy_mps"]), float(data["omega_radps"]))


@dataclass(frozen=True, slots=True)
class Twist:
    """A velocity in the world frame."""

    vx_mps: float = 0.0
    vy_mps: float = 0.0
    omega_radps: float = 0.0

    @property
    def speed_mps(self) -> float:
        """Linear speed, in m/s."""
        return math.hypot(self.vx_mps, self.vy_mps)

    def to_dict(self) -> dict[str, float]:
        return {"vx_mps": self.vx_mps, "vy_mps": self.vy_mps, "omega_radps": self.omega_radps}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Twist:
        return cls(float(data["vx_mps"]), float(data["vy_mps"]), float(data["omega_radps"]))


ROTATION_KEY = "planner.rotation_enabled"
SLIDE_KEY = "planner.slide_enabled"


@dataclass(frozen=True, slots=True)
class Condition:
    """What the robot does in one condition of a study: a label plus parameter overrides.

    ``overrides`` are (dotted key, value) pairs of :class:`~study_app.robot.params.RobotParams`
    (``study_app.robot.overrides``), validated and sorted by key when the condition is built,
    so two conditions setting the same values are equal and hash alike. The paper's 2 x 2
    cells (Sec. 5.2.3) are :meth:`from_switches`; the step happens in every condition.
    ``Condition()`` runs the robot's parameters as they are.
    """

    label: str = "robot defaults"
    overrides: tuple[tuple[str, bool | int | float | str], ...] = ()

    def __post_init__(self) -> None:
        from study_app.robot.overrides import validate_overrides

        if not isinstance(self.label, str) or not self.label.strip():
            raise ValueError(f"a condition needs a label, got {self.label!r}")
        pairs = dict(self.overrides)
        if len(pairs) != len(self.overrides):
            raise ValueError(f"condition {self.label!r} sets a parameter twice")
        object.__setattr__(self, "overrides", tuple(validate_overrides(pairs).items()))

    @classmethod
    def from_switches(cls, *, rotation: bool = True, slide: bool = True) -> Condition:
        """One cell of the paper's 2 x 2 design, labelled as the paper's figures do
        (``"slide + rotation"``, ``"no slide + no rotation"``)."""
        label = f"{'slide' if slide else 'no slide'} + {'rotation' if rotation else 'no rotation'}"
        return cls(
            label=label, overrides=((ROTATION_KEY, bool(rotation)), (SLIDE_KEY, bool(slide)))
        )

    def same_robot_as(self, other: Condition) -> bool:
        """Whether the two set the robot alike, whatever their labels: a robot of protocol
        revision 1 or 2 reports only the switches (a switch left alone is on, the robot's
        default) and no label."""
        switches_on = {ROTATION_KEY: True, SLIDE_KEY: True}
        return {**switches_on, **self.override_map()} == {**switches_on, **other.override_map()}

    def override_map(self) -> dict[str, bool | int | float | str]:
        """The overrides as a dict."""
        return dict(self.overrides)

    def params(self, base: RobotParams) -> RobotParams:
        """``base`` with this condition's overrides applied (``base`` itself if none)."""
        from study_app.robot.overrides import apply_overrides

        return apply_overrides(base, self.overrides)

    @property
    def rotation(self) -> bool:
        """Whether the condition turns the body open (the override, else the default on);
        the effective switch is ``self.params(base).planner.rotation_enabled``."""
        return bool(self.override_map().get(ROTATION_KEY, True))

    @property
    def slide(self) -> bool:
        """Whether the condition slides after the step (the override, else the default on)."""
        return bool(self.override_map().get(SLIDE_KEY, True))

    def to_dict(self) -> dict[str, Any]:
        return {"label": self.label, "overrides": self.override_map()}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Condition:
        """Read :meth:`to_dict` back; the paper's older ``{"rotation", "slide"}`` form too."""
        if "label" not in data and {"rotation", "slide"} <= data.keys():
            return cls.from_switches(rotation=bool(data["rotation"]), slide=bool(data["slide"]))
        return cls(
            label=str(data["label"]), overrides=tuple(dict(data.get("overrides", {})).items())
        )


@dataclass(frozen=True, slots=True)
class PersonEstimate:
    """One tracked person as the robot's people tracker sees them (world frame)."""

    track_id: int
    x_m: float
    y_m: float
    vx_mps: float
    vy_mps: float
    position_std_m: float
    time_since_detection_s: float = 0.0

    @property
    def speed_mps(self) -> float:
        return math.hypot(self.vx_mps, self.vy_mps)

    def to_dict(self) -> dict[str, Any]:
        return {
            "track_id": self.track_id,
            "x_m": self.x_m,
            "y_m": self.y_m,
            "vx_mps": self.vx_mps,
            "vy_mps": self.vy_mps,
            "position_std_m": self.position_std_m,
            "time_since_detection_s": self.time_since_detection_s,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PersonEstimate:
        return cls(
            track_id=int(data["track_id"]),
            x_m=float(data["x_m"]),
            y_m=float(data["y_m"]),
            vx_mps=float(data["vx_mps"]),
            vy_mps=float(data["vy_mps"]),
            position_std_m=float(data["position_std_m"]),
            time_since_detection_s=float(data.get("time_since_detection_s", 0.0)),
        )


@dataclass(frozen=True, slots=True)
class PersonState:
    """Ground truth of the simulated person: an ellipse of ``breadth_m`` x ``depth_m``.

    ``heading_rad`` is the walking direction (where the chest faces when not turned);
    ``shoulder_turn_rad`` is how far the shoulders are turned away from square to it
    (0 = square, pi/2 = fully sideways). ``behaviour`` is the pedestrian's current state,
    e.g. ``"walk"``, ``"pass"``, ``"block"``, ``"wait"``.
    """

    x_m: float
    y_m: float
    heading_rad: float
    vx_mps: float
    vy_mps: float
    shoulder_turn_rad: float = 0.0
    breadth_m: float = 0.45
    depth_m: float = 0.25
    behaviour: str = "walk"

    @property
    def speed_mps(self) -> float:
        return math.hypot(self.vx_mps, self.vy_mps)

    def to_dict(self) -> dict[str, Any]:
        return {
            "x_m": self.x_m,
            "y_m": self.y_m,
            "heading_rad": self.heading_rad,
            "vx_mps": self.vx_mps,
            "vy_mps": self.vy_mps,
            "shoulder_turn_rad": self.shoulder_turn_rad,
            "breadth_m": self.breadth_m,
            "depth_m": self.depth_m,
            "behaviour": self.behaviour,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PersonState:
        return cls(
            x_m=float(data["x_m"]),
            y_m=float(data["y_m"]),
            heading_rad=float(data["heading_rad"]),
            vx_mps=float(data["vx_mps"]),
            vy_mps=float(data["vy_mps"]),
            shoulder_turn_rad=float(data.get("shoulder_turn_rad", 0.0)),
            breadth_m=float(data.get("breadth_m", 0.45)),
            depth_m=float(data.get("depth_m", 0.25)),
            behaviour=str(data.get("behaviour", "walk")),
        )


@dataclass(frozen=True, slots=True)
class TelemetrySample:
    """Everything the controller knew and did at one 10 Hz tick.

    Ground-truth fields (``robot_pose``, ``robot_velocity``, ``person_truth`` and the
    clearances) come from the simulator, or on a real robot from the best available source;
    ``localisation`` and ``people`` are what the robot believed. ``tracking_lost`` and
    ``localisation_jump`` are the *visible symptoms* of sensor problems (what a condition
    checker can see in a real run); ``faults_active`` names injected faults (simulation only).
    ``safety_reason`` says why the safety layer (``study_app.robot.safety``) slowed or stopped
    the robot this tick (``None``: it did not). ``people_truth`` is every simulated person
    (``person_truth`` is the first of them, kept for one-person readers; with a single
    person ``people_truth`` stays empty, so one-person telemetry keeps its size): read both
    through :meth:`all_people`.

    ``phase`` is the planner phase (see ``study_app.robot.planner.Phase``) and
    ``rotation_state`` one of ``"none"``, ``"rotating"``, ``"rotated"``, ``"unwinding"``.
    """

    t_s: float
    robot_pose: Pose
    robot_velocity: Twist
    command: VelocityCommand
    phase: str
    rotation_state: str = "none"
    goal: Pose | None = None
    t_cross_s: float | None = None
    step_side: str | None = None
    people: tuple[PersonEstimate, ...] = ()
    person_truth: PersonState | None = None
    localisation: Pose | None = None
    clearance_person_m: float | None = None
    clearance_wall_m: float | None = None
    tracking_lost: bool = False
    localisation_jump: bool = False
    safety_stop: bool = False
    faults_active: tuple[str, ...] = field(default=())
    safety_reason: str | None = None
    people_truth: tuple[PersonState, ...] = ()
    planner_note: str | None = None

    def all_people(self) -> tuple[PersonState, ...]:
        """Every simulated person's ground truth at this tick."""
        if self.people_truth:
            return self.people_truth
        return () if self.person_truth is None else (self.person_truth,)

    def to_dict(self) -> dict[str, Any]:
        return {
            "t_s": self.t_s,
            "robot_pose": self.robot_pose.to_dict(),
            "robot_velocity": self.robot_velocity.to_dict(),
            "command": self.command.to_dict(),
            "phase": self.phase,
            "rotation_state": self.rotation_state,
            "goal": None if self.goal is None else self.goal.to_dict(),
            "t_cross_s": self.t_cross_s,
            "step_side": self.step_side,
            "people": [p.to_dict() for p in self.people],
            "person_truth": None if self.person_truth is None else self.person_truth.to_dict(),
            "localisation": None if self.localisation is None else self.localisation.to_dict(),
            "clearance_person_m": self.clearance_person_m,
            "clearance_wall_m": self.clearance_wall_m,
            "tracking_lost": self.tracking_lost,
            "localisation_jump": self.localisation_jump,
            "safety_stop": self.safety_stop,
            "faults_active": list(self.faults_active),
            "safety_reason": self.safety_reason,
            "people_truth": [p.to_dict() for p in self.people_truth],
            "planner_note": self.planner_note,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TelemetrySample:
        def opt_float(key: str) -> float | None:
            value = data.get(key)
            return None if value is None else float(value)

        return cls(
            t_s=float(data["t_s"]),
            robot_pose=Pose.from_dict(data["robot_pose"]),
            robot_velocity=Twist.from_dict(data["robot_velocity"]),
            command=VelocityCommand.from_dict(data["command"]),
            phase=str(data["phase"]),
            rotation_state=str(data.get("rotation_state", "none")),
            goal=_opt(data.get("goal"), Pose),
            t_cross_s=opt_float("t_cross_s"),
            step_side=data.get("step_side"),
            people=tuple(PersonEstimate.from_dict(p) for p in data.get("people", ())),
            person_truth=_opt(data.get("person_truth"), PersonState),
            localisation=_opt(data.get("localisation"), Pose),
            clearance_person_m=opt_float("clearance_person_m"),
            clearance_wall_m=opt_float("clearance_wall_m"),
            tracking_lost=bool(data.get("tracking_lost", False)),
            localisation_jump=bool(data.get("localisation_jump", False)),
            safety_stop=bool(data.get("safety_stop", False)),
            faults_active=tuple(str(f) for f in data.get("faults_active", ())),
            safety_reason=data.get("safety_reason"),
            people_truth=tuple(PersonState.from_dict(p) for p in data.get("people_truth", ())),
            planner_note=data.get("planner_note"),
        )


@dataclass(frozen=True, slots=True)
class PersonMetrics:
    """How one simulated person of a scenario fared (``people`` of :class:`CrossingMetrics`).

    ``got_past``: a person who walks towards or overtakes the robot reached the far end of
    the aisle (``None`` for someone who stood or turned back by design). ``delay_s``: their
    time to the end of their walk against walking the same path alone (``None`` when they did
    not finish it).
    """

    index: int
    collision: bool
    min_clearance_m: float | None
    got_past: bool | None
    delay_s: float | None
    min_speed_mps: float | None = None
    waited_s: float = 0.0
    personal_space_s: float = 0.0
    intimate_space_s: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PersonMetrics:
        known = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in known})


@dataclass(frozen=True, slots=True)
class CrossingMetrics:
    """The measures of one crossing; the keys of ``study-app simulate --json``.

    Times are seconds from the first sample; distances metres; angles degrees. Headings are
    body yaw relative to the direction of travel along the aisle, positive = turned towards
    the open side (away from the wall the robot stepped to). ``None`` means "did not happen".
    """

    condition: Condition
    collision: bool
    min_clearance_m: float | None
    min_wall_clearance_m: float | None
    step_start_s: float | None
    step_start_distance_m: float | None
    step_side: str | None
    step_end_s: float | None
    rotation_start_s: float | None
    rotation_start_t_cross_s: float | None
    crossing_s: float | None
    heading_at_crossing_deg: float | None
    max_heading_deg: float
    rotation_done_before_crossing_s: float | None
    robot_speed_at_crossing_mps: float | None
    slide_distance_m: float | None
    robot_stopped_s: float
    lateral_jitter_m: float
    returned_to_middle: bool
    reached_goal: bool
    time_to_goal_s: float | None
    person_min_speed_mps: float | None
    person_waited_s: float
    person_max_shoulder_turn_deg: float | None
    person_got_past: bool
    tracking_lost_s: float
    localisation_jumps: int
    safety_stops_s: float
    # ---- who the crossing was measured on (issue 20, ``robot.observed_person``): "truth"
    # (the simulator's or a motion capture's ``person_truth``), "tracked" (the robot's
    # ``people[]``) or "none"; how well the crossing time is known; why the telemetry is too
    # thin to decide the crossing (None: it is not)
    person_source: str | None = None
    crossing_std_s: float | None = None
    crossing_undecided: str | None = None
    # ---- beyond the scripted crossing (issue 9); defaults keep older producers valid
    blocked: bool = False
    blocked_reason: str | None = None
    deadlock: bool = False
    rotation_timing: str | None = None
    path_length_m: float | None = None
    path_efficiency: float | None = None
    max_accel_mps2: float | None = None
    rms_accel_mps2: float | None = None
    max_jerk_mps3: float | None = None
    rms_jerk_mps3: float | None = None
    min_time_to_collision_s: float | None = None
    personal_space_s: float = 0.0
    intimate_space_s: float = 0.0
    robot_speed_near_people_mps: float | None = None
    person_delay_s: float | None = None
    safety_stop_reasons: tuple[str, ...] = ()
    people: tuple[PersonMetrics, ...] = ()
    # ---- passive safety (issue 21, study_app.robot.contacts): contacts with people, the
    # robot's fastest speed during each, and how many had it moving faster than 0.05 m/s
    contacts: int = 0
    moving_contacts: int = 0
    goal_occupied: bool = False  # someone stood on the goal: the robot waited short of them
    contact_robot_speeds_mps: tuple[float, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, Condition):
                value = value.to_dict()
            elif f.name == "people":
                value = [p.to_dict() for p in value]
            elif f.name in ("safety_stop_reasons", "contact_robot_speeds_mps"):
                value = list(value)
            out[f.name] = value
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> CrossingMetrics:
        """Read ``to_dict()`` back; keys added after a producer was written may be missing."""
        from dataclasses import MISSING

        kwargs: dict[str, Any] = {}
        for f in fields(cls):
            if f.name not in data:
                if f.default is MISSING:
                    raise ValueError(f"crossing metrics: missing key {f.name!r}")
                continue
            kwargs[f.name] = data[f.name]
        kwargs["condition"] = Condition.from_dict(data["condition"])
        if "people" in kwargs:
            kwargs["people"] = tuple(PersonMetrics.from_dict(p) for p in kwargs["people"])
        for name in ("safety_stop_reasons", "contact_robot_speeds_mps"):
            if name in kwargs:
                kwargs[name] = tuple(kwargs[name])
        return cls(**kwargs)

"""Body contacts between the robot and people, and who was moving at each (passive safety).

*Passive safety* (Fraichard 2007, "A short paper about motion safety", ICRA; Macek et al.
2009): a robot is passively safe if, should a collision happen, the robot is at rest - it is
never the one moving into contact. A person who walks into a robot that stands still is
their choice; a robot that drives into a person, or into one it could have seen coming, is a
fault of the robot.

A **contact** is one episode in which a person's body (their ellipse, shoulders as turned)
comes within ``CONTACT_GAP_M`` of the robot's footprint: consecutive samples in contact with
the same person are one contact. Its robot speed is the fastest the robot moved (its true
velocity) during the episode; it is a **moving contact** when that is above
``MOVING_SPEED_MPS`` (0.05 m/s, the issue's threshold: the base's odometry noise and a
standing robot's hold corrections stay below it).

The simulated bodies are solid - a person never steps into the robot, they stop 5 mm short
(``sim/pedestrian.py``) - so touching is a gap under 1 cm, not an overlap.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from study_app.robot.geometry import ellipse_circle_clearance
from study_app.robot.types import PersonState, TelemetrySample

CONTACT_GAP_M = 0.01
MOVING_SPEED_MPS = 0.05
_OUT_OF_SCENE = ("absent", "done")


@dataclass(frozen=True, slots=True)
class ContactEvent:
    """One contact: with whom, when, how fast the robot moved, how close it came."""

    person: int
    start_s: float
    end_s: float
    robot_speed_mps: float
    min_gap_m: float

    @property
    def moving(self) -> bool:
        return self.robot_speed_mps > MOVING_SPEED_MPS


def body_gap_m(person: PersonState, x_m: float, y_m: float, radius_m: float) -> float:
    """Gap between a person's body (shoulders as turned) and a footprint disc."""
    angle = person.heading_rad + math.pi / 2 + person.shoulder_turn_rad
    return ellipse_circle_clearance(
        person.x_m, person.y_m, angle, person.breadth_m / 2, person.depth_m / 2, x_m, y_m, radius_m
    )


def truth_people(sample: TelemetrySample) -> tuple[tuple[int, PersonState], ...]:
    """The simulated (or motion-captured) people of a sample, keyed by their order."""
    return tuple(enumerate(sample.all_people()))


def contact_events(
    samples: Sequence[TelemetrySample],
    *,
    robot_radius_m: float,
    people_of: Callable[[TelemetrySample], Sequence[tuple[int, PersonState]]] = truth_people,
) -> tuple[ContactEvent, ...]:
    """Every contact of the task, in order of its start (see the module docstring).

    ``people_of`` gives each sample's people with a key that stays the same person's over the
    task: the outside truth (default), or the robot's tracks where there is none
    (``observed_person.sensed_people``)."""
    events: list[ContactEvent] = []
    open_: dict[int, ContactEvent] = {}
    reach = robot_radius_m + CONTACT_GAP_M
    t0 = samples[0].t_s if samples else 0.0
    for sample in samples:
        pose = sample.robot_pose
        speed = math.hypot(sample.robot_velocity.vx_mps, sample.robot_velocity.vy_mps)
        touching: set[int] = set()
        for k, person in people_of(sample):
            if person.behaviour in _OUT_OF_SCENE:
                continue
            semi = max(person.breadth_m, person.depth_m) / 2
            if math.hypot(person.x_m - pose.x_m, person.y_m - pose.y_m) > reach + semi:
                continue  # cannot touch: further than the body's longest reach
            gap = body_gap_m(person, pose.x_m, pose.y_m, robot_radius_m)
            if gap > CONTACT_GAP_M:
                continue
            touching.add(k)
            t = round(sample.t_s - t0, 3)
            event = open_.get(k)
            if event is None:
                open_[k] = ContactEvent(k, t, t, speed, gap)
            else:
                open_[k] = ContactEvent(
                    k,
                    event.start_s,
                    t,
                    max(event.robot_speed_mps, speed),
                    min(event.min_gap_m, gap),
                )
        for k in [k for k in open_ if k not in touching]:
            events.append(open_.pop(k))
    events.extend(open_.values())
    events.sort(key=lambda e: (e.start_s, e.person))
    return tuple(
        ContactEvent(
            e.person, e.start_s, e.end_s, round(e.robot_speed_mps, 3), round(e.min_gap_m, 4)
        )
        for e in events
    )

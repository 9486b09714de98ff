"""What ``/study_app/markers`` shows (visualization_msgs/MarkerArray), without ROS.

The node publishes these live; the MCAP export (``services/mcap_export.py``) writes the same
markers from the stored telemetry, so a replayed task looks in RViz or Foxglove as it did on the
robot. Each `MarkerSpec` is one ``visualization_msgs/Marker`` (``ADD``, in the map frame).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from study_app.robot.types import PersonEstimate, Pose

# visualization_msgs/Marker's type constants
ARROW = 0
CYLINDER = 3
# a marker disappears this long after the last one came (the node stopped, the replay paused)
LIFETIME_S = 0.5
PERSON_DIAMETER_M = 0.45
PERSON_HEIGHT_M = 1.7
ROBOT_BLUE = (0.2, 0.4, 1.0)


@dataclass(frozen=True, slots=True)
class MarkerSpec:
    ns: str
    ident: int
    kind: int  # ARROW or CYLINDER
    pose: Pose
    z_m: float  # height of the marker's centre
    scale: tuple[float, float, float]  # metres
    rgba: tuple[float, float, float, float]


def marker_specs(
    *,
    pose: Pose,
    goal: Pose | None,
    people: Sequence[PersonEstimate],
    footprint_radius_m: float,
) -> list[MarkerSpec]:
    """The robot's footprint and heading, its temporary goal, the tracked people."""
    d = 2 * footprint_radius_m
    specs = [
        MarkerSpec("footprint", 0, CYLINDER, pose, 0.05, (d, d, 0.1), (*ROBOT_BLUE, 0.6)),
        MarkerSpec("heading", 0, ARROW, pose, 0.12, (0.5, 0.06, 0.06), (*ROBOT_BLUE, 1.0)),
    ]
    if goal is not None:
        specs.append(
            MarkerSpec("goal", 0, ARROW, goal, 0.05, (0.35, 0.08, 0.08), (0.1, 0.8, 0.2, 1.0))
        )
    specs.extend(
        MarkerSpec(
            "people",
            person.track_id,
            CYLINDER,
            Pose(person.x_m, person.y_m),
            PERSON_HEIGHT_M / 2,
            (PERSON_DIAMETER_M, PERSON_DIAMETER_M, PERSON_HEIGHT_M),
            (1.0, 0.5, 0.1, 0.7),
        )
        for person in people
    )
    return specs

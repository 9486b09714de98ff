"""Value types: JSON round trips."""

from __future__ import annotations

import json

from study_app.robot.types import (
    Condition,
    PersonEstimate,
    PersonState,
    Pose,
    TelemetrySample,
    Twist,
    VelocityCommand,
)


def test_telemetry_sample_round_trips_through_json() -> None:
    sample = TelemetrySample(
        t_s=1.2,
        robot_pose=Pose(0.4, 6.0, -1.5),
        robot_velocity=Twist(0.0, -0.4, 0.1),
        command=VelocityCommand(0.4, 0.0, 0.1),
        phase="slide",
        rotation_state="rotating",
        goal=Pose(0.4, 5.5, -1.5),
        t_cross_s=1.7,
        step_side="right",
        people=(PersonEstimate(1, 0.6, 3.0, 0.0, 1.2, 0.03, 0.1),),
        person_truth=PersonState(0.6, 3.0, 1.57, 0.0, 1.2, 0.5, 0.45, 0.25, "pass"),
        localisation=Pose(0.41, 6.0, -1.5),
        clearance_person_m=0.8,
        clearance_wall_m=0.05,
        tracking_lost=True,
        faults_active=("tracking_dropout",),
    )
    text = json.dumps(sample.to_dict())
    again = TelemetrySample.from_dict(json.loads(text))
    assert again == sample


def test_condition_label_and_round_trip() -> None:
    cond = Condition.from_switches(rotation=False, slide=True)
    assert Condition.from_dict(cond.to_dict()) == cond
    assert cond.label == "slide + no rotation"

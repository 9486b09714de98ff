"""A run's telemetry as two flat tables (``sweep --telemetry``): the robot, and the people.

``telemetry.parquet``: one row per cell and 10 Hz tick - what the robot did and believed;
``telemetry_people.parquet``: one row per cell, tick and person present - their ground truth.
Both carry ``cell`` and ``t_s`` (seconds from the start of the task), so they join on them.
A cell's telemetry travels from a worker as columns (a dict of equal-length lists): cheaper to
pickle than rows, and what Arrow builds a table from.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from study_app.robot.metric_rows import Column
from study_app.robot.types import TelemetrySample

Columns = dict[str, list[Any]]

ROBOT_COLUMNS: tuple[Column, ...] = (
    Column("cell", "str"),
    Column("t_s", "float"),
    Column("phase", "str"),
    Column("rotation_state", "str"),
    Column("robot_x_m", "float"),
    Column("robot_y_m", "float"),
    Column("robot_theta_rad", "float"),
    Column("robot_vx_mps", "float"),
    Column("robot_vy_mps", "float"),
    Column("robot_omega_radps", "float"),
    Column("command_vx_mps", "float"),
    Column("command_vy_mps", "float"),
    Column("command_omega_radps", "float"),
    Column("believed_x_m", "float"),
    Column("believed_y_m", "float"),
    Column("believed_theta_rad", "float"),
    Column("t_cross_s", "float"),
    Column("step_side", "str"),
    Column("clearance_person_m", "float"),
    Column("clearance_wall_m", "float"),
    Column("tracked_people", "int"),
    Column("tracking_lost", "bool"),
    Column("localisation_jump", "bool"),
    Column("safety_stop", "bool"),
    Column("safety_reason", "str"),
    Column("planner_note", "str"),
)
PEOPLE_COLUMNS: tuple[Column, ...] = (
    Column("cell", "str"),
    Column("t_s", "float"),
    Column("index", "int"),
    Column("x_m", "float"),
    Column("y_m", "float"),
    Column("heading_rad", "float"),
    Column("vx_mps", "float"),
    Column("vy_mps", "float"),
    Column("shoulder_turn_rad", "float"),
    Column("behaviour", "str"),
)

__all__ = ["PEOPLE_COLUMNS", "ROBOT_COLUMNS", "Columns", "telemetry_columns"]


def _people_at(sample: TelemetrySample) -> list[tuple[int, Any]]:
    """(index, state) of each person present (not yet entered or gone: ``"absent"``)."""
    return [
        (index, person)
        for index, person in enumerate(sample.all_people())
        if person is not None and person.behaviour != "absent"
    ]


def telemetry_columns(key: str, samples: Sequence[TelemetrySample]) -> tuple[Columns, Columns]:
    """The robot's and the people's columns of one cell's samples (times from its start)."""
    robot: Columns = {c.name: [] for c in ROBOT_COLUMNS}
    people: Columns = {c.name: [] for c in PEOPLE_COLUMNS}
    start = samples[0].t_s if samples else 0.0
    for s in samples:
        t = round(s.t_s - start, 6)
        believed = s.localisation
        values = {
            "cell": key,
            "t_s": t,
            "phase": s.phase,
            "rotation_state": s.rotation_state,
            "robot_x_m": s.robot_pose.x_m,
            "robot_y_m": s.robot_pose.y_m,
            "robot_theta_rad": s.robot_pose.theta_rad,
            "robot_vx_mps": s.robot_velocity.vx_mps,
            "robot_vy_mps": s.robot_velocity.vy_mps,
            "robot_omega_radps": s.robot_velocity.omega_radps,
            "command_vx_mps": s.command.vx_mps,
            "command_vy_mps": s.command.vy_mps,
            "command_omega_radps": s.command.omega_radps,
            "believed_x_m": None if believed is None else believed.x_m,
            "believed_y_m": None if believed is None else believed.y_m,
            "believed_theta_rad": None if believed is None else believed.theta_rad,
            "t_cross_s": s.t_cross_s,
            "step_side": s.step_side,
            "clearance_person_m": s.clearance_person_m,
            "clearance_wall_m": s.clearance_wall_m,
            "tracked_people": len(s.people),
            "tracking_lost": s.tracking_lost,
            "localisation_jump": s.localisation_jump,
            "safety_stop": s.safety_stop,
            "safety_reason": s.safety_reason,
            "planner_note": s.planner_note,
        }
        for name, value in values.items():
            robot[name].append(value)
        for index, person in _people_at(s):
            for name, value in (
                ("cell", key),
                ("t_s", t),
                ("index", index),
                ("x_m", person.x_m),
                ("y_m", person.y_m),
                ("heading_rad", person.heading_rad),
                ("vx_mps", person.vx_mps),
                ("vy_mps", person.vy_mps),
                ("shoulder_turn_rad", person.shoulder_turn_rad),
                ("behaviour", person.behaviour),
            ):
                people[name].append(value)
    return robot, people

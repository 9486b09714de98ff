"""Every number of the robot side in frozen, validated parameter objects.

Values come from the paper (Senft, Satake & Kanda, HRI '20, Sec. 4) where it gives them; the
rest are ours (see ``docs/paper.md``) and marked so. A protocol file overrides any of them
under ``[robot.planner]``, ``[robot.navigator]``, ``[robot.perception]`` and ``[robot.body]``;
unknown keys are refused.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field


class _Params(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class RobotBodyParams(_Params):
    """The omni-directional base (QFS-02) under a Robovie-R3 upper body (paper Sec. 4.1)."""

    footprint_radius_m: float = Field(0.27, gt=0, description="round body, 54 cm wide")
    height_m: float = Field(1.10, gt=0)
    max_linear_speed_mps: float = Field(1.5, gt=0, description="QFS-02 limit")
    max_angular_speed_radps: float = Field(1.0, gt=0, description="QFS-02 limit, about 57 deg/s")
    max_linear_accel_mps2: float = Field(0.8, gt=0, description="ours: not given by the paper")
    max_angular_accel_radps2: float = Field(2.0, gt=0, description="ours: not given by the paper")
    lidar_height_m: float = Field(1.43, gt=0)


class PlannerParams(_Params):
    """The step-slide-rotate planner (paper Sec. 4.3), updated at ``rate_hz``."""

    rate_hz: float = Field(10.0, gt=0, description="paper: path updated at 10 Hz")
    step_start_distance_m: float = Field(
        4.0, gt=0, description="paper: step when the person is closer than 4 m"
    )
    slide_lookahead_m: float = Field(
        0.5, gt=0, description="paper: temporary goal along the wall 0.5 m ahead"
    )
    t_cross_threshold_s: float = Field(
        1.8, gt=0, description="paper: rotate when t_cross = d_p / v_r falls under 1.8 s"
    )
    rotation_angle_deg: float = Field(
        60.0, ge=0, le=90, description="paper: 60 degree 'open' rotation"
    )
    cruise_speed_mps: float = Field(0.6, gt=0, description="ours: cruising speed in an aisle")
    slide_speed_mps: float = Field(0.4, gt=0, description="ours: slide at most 0.4 m/s")
    step_slowdown_speed_mps: float = Field(
        0.3,
        gt=0,
        description="ours: speed the robot slows to before moving diagonally (and keeps in it)",
    )
    step_lookahead_m: float = Field(
        0.25, gt=0, description="ours: the diagonal's goal is this far ahead along the aisle"
    )
    step_speed_mps: float = Field(
        0.4, gt=0, description="ours: speed limit (as a vector) of the diagonal"
    )
    wall_clearance_m: float = Field(
        0.04,
        ge=0,
        description=(
            "ours: gap kept between the footprint and the wall when stepped; with 54 cm in a "
            "95 cm aisle this leaves 37 cm, so a person must turn their shoulders to pass"
        ),
    )
    lane_tolerance_m: float = Field(
        0.015, gt=0, description="ours: the step is over once this close to the wall lane"
    )
    default_step_side: Literal["left", "right"] = Field(
        "right", description="ours: side of the step when the person is exactly in the middle"
    )
    person_behind_distance_m: float = Field(
        0.5,
        gt=0,
        description=(
            "ours: the person is 'behind the robot' once their centre is this far past the "
            "robot's centre along the aisle (end of the wait, start of the return to the middle)"
        ),
    )
    person_half_width_m: float = Field(
        0.08,
        ge=0,
        description=(
            "ours: a person whose centre is closer than footprint radius + this to the robot's "
            "line is in its lane (same side); someone squeezing past is about 0.45 m off it"
        ),
    )
    yield_distance_m: float = Field(
        1.3,
        gt=0,
        description="ours: same side - stop when the person is in the robot's lane this close "
        "(centre to centre)",
    )
    min_closing_speed_mps: float = Field(
        0.05, gt=0, description="ours: below this closing speed t_cross is taken as infinite"
    )
    rotation_done_tolerance_deg: float = Field(
        2.0, gt=0, description="ours: the rotation counts as finished this close to its angle"
    )
    aisle_entry_margin_m: float = Field(
        1.0,
        ge=0,
        description="ours: a person this far beyond an aisle's ends still counts as in it",
    )
    goal_tolerance_m: float = Field(0.05, gt=0, description="ours: goal reached this close")
    waypoint_tolerance_m: float = Field(
        0.3, gt=0, description="ours: switch to the next route waypoint this close"
    )
    corner_speed_mps: float = Field(
        0.35, gt=0, description="ours: speed limit near a corner of a free-navigation route"
    )
    corner_lookahead_m: float = Field(
        0.3, gt=0, description="ours: carrot distance near a corner (smaller cuts less)"
    )
    route_clearance_m: float = Field(
        0.08, ge=0, description="ours: extra gap to walls kept by free-navigation routes"
    )
    people_tracking_range_m: float = Field(20.0, gt=0, description="paper: people within 20 m")
    # ---- several people, standing shoppers, narrow aisles (issue 9); all ours
    patience_s: float = Field(
        10.0, gt=0, description="ours: wait this long for a standing person before giving way"
    )
    decision_dwell_s: float = Field(
        1.0, ge=0, description="ours: at most one change of decision per person per this time"
    )
    standing_speed_mps: float = Field(
        0.2, ge=0, description="ours: a tracked person slower than this is standing"
    )
    standing_person_half_width_m: float = Field(
        0.225,
        gt=0,
        description="ours: half the shoulder breadth (a standing person may face any way)",
    )
    passing_clearance_m: float = Field(
        0.10, ge=0, description="ours: gap the robot keeps when passing a standing person"
    )
    person_min_passing_width_m: float = Field(
        0.35,
        gt=0,
        description=(
            "ours: width a walking person needs to squeeze past the robot (chest depth 0.25 m, "
            "fully turned, and 5 cm each side)"
        ),
    )
    standing_wait_distance_m: float = Field(
        1.2, gt=0, description="ours: wait this far (centres) behind a standing person"
    )
    overtake_detect_m: float = Field(
        2.5, gt=0, description="ours: watch for people behind who are faster this far back"
    )
    overtake_speed_margin_mps: float = Field(
        0.15, ge=0, description="ours: 'faster than the robot' by at least this"
    )
    let_pass_speed_mps: float = Field(
        0.15, ge=0, description="ours: speed while stepped aside for someone overtaking"
    )
    follow_gap_m: float = Field(
        1.0, gt=0, description="ours: gap (centres) kept to a slower person walking ahead"
    )
    back_out_speed_mps: float = Field(0.3, gt=0, description="ours: reversing speed")
    rotation_lead_s: float = Field(
        0.0,
        ge=0,
        description=(
            "ours: start the rotation when the time to the crossing along the aisle is the "
            "turn's duration plus this, if the paper's t_cross rule has not started it yet"
        ),
    )


class NavigatorParams(_Params):
    """The PID navigator that follows the planner's first goal (paper Sec. 4.4)."""

    kp_linear: float = Field(1.2, gt=0, description="1/s")
    ki_linear: float = Field(0.2, ge=0, description="1/s^2, used only near the goal")
    kd_linear: float = Field(0.1, ge=0, description="dimensionless")
    kp_lateral: float = Field(
        3.0,
        gt=0,
        description="ours: 1/s, gain across the direction of travel (under a braking profile)",
    )
    kp_angular: float = Field(2.0, gt=0, description="1/s, for small heading errors")
    integral_zone_m: float = Field(0.3, gt=0, description="integrate only this close to a goal")
    integral_limit_m_s: float = Field(
        0.1, ge=0, description="ours: anti-windup bound of the integral term (m*s)"
    )
    safety_distance_m: float = Field(
        0.10,
        ge=0,
        description=(
            "ours: brake to keep at least this gap to a person or obstacle in the direction "
            "of motion"
        ),
    )
    people_safety_radius_m: float = Field(
        0.12,
        gt=0,
        description=(
            "ours: body radius assumed for a tracked person in the safety check; a person "
            "squeezing past with turned shoulders is about 0.14 m wide each side of their centre"
        ),
    )
    contact_guard_m: float = Field(
        0.015,
        ge=0,
        description=(
            "ours: bottom range finders - never move towards anything closer than this to "
            "the footprint"
        ),
    )
    max_lateral_accel_mps2: float = Field(
        0.5,
        gt=0,
        description="ours: lateral acceleration limit (smooth steps; a 15 cm step takes ~1.1 s)",
    )
    max_lateral_speed_mps: float = Field(
        0.3, gt=0, description="ours: lateral speed limit relative to the direction of travel"
    )
    lateral_smoothing_time_s: float = Field(
        0.15,
        ge=0,
        description=(
            "ours: low-pass on the lateral velocity command; people feel 5 cm of wobble "
            "(paper Sec. 7.2)"
        ),
    )
    hold_deadband_m: float = Field(
        0.03,
        ge=0,
        description=(
            "ours: at a stop goal, closer than this the robot stands still instead of chasing "
            "localisation noise"
        ),
    )
    hold_release_m: float = Field(
        0.10,
        gt=0,
        description=(
            "ours: once standing at a stop goal, move again only if it is this far off "
            "(a re-localisation), not for estimate noise"
        ),
    )
    angular_decel_fraction: float = Field(
        0.9,
        gt=0,
        le=1,
        description="ours: plan heading stops with this share of the angular acceleration",
    )


class PerceptionParams(_Params):
    """The light model of the robot's sensing (paper Sec. 4.4) on top of ground truth."""

    tracking_position_noise_m: float = Field(
        0.03, ge=0, description="ours: std of a LiDAR person detection (cluster centre)"
    )
    tracking_miss_probability: float = Field(
        0.02, ge=0, le=1, description="ours: chance a person is not detected in one scan"
    )
    tracker_accel_noise_mps2: float = Field(
        0.7, gt=0, description="ours: constant-velocity Kalman filter process noise"
    )
    tracker_max_coast_s: float = Field(
        1.0,
        gt=0,
        description="ours: a track survives this long without detections (short occlusions)",
    )
    tracker_gate_m: float = Field(
        0.8, gt=0, description="ours: detections further than this from a track start a new one"
    )
    localisation_noise_m: float = Field(
        0.01, ge=0, description="ours: std of the localisation error (slowly varying)"
    )
    localisation_heading_noise_deg: float = Field(
        0.5, ge=0, description="ours: std of the heading error of the localisation"
    )
    localisation_correlation_time_s: float = Field(
        0.5, gt=0, description="ours: the error is an AR(1) process with this time constant"
    )
    pose_fusion_time_s: float = Field(
        0.5,
        ge=0,
        description=(
            "ours: the controller blends localisation into odometry with this time constant "
            "(0 = use localisation as is); removes the fast part of its noise"
        ),
    )
    localisation_jump_threshold_m: float = Field(
        0.15,
        gt=0,
        description="ours: an estimate moving this much more than odometry in one tick is a jump",
    )


class SafetyParams(_Params):
    """The footprint-aware safety layer (``study_app.robot.safety``); all ours (issue 9)."""

    horizon_s: float = Field(1.0, gt=0, description="the commanded motion is checked this far")
    time_step_s: float = Field(0.1, gt=0, description="resolution of that check")
    decel_mps2: float = Field(
        0.8,
        gt=0,
        description="speed allowed per second to the first contact (half of sqrt(2 a d) at 0.8)",
    )
    stop_speed_mps: float = Field(0.03, ge=0, description="an allowed speed below this is a stop")
    walking_person_radius_m: float = Field(
        0.12,
        gt=0,
        description="a walking person as a disc: about half the chest depth (turned to pass)",
    )
    standing_person_radius_m: float = Field(
        0.225, gt=0, description="a standing person as a disc: half the shoulder breadth"
    )
    standing_speed_mps: float = Field(
        0.2, ge=0, description="a tracked person slower than this counts as standing"
    )
    walking_person_margin_m: float = Field(
        0.0, ge=0, description="contact = closer than this to a walking person's disc"
    )
    standing_person_margin_m: float = Field(
        0.08, ge=0, description="contact = closer than this to a standing person's disc"
    )
    wall_margin_m: float = Field(
        0.012, ge=0, description="contact = closer than this to a wall or range-finder point"
    )


class RobotParams(_Params):
    """All robot-side parameters, as a protocol's ``[robot]`` table gives them."""

    body: RobotBodyParams = RobotBodyParams()
    planner: PlannerParams = PlannerParams()
    navigator: NavigatorParams = NavigatorParams()
    perception: PerceptionParams = PerceptionParams()
    safety: SafetyParams = SafetyParams()

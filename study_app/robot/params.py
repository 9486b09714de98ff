"""Every number of the robot side in frozen, validated parameter objects.

Values come from the paper (Senft, Satake & Kanda, HRI '20, Sec. 4) where it gives them; the
rest are ours (see ``docs/paper.md``) and marked so. A protocol file overrides any of them
under ``[robot.planner]``, ``[robot.navigator]``, ``[robot.perception]`` and ``[robot.body]``;
unknown keys are refused.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator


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
    # ---- the paper's 2 x 2 switches (Sec. 5.2.3); a study condition overrides them
    rotation_enabled: bool = Field(
        True,
        description="paper: turn the body to the 'open' rotation at the crossing (off: keep "
        "facing forward)",
    )
    slide_enabled: bool = Field(
        True,
        description="paper: slide along the wall after the step (off: wait, stopped, until "
        "the person is behind)",
    )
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
        0.3, ge=0, description="ours: speed of the step aside for someone overtaking"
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
    # ---- the rest of the planner's numbers (issue 21: no literal left in robot/planner/)
    aisle_heading_tolerance_deg: float = Field(
        20.0,
        gt=0,
        lt=90,
        description="ours: a route segment runs along an aisle when within this of its axis",
    )
    lane_band_margin_m: float = Field(
        0.3,
        ge=0,
        description=(
            "ours: people this far beyond an aisle's side walls still count as in it (a "
            "shopper leaning into a shelf's bay, a tracked centre off by the body's depth)"
        ),
    )
    overtaker_entry_margin_m: float = Field(
        1.0,
        ge=0,
        description=(
            "ours: someone behind is watched this much further back than aisle_entry_margin_m "
            "(an overtaker at 1.5 m/s covers it in well under a second)"
        ),
    )
    leader_lane_margin_m: float = Field(
        0.3,
        ge=0,
        description=(
            "ours: a person walking ahead is followed when their centre is closer than "
            "footprint radius + this to the robot's line (half a shoulder breadth and 7 cm)"
        ),
    )
    goal_stopped_speed_mps: float = Field(
        0.05, gt=0, description="ours: at the goal the robot counts as stopped below this"
    )
    goal_heading_tolerance_deg: float = Field(
        3.0, gt=0, description="ours: at the goal its heading counts as reached this close"
    )
    final_heading_distance_m: float = Field(
        0.6,
        gt=0,
        description="ours: this close to the final goal the robot turns to the goal's heading",
    )
    person_lost_timeout_s: float = Field(
        2.0,
        gt=0,
        description=(
            "ours: the person being crossed counts as gone after this long untracked (longer "
            "than the trackers' 1-1.5 s coast, so an occlusion is not a departure)"
        ),
    )
    step_slowdown_tolerance_mps: float = Field(
        0.05,
        ge=0,
        description="ours: the slow-down ends this close above step_slowdown_speed_mps",
    )
    step_slowdown_max_s: float = Field(
        1.0,
        gt=0,
        description=(
            "ours: the slow-down ends after this long anyway (0.3 m/s shed at 0.8 m/s^2 "
            "takes 0.4 s; the base's lag adds to it)"
        ),
    )
    rotation_min_person_speed_mps: float = Field(
        0.1,
        ge=0,
        description=(
            "ours: the open rotation is for someone walking, if slowly (squeezing past); "
            "not for someone standing"
        ),
    )
    centred_person_tolerance_m: float = Field(
        1e-3,
        ge=0,
        description="ours: a person this close to the robot's line is exactly in the middle",
    )
    watch_behind_m: float = Field(
        3.0,
        gt=0,
        description="ours: once stepped, the person crossed is watched until this far behind",
    )
    approach_smoothing: float = Field(
        0.2,
        gt=0,
        le=1,
        description=(
            "ours: weight of each tick's approach speed in its low-pass (0.2 per 0.1 s tick: "
            "a time constant of about 0.5 s against the tracker's velocity noise)"
        ),
    )
    approach_memory_s: float = Field(
        2.0,
        gt=0,
        description=(
            "ours: the turn's timing takes the fastest approach speed of this long (someone "
            "slowing to squeeze past speeds up again at the gap)"
        ),
    )
    follow_range_m: float = Field(
        3.0, gt=0, description="ours: a slower person ahead is followed from this close"
    )
    follow_gain_per_s: float = Field(
        0.8,
        gt=0,
        description="ours: speed given up per metre of gap short of follow_gap_m (1/s)",
    )
    let_pass_clear_m: float = Field(
        0.6,
        ge=0,
        description=(
            "ours: the overtaker is by once their centre is this far ahead of the robot's "
            "(a person's depth and the robot's radius)"
        ),
    )
    walking_again_factor: float = Field(
        2.0,
        ge=1,
        description=(
            "ours: a standing person walks on again when faster than this times "
            "standing_speed_mps (hysteresis on a noisy tracked speed)"
        ),
    )
    hold_back_max_m: float = Field(
        0.05,
        ge=0,
        description="ours: behind a standing person the robot reverses at most this to its hold",
    )
    aisle_mouth_depth_m: float = Field(
        0.3,
        ge=0,
        description=(
            "ours: the robot is still at the aisle's mouth (waits beside it rather than "
            "backing out) this far into the aisle"
        ),
    )
    aisle_busy_margin_m: float = Field(
        0.3,
        ge=0,
        description="ours: people this far beyond an aisle's ends keep it busy for the robot",
    )
    yield_outside_patience_s: float = Field(
        30.0,
        gt=0,
        description=(
            "ours: beside an aisle kept busy only by people standing, the robot takes "
            "another route after this long (or patience_s if longer)"
        ),
    )
    back_out_distance_m: float = Field(
        0.45,
        gt=0,
        description=(
            "ours: when re-routing, the robot backs out to this far outside the aisle's end "
            "(its radius and a margin off the shelf ends)"
        ),
    )
    back_out_tolerance_m: float = Field(
        0.06, gt=0, description="ours: the back-out's target counts as reached this close"
    )
    back_out_corner_margin_m: float = Field(
        0.05,
        ge=0,
        description=(
            "ours: further into the aisle than this past the waiting spot, the robot first "
            "backs straight out (a diagonal would cut the shelf's corner)"
        ),
    )
    blocked_recheck_s: float = Field(
        2.0,
        gt=0,
        description="ours: after giving up, carry on if the aisle has been free this long",
    )
    standing_window_s: float = Field(
        2.0,
        gt=0,
        description=(
            "ours: a slow person stands only if they also moved less than half of "
            "standing_speed_mps x this in this long (a 0.3 m/s walker squeezing past at 0.18 "
            "m/s is walking, not standing: the robot took them for a shopper and looped)"
        ),
    )
    stall_distance_m: float = Field(
        0.1,
        gt=0,
        description=(
            "ours: moving towards its goal (not waiting on purpose), the robot that covers "
            "less than this in patience_s is stuck: it reports blocked (it stalled 1.3 cm "
            "from the wall of a 0.60 m aisle for 63 s, silently)"
        ),
    )
    goal_occupied_gap_m: float = Field(
        0.45,
        ge=0,
        description=(
            "ours: someone standing on the goal (the robot there would touch them) is waited "
            "for this far from their body, Hall's intimate distance"
        ),
    )
    yield_spot_back_m: tuple[float, ...] = Field(
        (0.3, 0.5, 0.8),
        min_length=1,
        description=(
            "ours: waiting spots tried outside an aisle, this far (beyond the robot's "
            "radius) back from its end, nearest first"
        ),
    )
    yield_spot_side_gap_m: float = Field(
        0.15,
        ge=0,
        description=(
            "ours: a waiting spot is beside the aisle's mouth, its footprint this far "
            "outside the aisle's side, out of the way of people leaving"
        ),
    )
    yield_spot_clearance_m: float = Field(
        0.08, ge=0, description="ours: a waiting spot keeps this gap to the map's walls"
    )
    yield_spot_fallback_back_m: float = Field(
        1.0,
        gt=0,
        description="ours: no free spot beside the mouth: wait this far straight back",
    )
    give_way_distance_m: float = Field(
        2.5,
        gt=0,
        description=(
            "ours: a walker still on a line that leaves no room this close (along the aisle), "
            "kept for give_way_steady_line_m, is not going to move over (regular people move "
            "over as soon as the robot steps aside, about 3 m out): the robot gives way"
        ),
    )
    give_way_lateral_m: float = Field(
        0.30,
        gt=0,
        description=(
            "ours: a walker's line (a sidestep under way counted as done) closer than this to "
            "the robot's centre leaves it no room: within 3 cm of the footprint, so even "
            "sideways on (half-depth 0.12 m) they would touch it; regular people squeezing "
            "past keep 0.37 m and more"
        ),
    )
    give_way_steady_line_m: float = Field(
        0.12,
        gt=0,
        description=(
            "ours: a walker given way to has kept their line within this over "
            "standing_window_s (tracking noise is a few cm; one who moved over to the "
            "robot's side is reacting to it and is yielded to in place)"
        ),
    )
    give_way_speed_mps: float = Field(
        0.5,
        gt=0,
        description=(
            "ours: reversing speed when giving way to someone who keeps coming (below the "
            "0.6 m/s cruise, above back_out_speed_mps: they are walking at it)"
        ),
    )
    give_way_time_margin_s: float = Field(
        0.5,
        ge=0,
        description=(
            "ours: back out only if out of the walker's line this long before they reach it "
            "(the tracker's speed error, the base's 0.1-0.15 s lag); else stand at the wall"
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
    base_lag_s: float = Field(
        0.1,
        ge=0,
        le=1,
        description=(
            "ours: how late the base turns as commanded (command latency, velocity loop, jerk "
            "limit; sim/base.py); the heading control stops the turn this much early, and "
            "the lateral control and the braking onto a goal leave room for the distance "
            "covered meanwhile"
        ),
    )
    command_frame_lead_s: float = Field(
        0.07,
        ge=0,
        le=1,
        description=(
            "ours: a body-frame command acts while the base turns on (from the command "
            "latency, 0.02 s, for a 0.1 s tick): it is resolved at the heading this much "
            "ahead, the middle of that window, or a turn while sliding drifts sideways"
        ),
    )


class PerceptionParams(_Params):
    """The robot's sensing (paper Sec. 4.4): which pipeline, and the numbers of each.

    ``level`` picks it: ``"lidar"`` simulates the LiDAR and the wheel odometry and runs the
    real pipeline on them (particle-filter localisation, people tracking from the scan; see
    ``docs/perception.md``); ``"model"`` is the light model of that pipeline's output (truth
    plus noise, a Kalman tracker on noisy detections); ``"ground_truth"`` is perfect sensing.
    The ``lidar_*``, ``odometry_*``, ``mcl_*`` and ``scan_tracker_*`` keys belong to
    ``"lidar"``; the others to ``"model"`` (the pose fusion and jump threshold to both).
    """

    level: Literal["lidar", "model", "ground_truth"] = Field(
        "lidar", description="which perception the simulated robot runs"
    )
    # --- the simulated sensors (level "lidar")
    lidar_beams: int = Field(
        720, ge=16, le=4096, description="ours: beams over 360 degrees (720 = 0.5 degree steps)"
    )
    lidar_range_m: float = Field(30.0, gt=0, description="ours: maximum range (HDL-32E: ~70 m)")
    lidar_range_noise_m: float = Field(
        0.015, ge=0, description="ours: std of a range reading (HDL-32E: < 2 cm)"
    )
    lidar_rate_hz: float = Field(10.0, gt=0, description="paper: 10 Hz")
    lidar_mount_x_m: float = Field(
        0.0, description="ours: LiDAR position ahead of the robot's centre (body frame)"
    )
    lidar_mount_y_m: float = Field(0.0, description="ours: LiDAR position left of the centre")
    lidar_mount_yaw_deg: float = Field(0.0, description="ours: LiDAR yaw relative to the body")
    odometry_translation_noise: float = Field(
        0.02, ge=0, description="ours: std of the odometry's translation error per metre driven"
    )
    odometry_rotation_noise: float = Field(
        0.02, ge=0, description="ours: std of the odometry's heading error per radian turned"
    )
    odometry_drift_rad_per_m: float = Field(
        0.005, ge=0, description="ours: std of the heading error per metre driven"
    )
    odometry_scale_error: float = Field(
        0.01, ge=0, description="ours: std of the wheel-radius (scale) error, drawn per run"
    )
    # --- Monte Carlo localisation (level "lidar")
    mcl_particles: int = Field(
        500, ge=10, le=100000, description="ours: particles while tracking (fixed count)"
    )
    mcl_kld: bool = Field(
        True,
        description="ours: KLD-adaptive particle count between mcl_particles and "
        "mcl_max_particles (False = always mcl_particles)",
    )
    mcl_max_particles: int = Field(
        6000, ge=10, le=100000, description="ours: particle ceiling while the pose is uncertain"
    )
    mcl_kld_error: float = Field(0.05, gt=0, lt=1, description="ours: KLD bound epsilon")
    mcl_kld_bin_m: float = Field(0.1, gt=0, description="ours: KLD histogram bin, x and y")
    mcl_kld_bin_deg: float = Field(10.0, gt=0, description="ours: KLD histogram bin, heading")
    mcl_beams: int = Field(
        60,
        ge=4,
        description="ours: beams of each scan used by the sensor model (evenly subsampled, "
        "as ROS AMCL's max_beams = 60; neighbouring beams are not independent, so more add "
        "time, not accuracy: 90 beams gave 0.63 cm RMS, 60 beams 0.68 cm)",
    )
    mcl_sigma_hit_m: float = Field(
        0.05, gt=0, description="ours: std of the end-point model around mapped obstacles"
    )
    mcl_z_hit: float = Field(
        0.85, gt=0, le=1, description="ours: share of returns the map explains (rest: random)"
    )
    mcl_beam_weight: float = Field(
        0.3,
        gt=0,
        le=1,
        description="ours: exponent on each beam's likelihood (beams are correlated; 1 = "
        "independent, over-confident)",
    )
    mcl_alpha_translation: float = Field(
        0.1, ge=0, description="ours: motion-model translation noise per metre driven"
    )
    mcl_alpha_rotation: float = Field(
        0.1, ge=0, description="ours: motion-model rotation noise per radian turned"
    )
    mcl_alpha_rotation_per_m: float = Field(
        0.02, ge=0, description="ours: motion-model rotation noise (rad) per metre driven"
    )
    mcl_min_noise_m: float = Field(
        0.002, ge=0, description="ours: motion-model translation noise floor per update"
    )
    mcl_min_noise_deg: float = Field(
        0.1, ge=0, description="ours: motion-model rotation noise floor per update"
    )
    mcl_resample_threshold: float = Field(
        0.5, gt=0, le=1, description="ours: resample when the effective sample size falls below"
    )
    mcl_global_candidates: int = Field(
        40000,
        ge=100,
        description="ours: random poses scored per (re)initialisation over the free space",
    )
    mcl_lost_fit: float = Field(
        0.45,
        gt=0,
        lt=1,
        description="ours: lost when fewer than this share of the beams fit the map at the "
        "estimate, for mcl_lost_after_s",
    )
    mcl_lost_after_s: float = Field(
        1.0, gt=0, description="ours: how long a bad fit lasts before a global re-localisation"
    )
    mcl_field_resolution_m: float = Field(
        0.02, gt=0, le=0.1, description="ours: resolution of the likelihood field"
    )
    # --- people tracking from the scan (level "lidar")
    scan_background_m: float = Field(
        0.12,
        gt=0,
        description="ours: a return this close to the map is background (grows with range)",
    )
    scan_background_per_m: float = Field(
        0.015,
        ge=0,
        description="ours: background margin added per metre of range (heading error x range)",
    )
    scan_cluster_gap_m: float = Field(
        0.15, gt=0, description="ours: neighbouring returns closer than this join a cluster"
    )
    scan_person_min_width_m: float = Field(
        0.08, gt=0, description="ours: narrowest cluster taken for a person"
    )
    scan_person_max_width_m: float = Field(
        0.75, gt=0, description="ours: widest cluster taken for a person (shoulders + arms)"
    )
    scan_person_min_points: int = Field(
        3, ge=1, description="ours: fewest returns of a person cluster (within 10 m)"
    )
    scan_person_breadth_m: float = Field(
        0.45, gt=0, description="ours: body model of the centre correction: shoulder breadth"
    )
    scan_person_depth_m: float = Field(
        0.25, gt=0, description="ours: body model of the centre correction: chest depth"
    )
    scan_tracker_measurement_std_m: float = Field(
        0.025,
        gt=0,
        description=(
            "ours: std of a person's centre from one scan (a ray-cast body at 1.5-4 m, beside "
            "a shelf too: 1-1.5 cm mean error). With the filter's 2.5 m/s^2 it sets how fast "
            "the velocity follows a manoeuvre: at 3 cm (before the cut-off body fix) 1.6 m/s "
            "walkers under the pessimistic profile read up to 0.106 m/s RMS; 2 cm followed "
            "noise: late (0.3 s) scans predicted a walker into the robot's lane"
        ),
    )
    scan_tracker_accel_noise_mps2: float = Field(
        2.5,
        gt=0,
        description="ours: constant-velocity filter process noise (a shopper's sidestep; "
        "1.0 lagged it: 0.12 m/s velocity RMS over crossings instead of 0.10)",
    )
    scan_tracker_gate: float = Field(
        11.8, gt=0, description="ours: Mahalanobis gate (chi-square, 2 dof; 11.8 = 99.7%)"
    )
    scan_tracker_max_gate_m: float = Field(
        1.0, gt=0, description="ours: never associate further than this"
    )
    scan_tracker_min_gate_m: float = Field(
        0.3, ge=0, description="ours: always associable this close, whatever the covariance"
    )
    scan_tracker_confirm_hits: int = Field(
        3, ge=1, description="ours: detections before a track is reported"
    )
    scan_tracker_max_coast_s: float = Field(
        1.5,
        gt=0,
        description="ours: a confirmed track survives this long unseen (a 1 s occlusion)",
    )
    scan_tracker_tentative_coast_s: float = Field(
        0.25, gt=0, description="ours: an unconfirmed track dies after this long unseen"
    )
    # --- the light model (level "model")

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

    horizon_s: float = Field(
        2.0,
        gt=0,
        description=(
            "the commanded motion is checked this far ahead (Nav2 collision monitor: a 2 s "
            "approach horizon); never shorter than the time to stop from the current speed"
        ),
    )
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
    tracking_margin_m: float = Field(
        0.03,
        ge=0,
        description=(
            "added to every person's contact margin: the tracker's position error (1.2-1.9 cm "
            "RMS over crossings: 3 cm is about two of them; scan_tracker_measurement_std_m is "
            "2.5 cm)"
        ),
    )
    sensor_age_s: float = Field(
        0.0,
        ge=0,
        le=1,
        description=(
            "how old the range readings and tracks are when the layer reads them (a lab "
            "measures it; the [sensors] profile sets it); the layer brakes that much sooner"
        ),
    )


class RobotParams(_Params):
    """All robot-side parameters, as a protocol's ``[robot]`` table gives them."""

    body: RobotBodyParams = RobotBodyParams()
    planner: PlannerParams = PlannerParams()
    navigator: NavigatorParams = NavigatorParams()
    perception: PerceptionParams = PerceptionParams()
    safety: SafetyParams = SafetyParams()

    @model_validator(mode="after")
    def _drive_speeds_within_the_body(self) -> RobotParams:
        """A speed the robot is told to drive at that its base cannot reach is refused: it is
        a typo (0.8 written 80) the navigator would otherwise cap unseen, so a study's "fast"
        level would quietly run at the base's limit."""
        limit_mps = self.body.max_linear_speed_mps
        for section, name in DRIVE_SPEEDS:
            value_mps = getattr(getattr(self, section), name)
            if value_mps > limit_mps:
                raise ValueError(
                    f"{section}.{name} = {value_mps:g} m/s is above the base's "
                    f"body.max_linear_speed_mps = {limit_mps:g} m/s"
                )
        return self


# The speeds the robot is commanded to drive at (not thresholds on people's speeds), each at
# most the base's top speed.
DRIVE_SPEEDS: tuple[tuple[str, str], ...] = (
    ("planner", "cruise_speed_mps"),
    ("planner", "slide_speed_mps"),
    ("planner", "step_slowdown_speed_mps"),
    ("planner", "step_speed_mps"),
    ("planner", "corner_speed_mps"),
    ("planner", "let_pass_speed_mps"),
    ("planner", "back_out_speed_mps"),
    ("planner", "give_way_speed_mps"),
    ("navigator", "max_lateral_speed_mps"),
)

"""Sensor faults to inject in a simulated task, to rehearse the paper's "sensor issues".

The paper removed 2 of 25 participants because "sensor issues [prevented] the robot to exhibit
a correct behaviour" (Sec. 5.2.1) and warns of "the delay of detection and loss of perception
of oncoming person" (Sec. 7.2). These faults reproduce such runs so that the study app's
condition checker can be tested on them. A fault's start is either a time from the start of
the task or the moment the robot-person distance first falls under a threshold.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field


class SensorFaults(BaseModel):
    """Faults of one task. All zero (the default) means healthy sensors.

    Examples
    --------
    >>> SensorFaults(tracking_dropout_s=2.0).any
    True
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    tracking_dropout_s: float = Field(
        0.0, ge=0, description="the people tracker gets no detection for this long"
    )
    tracking_dropout_start_s: float | None = Field(
        None, ge=0, description="when the dropout starts (s from task start)"
    )
    tracking_dropout_at_distance_m: float = Field(
        3.2, gt=0, description="else: when the robot-person distance first falls under this"
    )
    tracking_delay_s: float = Field(
        0.0, ge=0, le=2.0, description="detections arrive this late (a slow tracker)"
    )
    tracking_noise_scale: float = Field(
        1.0, ge=0, description="multiplies the detection noise (a noisy tracker)"
    )
    localisation_jump_m: float = Field(
        0.0, ge=0, description="the localisation estimate jumps sideways by this much"
    )
    localisation_jump_start_s: float | None = Field(
        None, ge=0, description="when it jumps (s from task start)"
    )
    localisation_jump_at_distance_m: float = Field(
        3.0, gt=0, description="else: when the robot-person distance first falls under this"
    )
    localisation_jump_duration_s: float = Field(
        2.0, gt=0, description="how long until the localisation recovers"
    )
    localisation_jump_direction: Literal["centre", "wall"] = Field(
        "centre",
        description=(
            "the estimate jumps towards the aisle's centre (the robot then corrects towards "
            "the wall) or towards the wall (the robot drifts towards the person)"
        ),
    )

    # --- faults of the simulated LiDAR and odometry (perception level "lidar")
    beam_dropout_probability: float = Field(
        0.0, ge=0, le=1, description="each LiDAR beam returns nothing with this probability"
    )
    scan_delay_s: float = Field(
        0.0, ge=0, le=2.0, description="scans reach the pipeline this late (a slow driver)"
    )
    scan_frozen_s: float = Field(
        0.0, ge=0, description="the LiDAR repeats its last scan (same stamp) for this long"
    )
    odometry_slip_m: float = Field(
        0.0,
        ge=0,
        description="the wheels slip: the odometry reports this much sideways motion that did "
        "not happen, over 0.5 s",
    )
    occlusion_s: float = Field(
        0.0,
        ge=0,
        description="another shopper (seen by the LiDAR only) stands between the robot and "
        "the person for this long, hiding them",
    )
    sensor_fault_at_distance_m: float = Field(
        4.5,
        gt=0,
        description="the frozen scan, the slip and the occlusion start when the robot-person "
        "distance first falls under this",
    )

    @property
    def any(self) -> bool:
        """True when at least one fault is set."""
        return (
            self.tracking_dropout_s > 0
            or self.tracking_delay_s > 0
            or self.tracking_noise_scale != 1.0
            or self.localisation_jump_m > 0
            or self.lidar_faults
        )

    @property
    def lidar_faults(self) -> bool:
        """True when a fault of the simulated LiDAR or odometry is set."""
        return (
            self.beam_dropout_probability > 0
            or self.scan_delay_s > 0
            or self.scan_frozen_s > 0
            or self.odometry_slip_m > 0
            or self.occlusion_s > 0
        )


# KIND -> (field, default level, what the level means) of ``--sensor-fault KIND[:LEVEL]``.
SENSOR_FAULT_KINDS: dict[str, tuple[str, float, str]] = {
    "dropout": ("beam_dropout_probability", 0.3, "share of LiDAR beams lost (0-1)"),
    "delay": ("scan_delay_s", 0.3, "seconds each scan arrives late"),
    "frozen": ("scan_frozen_s", 2.0, "seconds the LiDAR repeats its last scan"),
    "slip": ("odometry_slip_m", 0.3, "metres of sideways wheel slip the odometry reports"),
    "occlusion": ("occlusion_s", 1.0, "seconds the person is hidden behind another shopper"),
    "tracking-dropout": ("tracking_dropout_s", 2.0, "seconds the tracker gets no detection"),
    "localisation-jump": ("localisation_jump_m", 0.3, "metres the pose estimate jumps"),
}


def parse_sensor_faults(specs: list[str] | tuple[str, ...]) -> SensorFaults | None:
    """``["frozen:2", "dropout"]`` -> :class:`SensorFaults` (``None`` for an empty list).

    Raises
    ------
    ValueError
        An unknown kind, a level that is not a number, or one out of range; the message
        names the offending spec and lists the kinds.
    """
    values: dict[str, float] = {}
    for spec in specs:
        kind, _, level_text = spec.strip().partition(":")
        kind = kind.strip().lower()
        if kind not in SENSOR_FAULT_KINDS:
            known = ", ".join(SENSOR_FAULT_KINDS)
            raise ValueError(f"unknown sensor fault {spec!r}; kinds: {known}")
        name, default, _ = SENSOR_FAULT_KINDS[kind]
        if level_text.strip():
            try:
                level = float(level_text)
            except ValueError:
                raise ValueError(
                    f"sensor fault {spec!r}: level {level_text!r} is not a number"
                ) from None
        else:
            level = default
        values[name] = level
    if not values:
        return None
    from pydantic import ValidationError

    try:
        return SensorFaults(**values)
    except ValidationError as exc:
        problems = "; ".join(
            f"{_kind_of(str(e['loc'][0]))}: {e['msg']}" for e in exc.errors(include_url=False)
        )
        raise ValueError(f"sensor fault out of range: {problems}") from None


def _kind_of(field_name: str) -> str:
    for kind, (name, _, _) in SENSOR_FAULT_KINDS.items():
        if name == field_name:
            return kind
    return field_name

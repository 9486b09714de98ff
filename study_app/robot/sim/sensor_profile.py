"""How honest the simulated sensors and base are: a scenario's ``[sensors]`` table.

``profile = "nominal"`` (the default) is the simulation as it was: exact bottom range
finders, the base's 20 ms latency, the perception's own localisation error.
``profile = "pessimistic"`` is a robot that does not flatter the controller (issue 21):

==========================  =========  ===================================================
key                         value      meaning
==========================  =========  ===================================================
``range_noise_m``           0.01       std of a bottom range finder's gap
``range_age_s``             0.1        the readings are this old when the controller reads
``range_dropout``           0.0        chance a reading is missing in a tick
``base_latency_s``          0.15       command to motors (``BaseParams.latency_s``)
``localisation_error_m``    0.03       std of an extra AR(1) error on the pose estimate
``braking_decel_mps2``      (body's)   the base's braking (``body.max_linear_accel_mps2``)
==========================  =========  ===================================================

Any key given on its own overrides the profile's value. The robot is told what a lab would
measure on its robot: the base's extra latency is added to ``navigator.base_lag_s`` (its
heading and lateral control stop early by it, the safety layer brakes for it) and the range
finders' age to ``safety.sensor_age_s``; the error itself stays unknown to it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from study_app.robot.params import RobotParams
from study_app.robot.sim.base import BaseParams
from study_app.robot.sim.range_finders import RangeFinderParams

NOMINAL_BASE_LATENCY_S = BaseParams().latency_s

_PROFILES: dict[str, dict[str, float]] = {
    "nominal": {},
    "pessimistic": {
        "range_noise_m": 0.01,
        "range_age_s": 0.1,
        "base_latency_s": 0.15,
        "localisation_error_m": 0.03,
    },
}


class SensorProfile(BaseModel):
    """The ``[sensors]`` table: a profile and any single value over it."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    profile: Literal["nominal", "pessimistic"] = Field(
        "nominal", description="'nominal': as simulated so far; 'pessimistic': see the module"
    )
    range_noise_m: float | None = Field(None, ge=0, le=0.1)
    range_age_s: float | None = Field(None, ge=0, le=1.0)
    range_dropout: float | None = Field(None, ge=0, lt=1)
    base_latency_s: float | None = Field(None, ge=0, le=0.5)
    localisation_error_m: float | None = Field(None, ge=0, le=0.3)
    braking_decel_mps2: float | None = Field(None, gt=0, le=5.0)

    def value(self, key: str) -> float | None:
        given = getattr(self, key)
        return given if given is not None else _PROFILES[self.profile].get(key)


@dataclass(frozen=True)
class HonestSetup:
    """What a sensor profile sets: the robot's parameters, the base, the range finders and
    the extra localisation error (0: none)."""

    params: RobotParams
    base: BaseParams
    range_finders: RangeFinderParams
    localisation_error_m: float


def apply_sensor_profile(
    profile: SensorProfile | None, *, params: RobotParams, base: BaseParams
) -> HonestSetup:
    """The simulation set up for ``profile`` (``None``: unchanged)."""
    if profile is None:
        return HonestSetup(params, base, RangeFinderParams(), 0.0)
    v = profile.value
    latency = v("base_latency_s")
    if latency is not None:
        extra = latency - base.latency_s
        base = base.model_copy(update={"latency_s": latency})
        nav = params.navigator
        lag = min(1.0, max(0.0, nav.base_lag_s + extra))
        params = params.model_copy(update={"navigator": nav.model_copy(update={"base_lag_s": lag})})
    braking = v("braking_decel_mps2")
    if braking is not None:
        body = params.body.model_copy(update={"max_linear_accel_mps2": braking})
        params = params.model_copy(update={"body": body})
    age = v("range_age_s") or 0.0
    if age:
        safety = params.safety.model_copy(update={"sensor_age_s": age})
        params = params.model_copy(update={"safety": safety})
    finders = RangeFinderParams(
        noise_m=v("range_noise_m") or 0.0, age_s=age, dropout=v("range_dropout") or 0.0
    )
    return HonestSetup(params, base, finders, v("localisation_error_m") or 0.0)

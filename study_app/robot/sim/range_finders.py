"""The bottom range finders as a real robot has them: noisy, late, sometimes silent.

The simulator knows the exact gap from the footprint to the nearest wall point and to each
person's body; the robot's bottom range finders (they set the wall lane and the contact
guard) do not. :class:`SimulatedRangeFinders` turns the exact readings of each tick into
what the controller gets:

- **noise**: each gap with Gaussian noise of ``noise_m`` (std; a short-range IR/ultrasonic
  finder: about 1 cm);
- **age**: the controller gets the readings of ``age_s`` ago (filtering and the bus; rounded
  to whole ticks), taken relative to where the robot was then;
- **dropout**: each reading is missing from a tick with probability ``dropout``.

Deterministic for its generator. With all three at 0 (the default) the readings are exact,
as before.
"""

from __future__ import annotations

from collections import deque

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from study_app.robot.navigator import Contact


class RangeFinderParams(BaseModel):
    """How far the simulated bottom range finders depart from exact readings (all ours)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    noise_m: float = Field(0.0, ge=0, le=0.1, description="std of a reading's gap")
    age_s: float = Field(0.0, ge=0, le=1.0, description="how old a reading is when read")
    dropout: float = Field(0.0, ge=0, lt=1, description="chance a reading is missing")


class SimulatedRangeFinders:
    """Exact gaps in, the readings the controller gets out (one call per tick)."""

    def __init__(self, *, params: RangeFinderParams, dt_s: float, rng: np.random.Generator):
        if dt_s <= 0:
            raise ValueError(f"dt_s must be positive, got {dt_s}")
        self.params = params
        self._lag_ticks = round(params.age_s / dt_s)
        self._rng = rng
        self._history: deque[tuple[Contact, ...]] = deque(maxlen=self._lag_ticks + 1)

    @property
    def exact(self) -> bool:
        p = self.params
        return p.noise_m == 0.0 and p.age_s == 0.0 and p.dropout == 0.0

    def read(self, exact: tuple[Contact, ...]) -> tuple[Contact, ...]:
        """This tick's readings from this tick's exact gaps."""
        if self.exact:
            return exact
        self._history.append(exact)
        aged = self._history[0]  # the oldest kept: age_s ago (or the first tick's)
        p = self.params
        out: list[Contact] = []
        for contact in aged:
            if p.dropout > 0.0 and float(self._rng.random()) < p.dropout:
                continue
            noise = float(self._rng.normal(0.0, p.noise_m)) if p.noise_m > 0.0 else 0.0
            out.append(
                Contact(contact.clearance_m + noise, contact.direction_x, contact.direction_y)
            )
        return tuple(out)

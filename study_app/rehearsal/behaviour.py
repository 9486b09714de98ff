"""How simulated participants walk, and which of their tasks suffer sensor faults.

Walking speeds are drawn around a shopper's pace (free walking is about 1.34 m/s, SD 0.26;
slower in a shop - docs/paper.md §10) and kept to the 0.8-1.6 m/s the pedestrian model is built for.
Sides are drawn left/right; a few participants walk on the robot's side and make it wait, as
some of the paper's participants did (Sec. 6.1).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

SHOP_SPEED_MEAN_MPS = 1.1  # ours: a little under free walking, people look at shelves
SHOP_SPEED_SD_MPS = 0.2
SPEED_RANGE_MPS = (0.8, 1.6)

# A fault bad enough that the robot cannot show its condition: the tracker loses the person
# for 2.5 s just as the step would start (the paper: "loss of perception of oncoming person").
SPOILING_FAULT: dict[str, Any] = {
    "tracking_dropout_s": 2.5,
    "tracking_dropout_at_distance_m": 4.5,
}


@dataclass(frozen=True)
class WalkingHabits:
    """One simulated participant's way of walking, the same over their sessions."""

    speed_mps: float
    same_side_probability: float

    def pedestrian_for_task(self, rng: np.random.Generator) -> dict[str, Any]:
        """`PedestrianSpec` fields for one crossing (speed varies a little from task to task)."""
        speed = float(np.clip(self.speed_mps + rng.normal(0.0, 0.05), *SPEED_RANGE_MPS))
        if rng.random() < self.same_side_probability:
            side = "same"
        else:
            side = "left" if rng.random() < 0.5 else "right"
        return {"speed_mps": round(speed, 3), "side": side}


def draw_habits(rng: np.random.Generator, *, same_side_probability: float) -> WalkingHabits:
    """A new participant's walking habits."""
    if not 0 <= same_side_probability <= 1:
        raise ValueError(f"same_side_probability must be in [0, 1], got {same_side_probability}")
    speed = float(np.clip(rng.normal(SHOP_SPEED_MEAN_MPS, SHOP_SPEED_SD_MPS), *SPEED_RANGE_MPS))
    return WalkingHabits(speed_mps=speed, same_side_probability=same_side_probability)


def draw_demographics(rng: np.random.Generator) -> tuple[int, str]:
    """Age and gender, like the paper's sample (M = 29.7, SD = 12.1 years; 13 of 23 female)."""
    age = int(np.clip(round(rng.normal(29.7, 12.1)), 18, 75))
    gender = "female" if rng.random() < 13 / 23 else "male"
    return age, gender


def faulty_participants(
    rng: np.random.Generator, *, n_participants: int, fault_rate: float
) -> set[int]:
    """Enrolment indices of the participants whose sensors fail in one of their tasks."""
    if not 0 <= fault_rate <= 1:
        raise ValueError(f"sensor fault rate must be in [0, 1], got {fault_rate}")
    return {index for index in range(n_participants) if rng.random() < fault_rate}

"""The planner: the paper's step-slide-rotate crossing and the multi-person policy around it.

- ``step_slide_rotate.py`` - the paper's algorithm (Sec. 4.2-4.3): free navigation, the step,
  the slide-rotate, the return; :class:`StepSlideRotatePlanner` is the planner to use;
- ``crowd.py`` - what the paper does not cover: no room to cross, standing people, several
  people, overtakers, people ahead (issue 9);
- ``lanes.py`` - aisles seen in the direction of travel and the people sorted in them;
- ``phases.py`` - the phases, the rotation state and the :class:`Plan`;
- ``state.py`` - the state both halves read and change, and the phase bookkeeping.
"""

from study_app.robot.planner.lanes import LaneFrame, LanePerson, LaneScan
from study_app.robot.planner.phases import (
    AVOIDANCE_PHASES,
    HOLD_PHASES,
    UNWIND_PHASES,
    Phase,
    Plan,
    RotationState,
)
from study_app.robot.planner.state import Router
from study_app.robot.planner.step_slide_rotate import (
    StepSlideRotatePlanner,
    crossing_time_s,
    turn_duration_s,
)

__all__ = [
    "AVOIDANCE_PHASES",
    "HOLD_PHASES",
    "UNWIND_PHASES",
    "LaneFrame",
    "LanePerson",
    "LaneScan",
    "Phase",
    "Plan",
    "RotationState",
    "Router",
    "StepSlideRotatePlanner",
    "crossing_time_s",
    "turn_duration_s",
]

"""Running study sessions: one state machine behind the JSON API, the dashboard and the robot.

- ``steps``: the table of steps (one name per step) the routes, forms and big button use;
- ``machine``: the pure function from a session's stored facts to its allowed steps;
- ``facts``: reading those facts (and shared lookups) from the database;
- ``runner``: the steps themselves, run in a worker thread under the robot lock;
- ``events``: what robot events do, and resuming sessions after a restart (the callbacks the
  app's lifespan hands to the `RobotLink`).
"""

from study_app.services.sessions.errors import NotFoundError, StepRefusedError
from study_app.services.sessions.machine import Allowed, NextStep, Plan, SessionFacts, plan
from study_app.services.sessions.steps import STEPS, Step, StepName, step_named

__all__ = [
    "STEPS",
    "Allowed",
    "NextStep",
    "NotFoundError",
    "Plan",
    "SessionFacts",
    "Step",
    "StepName",
    "StepRefusedError",
    "plan",
    "step_named",
]

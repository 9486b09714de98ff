"""A commanded task's simulation inputs: the ``start_task`` fields ``pedestrian`` and ``faults``.

The app sends them as JSON objects (docs/robot-protocol.md, ``start_task``); only a simulation
reads them, so they are validated here, on the simulator's side of `RobotBackend`, into the
simulator's own types - a bad field is a `ValueError` naming it, before anything starts.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from pydantic import BaseModel, ValidationError

from study_app.robot.perception import SensorFaults
from study_app.robot.sim.pedestrian import PedestrianSpec


def _validated(name: str, model: type[BaseModel], data: Mapping[str, Any]) -> Any:
    try:
        return model.model_validate(dict(data))
    except ValidationError as exc:
        problems = "; ".join(
            f"'{'.'.join(str(p) for p in e['loc'])}' {e['msg']}"
            for e in exc.errors(include_url=False)
        )
        raise ValueError(f"{name}: {problems}") from None


def simulation_inputs(
    pedestrian: Mapping[str, Any] | None, faults: Mapping[str, Any] | None
) -> tuple[PedestrianSpec, SensorFaults | None]:
    """The simulated person (the default walker when the task names none) and sensor faults."""
    person: PedestrianSpec = _validated("pedestrian", PedestrianSpec, pedestrian or {})
    injected: SensorFaults | None = (
        None if faults is None else _validated("faults", SensorFaults, faults)
    )
    return person, injected

"""The seam between the robot controller and the robot it drives.

`CommandController` (``study_app.robot.link.command_controller``) turns the app's commands into
calls on a `RobotBackend` and reads back one telemetry sample per 10 Hz tick. Two
implementations stand behind it: the store simulator (``sim.simulator.StoreSimulation``) and a
bridge to a real robot (the ROS 2 adapter). The Protocol holds exactly the members the
controller uses, nothing more, and names nothing of the simulator: a task's simulated person
and sensor faults come as the JSON objects the app sent, and only a simulation reads them.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

from study_app.robot.types import Condition, Pose, TelemetrySample


@runtime_checkable
class RobotBackend(Protocol):
    """A robot the controller can command, one tick at a time."""

    @property
    def robot_pose(self) -> Pose:
        """Where the robot is (map frame, m and rad): the truth in simulation, the estimate on
        a real robot."""
        ...

    @property
    def busy(self) -> bool:
        """A navigation goal or a task is running."""
        ...

    @property
    def task_done(self) -> bool:
        """The last task has ended (False while one runs or before the first)."""
        ...

    def set_condition(self, condition: Condition) -> None:
        """Use this condition (a label and parameter overrides) from now on; ``ValueError``
        naming the parameters when the robot cannot take them."""
        ...

    def go_to(self, place_name: str) -> None:
        """Free navigation to a named place of the map."""
        ...

    def start_commanded_task(
        self,
        *,
        aisle: str,
        pedestrian: Mapping[str, Any] | None,
        faults: Mapping[str, Any] | None,
    ) -> None:
        """Drive from the top to the bottom of ``aisle``, meeting whoever comes.

        ``pedestrian`` and ``faults`` (the ``start_task`` fields, JSON objects or null)
        describe the simulated person and sensor faults: a simulation validates them
        (`ValueError` naming the bad field, nothing started); a real robot ignores them (its
        people are real).
        """
        ...

    def stop(self) -> None:
        """Stop where the robot is: drop the goal and end the running task."""
        ...

    def step(self) -> TelemetrySample:
        """Advance one control tick (1 / rate_hz s) and return its telemetry sample."""
        ...

    def task_samples(self) -> list[TelemetrySample]:
        """Telemetry of the current or last task (empty before the first)."""
        ...

"""The seam between the robot controller and the robot it drives.

`SimulatedController` (``study_app.robot.sim.controller``) turns the app's commands into calls on
a `RobotBackend` and reads back one telemetry sample per 10 Hz tick. Two implementations stand
behind it: the store simulator (``sim.simulator.StoreSimulation``) and a bridge to a real robot
(the ROS 2 adapter). The Protocol holds exactly the members the controller uses, nothing more.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, runtime_checkable

from study_app.robot.types import Condition, Pose, TelemetrySample

if TYPE_CHECKING:
    from study_app.robot.perception.faults import SensorFaults
    from study_app.robot.sim.pedestrian import PedestrianSpec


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
        """Use this 2 x 2 cell (rotation, slide) from now on."""
        ...

    def go_to(self, place_name: str) -> None:
        """Free navigation to a named place of the map."""
        ...

    def start_task(
        self,
        *,
        aisle: str,
        pedestrian: PedestrianSpec,
        faults: SensorFaults | None = None,
    ) -> None:
        """Drive from the top to the bottom of ``aisle``, meeting whoever comes.

        ``pedestrian`` and ``faults`` describe the simulated person and sensor faults; a real
        robot ignores them (its people are real).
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

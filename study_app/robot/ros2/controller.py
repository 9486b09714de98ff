"""`Ros2Controller`: the protocol's controller driving a `Ros2Backend`.

It is the `CommandController` of the WebSocket link (same commands, events, replay), with
the two things a ROS robot adds: a goal that is any pose of the map (``/goal_pose``, RViz's
"2D Goal Pose") and a pose set by hand (``/initialpose``). No ROS import here either.
"""

from __future__ import annotations

from collections.abc import Callable

from study_app.robot.link.command_controller import CommandController, ControllerConfig
from study_app.robot.ros2.backend import Ros2Backend
from study_app.robot.types import Condition, Pose


class Ros2Controller(CommandController):
    """The protocol's controller on a ROS 2 robot."""

    def __init__(
        self,
        *,
        backend: Ros2Backend,
        config: ControllerConfig | None = None,
        clock: Callable[[], float] | None = None,
    ) -> None:
        super().__init__(
            backend=backend,
            world=backend.world,
            params=backend.params,
            kind="ros2",
            config=config or ControllerConfig(realtime=True),
            clock=clock,
        )
        self.backend = backend

    @property
    def condition(self) -> Condition | None:
        return self._condition

    def go_to_pose(self, goal: Pose) -> None:
        """Drive to ``goal`` (map frame); ``ValueError`` while busy. ``arrived`` follows with
        ``place`` null unless the goal is a named place."""
        self._refuse_if_busy()
        self.backend.go_to_pose(goal)
        self._activity = "going_to"
        self._goal_place = next(
            (
                n
                for n in self.world.place_names
                if self.world.place(n).pose.distance_to(goal) < 0.05
            ),
            None,
        )
        self._place = None
        self._activity_started_s = None
        self._wake.set()

    def set_pose(self, pose: Pose) -> None:
        """Re-localise (``/initialpose``); ``ValueError`` while busy."""
        self._refuse_if_busy()
        self.backend.set_pose(pose)
        self._place = self._place_here()

"""The robot the app commands: `make_robot_client` picks a transport.

The transports live one per module in ``link.transports``: `InProcessRobot` (the simulated
store robot inside the app's event loop) and `RemoteRobot` (``study-app robot`` or a lab's real
robot over a WebSocket, ``docs/robot-protocol.md``). Both implement
`study_app.robot.link.interface.RobotClient`; their names are importable from here too.
"""

from __future__ import annotations

from study_app.robot.link.interface import RobotClient
from study_app.robot.link.transports import (
    CommandRefusedError,
    InProcessRobot,
    RemoteRobot,
    RemoteTiming,
    check_configure_ack,
)
from study_app.robot.params import RobotParams
from study_app.robot.world import World

__all__ = [
    "CommandRefusedError",
    "InProcessRobot",
    "RemoteRobot",
    "RemoteTiming",
    "check_configure_ack",
    "make_robot_client",
]


def make_robot_client(
    *,
    robot_url: str | None,
    world: World,
    params: RobotParams,
    realtime: bool = True,
    seed: int = 0,
    timing: RemoteTiming | None = None,
    token: str | None = None,
) -> RobotClient:
    """The robot the app should use: `RemoteRobot` at ``robot_url`` if one is set, else the
    in-process simulated robot in ``world`` with ``params``."""
    if robot_url:
        return RemoteRobot(robot_url, timing=timing, token=token)
    return InProcessRobot(world=world, params=params, realtime=realtime, seed=seed)

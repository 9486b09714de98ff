"""The transports of the robot link, one module each (as httpx's ``_transports``).

Both implement `study_app.robot.link.interface.RobotClient`:

- `in_process.InProcessRobot`: the simulated store robot inside the app's event loop;
- `websocket.RemoteRobot`: ``study-app robot`` or a lab's real robot over a WebSocket.

``common`` holds what both share. ``link.client.make_robot_client`` picks one.
"""

from study_app.robot.link.transports.common import CommandRefusedError, check_configure_ack
from study_app.robot.link.transports.in_process import InProcessRobot
from study_app.robot.link.transports.websocket import RemoteRobot, RemoteTiming

__all__ = [
    "CommandRefusedError",
    "InProcessRobot",
    "RemoteRobot",
    "RemoteTiming",
    "check_configure_ack",
]

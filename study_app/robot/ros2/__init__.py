"""The robot on ROS 2: our controller as a ROS 2 node, the store simulator as a ROS 2 base.

Only the modules whose names end in ``_node`` (and ``conversions``' message builders) import
ROS; everything else here is plain Python and tested without it. The ROS 2 wheels come with
the ``ros2`` extra (``pip install -e '.[ros2]'``, docs/ros2.md); :func:`require_ros2` is the
one guard the command line calls before touching them.
"""

from __future__ import annotations

INSTALL_HINT = "pip install -e '.[ros2]'"


class Ros2UnavailableError(RuntimeError):
    """rclpy (or a message package) cannot be imported."""


def require_ros2() -> None:
    """Raise `Ros2UnavailableError` naming the install command when the ROS 2 wheels are missing."""
    try:
        import geometry_msgs.msg  # noqa: F401
        import nav_msgs.msg  # noqa: F401
        import rclpy  # noqa: F401
        import sensor_msgs.msg  # noqa: F401
        import std_msgs.msg  # noqa: F401
        import visualization_msgs.msg  # noqa: F401
    except ImportError as exc:
        raise Ros2UnavailableError(
            f"ROS 2 is not installed in this environment ({exc}); install the extra with "
            f"`{INSTALL_HINT}` (docs/ros2.md)"
        ) from exc

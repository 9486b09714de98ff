"""Where the laser sits on the robot, from TF (issue 20).

A lab's robot publishes its sensor mounts on ``/tf_static`` (robot_state_publisher from its
URDF): ``base_frame -> laser_frame``. Where ``tf2_ros`` is importable (a lab's ROS install;
the wheels the project installs have none) the node reads the mount from there at start-up
and the ``laser_x_m``/``laser_y_m``/``laser_yaw_rad`` parameters are only the fallback. The
preflight check (``preflight.py``) still compares the scan with the map before the first
drive, whichever source the mount came from.

A 2D scan is taken in the laser's own plane: a laser tilted or mounted upside down (roll 180
degrees, which mirrors the scan) does not scan the base's plane, and is refused here with
the reason rather than silently misread.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

from study_app.robot.types import Pose

# Ours: a laser more than this off level is not scanning the floor plane the map is in.
MAX_TILT_DEG = 5.0


def mount_from_transform(
    x_m: float, y_m: float, qx: float, qy: float, qz: float, qw: float
) -> Pose:
    """The planar mount (x, y, yaw) of a base -> laser transform; ``ValueError`` for a laser
    that is tilted or upside down."""
    norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if not math.isfinite(norm) or norm < 1e-9:
        raise ValueError("the base -> laser transform has no valid rotation (zero quaternion)")
    qx, qy, qz, qw = qx / norm, qy / norm, qz / norm, qw / norm
    # the laser's z axis in the base frame: (0, 0, 1) when it is level and upright
    z_up = 1.0 - 2.0 * (qx * qx + qy * qy)
    tilt_deg = math.degrees(math.acos(max(-1.0, min(1.0, z_up))))
    if tilt_deg > 90.0:
        raise ValueError(
            f"the laser is mounted upside down ({tilt_deg:.0f} degrees from upright): its scan "
            "is mirrored; mount it upright or give a frame that is (a mirrored scan is not "
            "supported)"
        )
    if tilt_deg > MAX_TILT_DEG:
        raise ValueError(
            f"the laser is tilted {tilt_deg:.1f} degrees from level: a 2D scan from it is not "
            f"in the map's plane (at most {MAX_TILT_DEG:.0f} degrees)"
        )
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return Pose(float(x_m), float(y_m), yaw)


def read_mount_from_tf(
    node: Any,
    *,
    base_frame: str,
    laser_frame: str,
    timeout_s: float,
    log: Callable[[str], object],
) -> Pose | None:
    """The laser's mount from TF, spinning ``node`` until it is known or ``timeout_s`` is
    over; None when ``tf2_ros`` is not importable or no transform came (``log`` says which).
    ``ValueError`` for a transform the node cannot use (``mount_from_transform``)."""
    try:
        import tf2_ros  # type: ignore[import-not-found, unused-ignore]
    except ImportError:
        log("tf2_ros is not importable: the laser mount comes from the laser_* parameters")
        return None
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.time import Time

    buffer = tf2_ros.Buffer()
    listener = tf2_ros.TransformListener(buffer, node, spin_thread=False)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
            if buffer.can_transform(base_frame, laser_frame, Time()):
                t = buffer.lookup_transform(base_frame, laser_frame, Time()).transform
                return mount_from_transform(
                    t.translation.x,
                    t.translation.y,
                    t.rotation.x,
                    t.rotation.y,
                    t.rotation.z,
                    t.rotation.w,
                )
    finally:
        executor.remove_node(node)
        del listener
    log(
        f"no TF {base_frame} -> {laser_frame} within {timeout_s:.0f} s: the laser mount comes "
        "from the laser_* parameters"
    )
    return None

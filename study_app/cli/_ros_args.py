"""ROS arguments of the ``--ros2`` commands: typed options, or ``--ros-args ...`` passed on."""

from __future__ import annotations

from study_app.cli._common import fail

PARAM_HELP = "A ROS parameter NAME:=VALUE of the node (repeatable), e.g. rotation:=false."
REMAP_HELP = "A ROS remapping FROM:=TO (repeatable), e.g. scan:=/front_laser/scan."
PARAMS_FILE_HELP = (
    "A ROS 2 parameters YAML file for the node (--param and --ros-args -p override it)."
)


def ros_arguments(
    *, params: list[str] | None, remaps: list[str] | None, params_file: str | None, extra: list[str]
) -> list[str]:
    """The arguments for ``rclpy.init``: ``--ros-args --params-file ... -p ... -r ...`` from the
    typed options, then whatever followed ``--ros-args`` on the command line.

    ROS applies parameter overrides in order, the last one winning: the file comes first, so a
    ``--param`` overrides it, and a ``-p`` after ``--ros-args`` overrides both."""
    args: list[str] = ["--params-file", params_file] if params_file else []
    for value in params or []:
        if ":=" not in value:
            fail(f"--param {value!r}: expected NAME:=VALUE")
        args += ["-p", value]
    for value in remaps or []:
        if ":=" not in value:
            fail(f"--remap {value!r}: expected FROM:=TO")
        args += ["-r", value]
    if extra and extra[0] != "--ros-args":
        fail(f"unexpected arguments {' '.join(extra)!r} (ROS arguments go after --ros-args)")
    out = ["--ros-args", *args] if args else []
    return out + list(extra)

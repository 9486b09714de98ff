"""The ROS 2 message definitions the MCAP export writes, without a ROS install.

A ROS 2 bag's MCAP file (rosbag2's ``mcap`` storage) stores each channel's schema as the
``ros2msg`` encoding: the type's ``.msg`` definition, then each type it uses (recursively, each
once, in sorted order of their names, depth first), every one after a line of 80 ``=`` and a
line ``MSG: <package>/<Type>`` (rosbag2's ``docs/message_definition_encoding.md``). Tools that
decode a bag without the message packages (Foxglove, ``mcap_ros2``) build their decoders from
that text; ``ros2 bag play`` uses the schema's name (``geometry_msgs/msg/Twist``) to find the
type of the installed packages and republishes the bytes as they are.

The definitions are the fields (and constants) of the ROS 2 Jazzy/Kilted interfaces - the
distribution the ``ros2`` extra installs, checked against its ``share/*/msg/*.msg`` files by
``tests/ros2/test_mcap_ros2.py`` - without their comments.
"""

from __future__ import annotations

import re

# field lines of each .msg, keyed by the package resource name rosbag2 writes after "MSG: "
DEFINITIONS: dict[str, str] = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec\n",
    "builtin_interfaces/Duration": "int32 sec\nuint32 nanosec\n",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "std_msgs/String": "string data\n",
    "std_msgs/ColorRGBA": "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Quaternion": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Pose": "Point position\nQuaternion orientation\n",
    "geometry_msgs/PoseStamped": "std_msgs/Header header\nPose pose\n",
    "geometry_msgs/PoseArray": "std_msgs/Header header\nPose[] poses\n",
    "geometry_msgs/PoseWithCovariance": "Pose pose\nfloat64[36] covariance\n",
    "geometry_msgs/PoseWithCovarianceStamped": "std_msgs/Header header\nPoseWithCovariance pose\n",
    "geometry_msgs/Twist": "Vector3 linear\nVector3 angular\n",
    "sensor_msgs/LaserScan": (
        "std_msgs/Header header\n"
        "float32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\n"
        "float32 time_increment\nfloat32 scan_time\n"
        "float32 range_min\nfloat32 range_max\n"
        "float32[] ranges\nfloat32[] intensities\n"
    ),
    "sensor_msgs/CompressedImage": "std_msgs/Header header\nstring format\nuint8[] data\n",
    "visualization_msgs/UVCoordinate": "float32 u\nfloat32 v\n",
    "visualization_msgs/MeshFile": "string filename\nuint8[] data\n",
    "visualization_msgs/Marker": (
        "int32 ARROW=0\nint32 CUBE=1\nint32 SPHERE=2\nint32 CYLINDER=3\nint32 LINE_STRIP=4\n"
        "int32 LINE_LIST=5\nint32 CUBE_LIST=6\nint32 SPHERE_LIST=7\nint32 POINTS=8\n"
        "int32 TEXT_VIEW_FACING=9\nint32 MESH_RESOURCE=10\nint32 TRIANGLE_LIST=11\n"
        "int32 ARROW_STRIP=12\n"
        "int32 ADD=0\nint32 MODIFY=0\nint32 DELETE=2\nint32 DELETEALL=3\n"
        "std_msgs/Header header\n"
        "string ns\nint32 id\nint32 type\nint32 action\n"
        "geometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\n"
        "builtin_interfaces/Duration lifetime\nbool frame_locked\n"
        "geometry_msgs/Point[] points\nstd_msgs/ColorRGBA[] colors\n"
        "string texture_resource\nsensor_msgs/CompressedImage texture\n"
        "UVCoordinate[] uv_coordinates\n"
        "string text\nstring mesh_resource\nMeshFile mesh_file\nbool mesh_use_embedded_materials\n"
    ),
    "visualization_msgs/MarkerArray": "Marker[] markers\n",
}

_PRIMITIVES = frozenset(
    {
        "bool",
        "byte",
        "char",
        "float32",
        "float64",
        "int8",
        "uint8",
        "int16",
        "uint16",
        "int32",
        "uint32",
        "int64",
        "uint64",
        "string",
        "wstring",
    }
)
# the type of a field line: "pkg/Type[] name", "Type name", "float64[36] name", "string<=5 s"
_FIELD_TYPE = re.compile(r"^\s*([A-Za-z0-9_/]+)(?:\[[^\]]*\]|<=\d+)?\s+", re.MULTILINE)
DELIMITER = "=" * 80


def short_name(type_name: str) -> str:
    """``geometry_msgs/msg/Twist`` -> ``geometry_msgs/Twist`` (the keys of DEFINITIONS)."""
    parts = type_name.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return f"{parts[0]}/{parts[2]}"
    if len(parts) == 2:
        return type_name
    raise ValueError(f"not a ROS 2 message type name: {type_name!r}")


def _dependencies(name: str) -> list[str]:
    package = name.split("/")[0]
    found: set[str] = set()
    for match in _FIELD_TYPE.finditer(DEFINITIONS[name]):
        field_type = match.group(1)
        if field_type in _PRIMITIVES:
            continue
        found.add(field_type if "/" in field_type else f"{package}/{field_type}")
    return sorted(found)


def full_definition(type_name: str) -> str:
    """The ``ros2msg`` schema text of ``type_name`` (``geometry_msgs/msg/Twist``), as rosbag2
    writes it: the type's definition, then every type it uses once, depth first.

    Raises ``KeyError`` for a type this module does not define."""
    root = short_name(type_name)
    if root not in DEFINITIONS:
        raise KeyError(f"no message definition for {type_name!r} here")
    seen: set[str] = set()

    def text_of(name: str) -> str:
        out = DEFINITIONS[name]
        for dependency in _dependencies(name):
            if dependency not in seen:
                seen.add(dependency)
                out += f"\n{DELIMITER}\nMSG: {dependency}\n{text_of(dependency)}"
        return out

    return text_of(root)

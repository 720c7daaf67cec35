"""The ``ros2msg`` texts of the types fuzzyseg writes, as :func:`~.messages.msgdef_text`
generates them from the ROS 2 Humble type store (tests/io/test_messages.py checks that they
still do): writing a file then needs no type store (building it costs ~0.1 s CPU).

Each type's own fields are held once (:data:`FIELDS`); a schema text is its type's fields
followed by every message type it uses, depth first, each once after an ``MSG:`` line and a
separator (:func:`schema_text`, the order the type store writes). After a change of
``CUSTOM_MSGS`` (or of rosbags' definitions) the test names the type whose fields to update
from ``msgdef_text(name, static=False)``.
"""

from __future__ import annotations

import re

SEPARATOR = "=" * 80 + "\n"

# the fields of each type, keyed "package/Type" as field declarations name them
FIELDS: dict[str, str] = {
    'builtin_interfaces/Duration': (
        'int32 sec\n'
        'uint32 nanosec\n'
    ),
    'builtin_interfaces/Time': (
        'int32 sec\n'
        'uint32 nanosec\n'
    ),
    'fuzzyseg_msgs/FuzzySegment': (
        'float64 rho\n'
        'float64 theta\n'
        'float64[4] t_rho\n'
        'float64[4] t_theta\n'
        'geometry_msgs/Point start\n'
        'geometry_msgs/Point end\n'
        'uint32 k\n'
    ),
    'fuzzyseg_msgs/FuzzySegmentArray': (
        'std_msgs/Header header\n'
        'fuzzyseg_msgs/FuzzySegment[] segments\n'
    ),
    'fuzzyseg_msgs/LocalizationState': (
        'std_msgs/Header header\n'
        'float64 x\n'
        'float64 y\n'
        'float64 theta\n'
        'float64 reliability\n'
        'bool converged\n'
        'float64[2] box_x\n'
        'float64[2] box_y\n'
        'float64[2] box_theta\n'
    ),
    'geometry_msgs/Point': (
        'float64 x\n'
        'float64 y\n'
        'float64 z\n'
    ),
    'geometry_msgs/Pose': (
        'geometry_msgs/Point position\n'
        'geometry_msgs/Quaternion orientation\n'
    ),
    'geometry_msgs/PoseStamped': (
        'std_msgs/Header header\n'
        'geometry_msgs/Pose pose\n'
    ),
    'geometry_msgs/PoseWithCovariance': (
        'geometry_msgs/Pose pose\n'
        'float64[36] covariance\n'
    ),
    'geometry_msgs/PoseWithCovarianceStamped': (
        'std_msgs/Header header\n'
        'geometry_msgs/PoseWithCovariance pose\n'
    ),
    'geometry_msgs/Quaternion': (
        'float64 x\n'
        'float64 y\n'
        'float64 z\n'
        'float64 w\n'
    ),
    'geometry_msgs/Transform': (
        'geometry_msgs/Vector3 translation\n'
        'geometry_msgs/Quaternion rotation\n'
    ),
    'geometry_msgs/TransformStamped': (
        'std_msgs/Header header\n'
        'string child_frame_id\n'
        'geometry_msgs/Transform transform\n'
    ),
    'geometry_msgs/Twist': (
        'geometry_msgs/Vector3 linear\n'
        'geometry_msgs/Vector3 angular\n'
    ),
    'geometry_msgs/TwistWithCovariance': (
        'geometry_msgs/Twist twist\n'
        'float64[36] covariance\n'
    ),
    'geometry_msgs/Vector3': (
        'float64 x\n'
        'float64 y\n'
        'float64 z\n'
    ),
    'nav_msgs/MapMetaData': (
        'builtin_interfaces/Time map_load_time\n'
        'float32 resolution\n'
        'uint32 width\n'
        'uint32 height\n'
        'geometry_msgs/Pose origin\n'
    ),
    'nav_msgs/OccupancyGrid': (
        'std_msgs/Header header\n'
        'nav_msgs/MapMetaData info\n'
        'int8[] data\n'
    ),
    'nav_msgs/Odometry': (
        'std_msgs/Header header\n'
        'string child_frame_id\n'
        'geometry_msgs/PoseWithCovariance pose\n'
        'geometry_msgs/TwistWithCovariance twist\n'
    ),
    'sensor_msgs/CompressedImage': (
        'std_msgs/Header header\n'
        'string format\n'
        'uint8[] data\n'
    ),
    'sensor_msgs/LaserScan': (
        'std_msgs/Header header\n'
        'float32 angle_min\n'
        'float32 angle_max\n'
        'float32 angle_increment\n'
        'float32 time_increment\n'
        'float32 scan_time\n'
        'float32 range_min\n'
        'float32 range_max\n'
        'float32[] ranges\n'
        'float32[] intensities\n'
    ),
    'sensor_msgs/Range': (
        'uint8 ULTRASOUND=0\n'
        'uint8 INFRARED=1\n'
        'std_msgs/Header header\n'
        'uint8 radiation_type\n'
        'float32 field_of_view\n'
        'float32 min_range\n'
        'float32 max_range\n'
        'float32 range\n'
    ),
    'std_msgs/ColorRGBA': (
        'float32 r\n'
        'float32 g\n'
        'float32 b\n'
        'float32 a\n'
    ),
    'std_msgs/Header': (
        'builtin_interfaces/Time stamp\n'
        'string frame_id\n'
    ),
    'tf2_msgs/TFMessage': (
        'geometry_msgs/TransformStamped[] transforms\n'
    ),
    'visualization_msgs/Marker': (
        'int32 ARROW=0\n'
        'int32 CUBE=1\n'
        'int32 SPHERE=2\n'
        'int32 CYLINDER=3\n'
        'int32 LINE_STRIP=4\n'
        'int32 LINE_LIST=5\n'
        'int32 CUBE_LIST=6\n'
        'int32 SPHERE_LIST=7\n'
        'int32 POINTS=8\n'
        'int32 TEXT_VIEW_FACING=9\n'
        'int32 MESH_RESOURCE=10\n'
        'int32 TRIANGLE_LIST=11\n'
        'int32 ADD=0\n'
        'int32 MODIFY=0\n'
        'int32 DELETE=2\n'
        'int32 DELETEALL=3\n'
        'std_msgs/Header header\n'
        'string ns\n'
        'int32 id\n'
        'int32 type\n'
        'int32 action\n'
        'geometry_msgs/Pose pose\n'
        'geometry_msgs/Vector3 scale\n'
        'std_msgs/ColorRGBA color\n'
        'builtin_interfaces/Duration lifetime\n'
        'bool frame_locked\n'
        'geometry_msgs/Point[] points\n'
        'std_msgs/ColorRGBA[] colors\n'
        'string texture_resource\n'
        'sensor_msgs/CompressedImage texture\n'
        'visualization_msgs/UVCoordinate[] uv_coordinates\n'
        'string text\n'
        'string mesh_resource\n'
        'visualization_msgs/MeshFile mesh_file\n'
        'bool mesh_use_embedded_materials\n'
    ),
    'visualization_msgs/MarkerArray': (
        'visualization_msgs/Marker[] markers\n'
    ),
    'visualization_msgs/MeshFile': (
        'string filename\n'
        'uint8[] data\n'
    ),
    'visualization_msgs/UVCoordinate': (
        'float32 u\n'
        'float32 v\n'
    ),
}

# the types fuzzyseg writes, as channels name them
WRITTEN = (
    "nav_msgs/msg/OccupancyGrid", "visualization_msgs/msg/MarkerArray",
    "tf2_msgs/msg/TFMessage", "geometry_msgs/msg/PoseWithCovarianceStamped",
    "fuzzyseg_msgs/msg/LocalizationState", "nav_msgs/msg/Odometry",
    "geometry_msgs/msg/PoseStamped", "sensor_msgs/msg/LaserScan", "sensor_msgs/msg/Range",
    "fuzzyseg_msgs/msg/FuzzySegmentArray",
)


def _used_types(fields: str) -> list[str]:
    """The message types a block of field declarations uses, in order ("pkg/Type")."""
    names = (re.split(r"[\[<]", line.split(" ", 1)[0])[0] for line in fields.splitlines())
    return [name for name in names if "/" in name]


def schema_text(typename: str) -> str:
    """The ``ros2msg`` schema text of ``typename`` ("pkg/msg/Type", one of :data:`WRITTEN`)."""
    package, _, name = typename.split("/")
    root = f"{package}/{name}"
    sections, seen = [FIELDS[root]], {root}

    def add_used(owner: str) -> None:
        for used in _used_types(FIELDS[owner]):
            if used not in seen:
                seen.add(used)
                sections.append(f"MSG: {used}\n{FIELDS[used]}")
                add_used(used)

    add_used(root)
    return SEPARATOR.join(sections)


MSGDEFS: dict[str, str] = {name: schema_text(name) for name in WRITTEN}

"""The ROS 2 type store: ROS 2 Humble's standard messages plus ``fuzzyseg_msgs``.

fuzzyseg's own data travels in custom messages of a package ``fuzzyseg_msgs``
(docs/formats.md "Fuzzy segments", "Localization results"). Every MCAP file fuzzyseg writes
embeds each channel's ``ros2msg`` definition (:func:`msgdef_text`), so readers need no
ROS install; :func:`typestore_from_definitions` turns embedded definitions back into a
type store for decoding.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

import numpy as np

from ..errors import FuzzysegError

if TYPE_CHECKING:  # rosbags is imported on first use: `fuzzyseg info` needs none of it
    from rosbags.typesys.store import Typestore

FUZZY_SEGMENT = "fuzzyseg_msgs/msg/FuzzySegment"
FUZZY_SEGMENT_ARRAY = "fuzzyseg_msgs/msg/FuzzySegmentArray"
LOCALIZATION_STATE = "fuzzyseg_msgs/msg/LocalizationState"

# Standard ROS 2 types fuzzyseg reads and writes
LASER_SCAN = "sensor_msgs/msg/LaserScan"


RANGE = "sensor_msgs/msg/Range"


ODOMETRY = "nav_msgs/msg/Odometry"


TF_MESSAGE = "tf2_msgs/msg/TFMessage"


POSE_COV_STAMPED = "geometry_msgs/msg/PoseWithCovarianceStamped"


POSE_STAMPED = "geometry_msgs/msg/PoseStamped"


OCCUPANCY_GRID = "nav_msgs/msg/OccupancyGrid"


MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"


POSE_TYPES = (ODOMETRY, POSE_COV_STAMPED, POSE_STAMPED)

#: The ``fuzzyseg_msgs`` definitions, exactly as docs/formats.md states them.
CUSTOM_MSGS: dict[str, str] = {
    FUZZY_SEGMENT: """\
float64 rho
float64 theta
float64[4] t_rho
float64[4] t_theta
geometry_msgs/Point start
geometry_msgs/Point end
uint32 k
""",
    FUZZY_SEGMENT_ARRAY: """\
std_msgs/Header header
fuzzyseg_msgs/FuzzySegment[] segments
""",
    LOCALIZATION_STATE: """\
std_msgs/Header header
float64 x
float64 y
float64 theta
float64 reliability
bool converged
float64[2] box_x
float64[2] box_y
float64[2] box_theta
""",
}


@functools.cache
def typestore() -> Typestore:
    """The shared type store: ROS 2 Humble standard types plus ``fuzzyseg_msgs``."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    types = {}
    for name, text in CUSTOM_MSGS.items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


@functools.cache
def msgdef_text(typename: str, static: bool = True) -> str:
    """The ``ros2msg`` schema text of ``typename`` (with every dependency after ``MSG:`` lines).

    This is the text MCAP files embed as a schema of encoding ``ros2msg``. The types
    fuzzyseg writes come from :data:`.msgdefs.MSGDEFS` (the same texts, without building
    the type store) unless ``static`` is False.
    """
    if static:
        from .msgdefs import MSGDEFS

        if typename in MSGDEFS:
            return MSGDEFS[typename]
    try:
        text, _ = typestore().generate_msgdef(typename, ros_version=2)
    except Exception as exc:  # rosbags raises TypesysError / KeyError for unknown types
        raise FuzzysegError(f"unknown message type {typename!r} ({exc})") from None
    return text


_FROM_DEFINITIONS: dict[tuple[tuple[str, str], ...], tuple[Typestore, list[str]]] = {}


def typestore_from_definitions(definitions: dict[str, str]) -> tuple[Typestore, list[str]]:
    """A type store built from embedded ``ros2msg`` definitions (typename -> schema text).

    Types whose definition is empty or cannot be parsed fall back to the ROS 2 Humble
    definitions when Humble knows them. Returns the store and the type names that could be
    decoded neither way.

    One store per set of definitions in a process: ``localize`` opens its log three times
    (read, the /tf check, the copy into the results), and building a store (parsing and
    generating the (de)serializers) costs ~0.07 s each time.
    """
    key = tuple(definitions.items())
    if key not in _FROM_DEFINITIONS:
        _FROM_DEFINITIONS[key] = _build_from_definitions(definitions)
    store, unknown = _FROM_DEFINITIONS[key]
    return store, list(unknown)


def _build_from_definitions(definitions: dict[str, str]) -> tuple[Typestore, list[str]]:
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    fallback: Typestore | None = None  # Humble, built only if a definition fails (~0.2 s)
    unknown: list[str] = []
    for name, text in definitions.items():
        if name in store.fielddefs:
            continue
        try:
            if not text.strip():
                raise ValueError("empty definition")
            store.register(get_types_from_msg(text, name))
            continue
        except Exception:  # noqa: BLE001 - any parse/conflict problem: try Humble below
            pass
        fallback = fallback or typestore()
        if name in fallback.fielddefs:
            subdefs: dict[str, tuple[str, str]] = {}
            fallback.gendefhash(name, subdefs, 2)
            types = {}
            for dep in [name, *subdefs]:
                if dep not in store.fielddefs:
                    types[dep] = fallback.fielddefs[dep]
            try:
                store.register(types)
            except Exception:  # noqa: BLE001 - conflicting dependency definitions
                unknown.append(name)
        else:
            unknown.append(name)
    for name in definitions:
        if name in unknown:
            continue
        try:  # generates the (de)serializers: fails when a dependency is missing
            store.get_msgdef(name)
        except Exception:  # noqa: BLE001
            unknown.append(name)
    return store, unknown


_NUMPY_DTYPES = {
    "bool": "bool", "byte": "uint8", "char": "uint8", "int8": "int8", "uint8": "uint8",
    "int16": "int16", "uint16": "uint16", "int32": "int32", "uint32": "uint32",
    "int64": "int64", "uint64": "uint64", "float32": "float32", "float64": "float64",
}


def _default(desc: tuple, store: Typestore) -> object:
    kind, arg = int(desc[0]), desc[1]
    if kind == 1:  # BASE
        base = arg[0]
        if base == "string":
            return ""
        return False if base == "bool" else 0.0 if base.startswith("float") else 0
    if kind == 2:  # NAME
        return new(arg, store=store)
    sub, size = arg
    if int(sub[0]) == 1 and sub[1][0] in _NUMPY_DTYPES:
        return np.zeros(size if kind == 3 else 0, dtype=_NUMPY_DTYPES[sub[1][0]])
    return [_default(sub, store) for _ in range(size if kind == 3 else 0)]


def new(typename: str, store: Typestore | None = None, **fields: object) -> object:
    """A message of ``typename`` with every field not given set to zero / empty."""
    store = store or typestore()
    _, fielddefs = store.fielddefs[typename]
    values = {}
    for name, desc in fielddefs:
        values[name] = fields.pop(name) if name in fields else _default(desc, store)
    if fields:
        raise TypeError(f"{typename} has no fields {sorted(fields)}")
    return store.types[typename](**values)

"""Fuzzy segment files: ``fuzzyseg segments`` output (docs/formats.md "Fuzzy segments").

One ``fuzzyseg_msgs/FuzzySegmentArray`` per extraction on ``/fuzzy_segments/laser`` and
``/fuzzy_segments/sonar`` (frame ``base_link`` at that time), and a
``visualization_msgs/MarkerArray`` on ``/fuzzy_segments/markers`` for Foxglove and RViz.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import FuzzysegError
from ..records import FuzzySegments, Sensor
from .cdr import header_msg, pose_msg, stamp_of
from .container import McapOut, check_type, open_bag, topic_list, write_mcap
from .messages import FUZZY_SEGMENT, FUZZY_SEGMENT_ARRAY, MARKER_ARRAY, new

SEGMENT_TOPICS = {"laser": "/fuzzy_segments/laser", "sonar": "/fuzzy_segments/sonar"}


MARKER_TOPIC = "/fuzzy_segments/markers"


MARKER_COLOURS = {"laser": (1.0, 0.3, 0.1, 1.0), "sonar": (0.1, 0.5, 1.0, 1.0)}  # RGBA


MARKER_WIDTH = 0.03  # m, line width of the drawn segments


def _segment_array(stamp: int, segs: FuzzySegments) -> object:
    items = []
    for i in range(len(segs)):
        items.append(new(
            FUZZY_SEGMENT, rho=float(segs.rho[i]), theta=float(segs.theta[i]),
            t_rho=np.asarray(segs.t_rho[i], dtype=np.float64),
            t_theta=np.asarray(segs.t_theta[i], dtype=np.float64),
            start=new("geometry_msgs/msg/Point", x=float(segs.start[i, 0]),
                      y=float(segs.start[i, 1])),
            end=new("geometry_msgs/msg/Point", x=float(segs.end[i, 0]), y=float(segs.end[i, 1])),
            k=int(segs.k[i])))
    return new(FUZZY_SEGMENT_ARRAY, header=header_msg(stamp, "base_link"), segments=items)


def _markers(stamp: int, parts: dict[str, FuzzySegments]) -> object:
    """A DELETEALL, then per sensor the segments (``fuzzy_segments/<sensor>``) and their
    fuzzy widths (``fuzzy_segments/<sensor>/width``: two thin lines beside each segment at
    the support of its distance trapezoid, ρ + t_rho[0] and ρ + t_rho[3])."""
    header = header_msg(stamp, "base_link")
    markers = [new("visualization_msgs/msg/Marker", header=header, action=3)]  # DELETEALL

    def line_list(ns: str, points: list, rgba: tuple, width: float) -> object:
        r, g, b, a = rgba
        return new("visualization_msgs/msg/Marker", header=header, ns=ns, id=0, type=5,
                   action=0, pose=pose_msg(0.0, 0.0, 0.0),  # LINE_LIST, ADD
                   scale=new("geometry_msgs/msg/Vector3", x=width),
                   color=new("std_msgs/msg/ColorRGBA", r=r, g=g, b=b, a=a), points=points)

    def point(p: np.ndarray) -> object:
        return new("geometry_msgs/msg/Point", x=float(p[0]), y=float(p[1]))

    for name, segs in parts.items():
        if segs is None or len(segs) == 0:
            continue
        points = [point(p) for i in range(len(segs)) for p in (segs.start[i], segs.end[i])]
        markers.append(line_list(f"fuzzy_segments/{name}", points, MARKER_COLOURS[name],
                                 MARKER_WIDTH))
        normals = np.column_stack([np.cos(segs.theta), np.sin(segs.theta)])
        band = []
        for i in range(len(segs)):
            for off in (segs.t_rho[i, 0], segs.t_rho[i, 3]):
                band += [point(segs.start[i] + off * normals[i]),
                         point(segs.end[i] + off * normals[i])]
        r, g, b, _ = MARKER_COLOURS[name]
        markers.append(line_list(f"fuzzy_segments/{name}/width", band, (r, g, b, 0.4),
                                 MARKER_WIDTH / 3))
    return new(MARKER_ARRAY, markers=markers)


def write_segments(path: str | Path, stamps_ns: np.ndarray, laser: list[FuzzySegments],
                   sonar: list[FuzzySegments], metadata: dict[str, dict[str, str]] | None = None,
                   ) -> None:
    """Write fuzzy segments (in ``base_link`` at each stamp) as MCAP, atomically.

    ``laser[i]`` and ``sonar[i]`` are the extractions at ``stamps_ns[i]``; a list may be
    empty (that sensor gives no topic). Topics ``/fuzzy_segments/laser``, ``/sonar`` and
    ``/fuzzy_segments/markers`` (LINE_LIST per sensor after a DELETEALL).
    """
    stamps = np.asarray(stamps_ns, dtype=np.int64).reshape(-1)
    for name, parts in (("laser", laser), ("sonar", sonar)):
        if len(parts) not in (0, len(stamps)):
            raise ValueError(
                f"write_segments: {len(parts)} {name} entries for {len(stamps)} stamps")

    def fill(out: McapOut) -> None:
        for i, stamp in enumerate(stamps):
            parts = {}
            for name, lst in (("laser", laser), ("sonar", sonar)):
                if lst:
                    segs = lst[i] if lst[i] is not None else FuzzySegments.empty()
                    out.add(SEGMENT_TOPICS[name], FUZZY_SEGMENT_ARRAY,
                            _segment_array(int(stamp), segs), int(stamp))
                    parts[name] = segs
            out.add(MARKER_TOPIC, MARKER_ARRAY, _markers(int(stamp), parts), int(stamp))

    start = int(stamps[0]) if len(stamps) else 0
    write_mcap(path, fill, {}, dict(metadata or {}), start)


def _segments_of(msg: object, source: int, stamp: int) -> FuzzySegments:
    segs = msg.segments
    n = len(segs)
    if n == 0:
        return FuzzySegments.empty()
    return FuzzySegments(
        rho=np.array([s.rho for s in segs], dtype=float),
        theta=np.array([s.theta for s in segs], dtype=float),
        t_rho=np.array([s.t_rho for s in segs], dtype=float).reshape(n, 4),
        t_theta=np.array([s.t_theta for s in segs], dtype=float).reshape(n, 4),
        start=np.array([(s.start.x, s.start.y) for s in segs], dtype=float),
        end=np.array([(s.end.x, s.end.y) for s in segs], dtype=float),
        k=np.array([s.k for s in segs], dtype=np.int64),
        source=np.full(n, source, dtype=np.int8),
        oldest_ns=np.full(n, stamp, dtype=np.int64))


def read_segments(path: str | Path) -> tuple[np.ndarray, list[FuzzySegments], list[FuzzySegments]]:
    """Read a fuzzy segments MCAP: (stamps [ns], laser list, sonar list), aligned by stamp.

    A sensor without a topic gives an empty list. ``oldest_ns`` is not stored in the file
    and comes back as the extraction stamp; ``source`` is set from the topic.
    """
    with open_bag(path) as bag:
        present = {n: t for n, t in SEGMENT_TOPICS.items() if t in bag.topics}
        if not present:
            raise FuzzysegError(f"{bag.path}: not a fuzzy segments file (no "
                                f"{' or '.join(SEGMENT_TOPICS.values())}); it has: "
                                f"{topic_list(bag)}")
        for t in present.values():
            check_type(bag, t, (FUZZY_SEGMENT_ARRAY,))
        got: dict[str, list[tuple[int, FuzzySegments]]] = {n: [] for n in present}
        topic_name = {t: n for n, t in present.items()}
        for topic, log_time, msg in bag.read(set(present.values())):
            name = topic_name[topic]
            stamp = stamp_of(msg.header) or log_time
            got[name].append((stamp, _segments_of(msg, Sensor[name.upper()], stamp)))
    for lst in got.values():
        lst.sort(key=lambda p: p[0])
    stamps = np.array(sorted({s for lst in got.values() for s, _ in lst}), dtype=np.int64)
    out: dict[str, list[FuzzySegments]] = {"laser": [], "sonar": []}
    for name, lst in got.items():
        if len(lst) == len(stamps):
            out[name] = [segs for _, segs in lst]
        else:
            by_stamp = dict(lst)
            out[name] = [by_stamp.get(int(s), FuzzySegments.empty()) for s in stamps]
    return stamps, out["laser"], out["sonar"]

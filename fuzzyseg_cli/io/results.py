"""Localization results files (docs/formats.md "Localization results").

``/estimate`` (PoseWithCovarianceStamped) and ``/localization`` (LocalizationState), one
per cycle in frame ``map``; ``/localization/markers`` (the uncertainty box); ``/tf``
(``map`` -> ``odom`` per cycle, REP 105); ``/map`` (OccupancyGrid) and ``/map/segments``
(MarkerArray) from the line map; ``/belief`` (OccupancyGrid); ``/ground_truth`` copied from
the log; by default the log's own ``/scan``, ``/sonar``, ``/odom``, ``/tf``, ``/tf_static``
copied as raw CDR bytes; the map as attachment ``map.json``; metadata ``fuzzyseg.run``.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from ..errors import FuzzysegError
from ..geometry import compose, interpolate_track, inverse
from ..linemap import LineMap
from ..records import BeliefSnapshot, Estimates, LocalizationRun, PoseTrack, RunInfo
from .cdr import (
    frame_name,
    header_msg,
    line_markers_template,
    occupancy_grid_cdr,
    pack_pose_cov,
    pack_state,
    pack_tf,
    points_bytes,
    pose_msg,
    ros_time,
    stamp_of,
    time_bytes,
)
from .container import McapOut, check_type, open_bag, topic_list, write_mcap
from .files import file_stem
from .linemap import line_map_from_json
from .logs import MAP_ATTACHMENT, TrackBuilder, add_tf, add_track, read_scans
from .messages import (
    LOCALIZATION_STATE,
    MARKER_ARRAY,
    OCCUPANCY_GRID,
    POSE_COV_STAMPED,
    POSE_TYPES,
    TF_MESSAGE,
    new,
)

RUN_METADATA = "fuzzyseg.run"


#: Variance given to the heading of an estimate whose box allows any heading [rad^2].
ANY_HEADING_VARIANCE = 1.0e6


def _heading_width(box_theta: np.ndarray) -> float:
    lo, hi = float(box_theta[0]), float(box_theta[1])
    width = hi - lo
    if width < 0:
        width += 2 * math.pi
    return width


def _covariance(est: Estimates, i: int) -> np.ndarray:
    """6x6 row-major covariance: (half-width / 2)^2 on x, y, yaw; any heading -> large."""
    cov = np.zeros(36)
    cov[0] = ((est.box_x[i, 1] - est.box_x[i, 0]) / 4.0) ** 2
    cov[7] = ((est.box_y[i, 1] - est.box_y[i, 0]) / 4.0) ** 2
    width = _heading_width(est.box_theta[i])
    cov[35] = ANY_HEADING_VARIANCE if width >= 2 * math.pi - 1e-9 else (width / 4.0) ** 2
    return cov


#: Resolution of ``/map``, the line map drawn as an occupancy grid [m/cell].
MAP_RESOLUTION = 0.05


#: RGBA of each material on ``/map/segments`` (as in the report's figures).
MATERIAL_COLOURS = {"wall": (0.1, 0.1, 0.1, 1.0), "glass": (0.35, 0.7, 1.0, 1.0),
                    "dark": (0.55, 0.55, 0.55, 1.0)}


#: Topics of the log copied into results by default (docs/formats.md).
INPUT_TOPICS = ("/scan", "/sonar", "/odom", "/tf", "/tf_static")


def _point(x: float, y: float) -> object:
    return new("geometry_msgs/msg/Point", x=float(x), y=float(y))


def _marker(header: object, ns: str, points: list, rgba: tuple, width: float,
            kind: int = 5) -> object:
    """A LINE_LIST (5) or LINE_STRIP (4) marker, frame of ``header``."""
    r, g, b, a = rgba
    return new("visualization_msgs/msg/Marker", header=header, ns=ns, id=0, type=kind, action=0,
               pose=pose_msg(0.0, 0.0, 0.0), scale=new("geometry_msgs/msg/Vector3", x=width),
               color=new("std_msgs/msg/ColorRGBA", r=r, g=g, b=b, a=a), points=points)


def map_grid_msg(line_map: LineMap, stamp_ns: int, resolution: float = MAP_RESOLUTION) -> object:
    """``/map``: the line map rasterised, occupied 100, free 0, frame ``map``."""
    occupied, origin = line_map.rasterise(resolution)
    rows, cols = occupied.shape
    info = new("nav_msgs/msg/MapMetaData", map_load_time=ros_time(stamp_ns),
               resolution=float(resolution), width=cols, height=rows,
               origin=pose_msg(origin[0], origin[1], 0.0))
    return new(OCCUPANCY_GRID, header=header_msg(stamp_ns, "map"), info=info,
               data=(occupied.astype(np.int8) * 100).reshape(-1))


def map_markers_msg(line_map: LineMap, stamp_ns: int) -> object:
    """``/map/segments``: one LINE_LIST per material; for a fuzzy map also the support of
    each segment's distance trapezoid (its fuzzy width), as two thin lines beside it."""
    header = header_msg(stamp_ns, "map")
    markers = []
    for material, rgba in MATERIAL_COLOURS.items():
        pick = np.flatnonzero(line_map.materials == material)
        if len(pick) == 0:
            continue
        pts = [_point(*p) for i in pick for p in (line_map.starts[i], line_map.ends[i])]
        markers.append(_marker(header, f"map/{material}", pts, rgba, 0.05))
    if line_map.is_fuzzy:
        pts = []
        for i in range(len(line_map)):
            normal = np.array([math.cos(line_map.theta[i]), math.sin(line_map.theta[i])])
            for off in (line_map.t_rho[i, 0], line_map.t_rho[i, 3]):
                pts += [_point(*(line_map.starts[i] + off * normal)),
                        _point(*(line_map.ends[i] + off * normal))]
        markers.append(_marker(header, "map/fuzzy_width", pts, (1.0, 0.5, 0.0, 0.6), 0.01))
    return new(MARKER_ARRAY, markers=markers)


def map_grid_cdr(line_map: LineMap, stamp_ns: int, resolution: float = MAP_RESOLUTION
                 ) -> bytes:
    """CDR bytes of :func:`map_grid_msg` (the same bytes as rosbags' serialization)."""
    occupied, origin = line_map.rasterise(resolution)
    rows, cols = occupied.shape
    return occupancy_grid_cdr(stamp_ns, "map", float(resolution), cols, rows,
                              float(origin[0]), float(origin[1]),
                              (occupied.astype(np.int8) * 100).reshape(-1))


def map_markers_cdr(line_map: LineMap, stamp_ns: int) -> bytes:
    """CDR bytes of :func:`map_markers_msg` (the same bytes as rosbags' serialization)."""
    markers, points = [], []
    for material, rgba in MATERIAL_COLOURS.items():
        pick = np.flatnonzero(line_map.materials == material)
        if len(pick) == 0:
            continue
        pts = [(float(p[0]), float(p[1])) for i in pick
               for p in (line_map.starts[i], line_map.ends[i])]
        markers.append((f"map/{material}", 5, 0.05, rgba, len(pts)))
        points.append(pts)
    if line_map.is_fuzzy:
        pts = []
        for i in range(len(line_map)):
            normal = np.array([math.cos(line_map.theta[i]), math.sin(line_map.theta[i])])
            for off in (line_map.t_rho[i, 0], line_map.t_rho[i, 3]):
                for p in (line_map.starts[i] + off * normal, line_map.ends[i] + off * normal):
                    pts.append((float(p[0]), float(p[1])))
        markers.append(("map/fuzzy_width", 5, 0.01, (1.0, 0.5, 0.0, 0.6), len(pts)))
        points.append(pts)
    values = {"stamp": time_bytes(stamp_ns)}
    for k, pts in enumerate(points):
        if pts:
            values[f"points{k}"] = points_bytes(pts)
    return line_markers_template("map", tuple(markers)).fill(values)


def box_markers_msg(est: Estimates, i: int, arrow_m: float = 0.6) -> object:
    """``/localization/markers``: the uncertainty box of cycle ``i`` (x-y rectangle, and the
    heading interval as two rays from the estimate), green when converged, orange before."""
    header = header_msg(int(est.stamps_ns[i]), "map")
    (x0, x1), (y0, y1) = est.box_x[i], est.box_y[i]
    rect = [_point(x, y) for x, y in ((x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0))]
    rgba = BOX_COLOURS[bool(est.converged[i])]
    x, y = est.poses[i, :2]
    rays = []
    if _heading_width(est.box_theta[i]) < 2 * math.pi - 1e-9:
        for a in est.box_theta[i]:
            rays += [_point(x, y), _point(x + arrow_m * math.cos(a), y + arrow_m * math.sin(a))]
    return new(MARKER_ARRAY, markers=[_marker(header, "localization/box", rect, rgba, 0.03, 4),
                                      _marker(header, "localization/heading", rays, rgba, 0.02)])


BOX_COLOURS = {True: (0.1, 0.8, 0.2, 0.9), False: (1.0, 0.55, 0.0, 0.9)}


def box_markers_cdr(est: Estimates, i: int, arrow_m: float = 0.6) -> bytes:
    """CDR bytes of :func:`box_markers_msg` (same bytes as rosbags' serialization)."""
    (x0, x1), (y0, y1) = est.box_x[i], est.box_y[i]
    rect = [(float(x), float(y)) for x, y in ((x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0))]
    rgba = BOX_COLOURS[bool(est.converged[i])]
    x, y = est.poses[i, :2]
    rays = []
    if _heading_width(est.box_theta[i]) < 2 * math.pi - 1e-9:
        for a in est.box_theta[i]:
            rays += [(float(x), float(y)),
                     (float(x + arrow_m * math.cos(a)), float(y + arrow_m * math.sin(a)))]
    template = line_markers_template("map", (("localization/box", 4, 0.03, rgba, len(rect)),
                                             ("localization/heading", 5, 0.02, rgba,
                                              len(rays))))
    return template.fill({"stamp": time_bytes(int(est.stamps_ns[i])),
                          "points0": points_bytes(rect), "points1": points_bytes(rays)})


def map_to_odom(est: Estimates, odom: PoseTrack) -> tuple[np.ndarray, np.ndarray]:
    """``map`` -> ``odom`` per cycle (REP 105): ``estimate ⊕ ⊖odom(t)``, with the odometry
    linearly interpolated to each estimate's stamp (held at its ends). Returns the stamps
    [ns] and poses (N, 3) of the cycles."""
    t = np.asarray(odom.stamps_ns, dtype=np.int64)
    q = np.clip(np.asarray(est.stamps_ns, dtype=np.int64), t[0], t[-1])
    at, _, _ = interpolate_track(t, np.asarray(odom.poses, float), q)
    return np.asarray(est.stamps_ns, dtype=np.int64), compose(est.poses, inverse(at))


def _input_stream(path: str | Path, topics: dict[str, str], salvage: bool = False
                  ) -> Iterator[tuple]:
    """The log's messages of ``topics`` (input name -> output name) as raw CDR, in time
    order; a ``map`` -> ``odom`` transform in ``/tf`` (AMCL or SLAM) is left out;
    ``salvage``: damaged chunks are skipped, as the run's own read skipped them."""
    with open_bag(path, salvage=salvage) as bag:
        wanted = {t for t in topics if t in bag.topics}
        defs = {t: bag.definition(t) for t in wanted}
        for topic, log_time, raw in bag.read_raw_ordered(wanted):
            # a frame named "map" (or "/map") needs the bytes b"map": without them the
            # message has no map -> odom transform and is copied undecoded
            if topic == "/tf" and bag.topics[topic] == TF_MESSAGE and b"map" in raw:
                msg = bag.decode(raw, topic)
                keep = [t for t in msg.transforms
                        if (frame_name(t.header.frame_id), frame_name(t.child_frame_id))
                        != ("map", "odom")]
                if not keep:
                    continue
                if len(keep) < len(msg.transforms):
                    msg.transforms = keep
                    raw = bag.encode(msg, topic)
            yield log_time, topics[topic], bag.topics[topic], defs[topic], raw


def _tf_has_odom(path: str | Path, base_frame: str, salvage: bool = False) -> bool:
    """Whether the log's ``/tf`` carries ``odom`` -> ``base_frame`` (looks at its first
    messages only)."""
    with open_bag(path, salvage=salvage) as bag:
        if bag.topics.get("/tf") != TF_MESSAGE:
            return False
        for n, (_, _, msg) in enumerate(bag.read({"/tf"})):
            if any((frame_name(t.header.frame_id), frame_name(t.child_frame_id))
                   == ("odom", base_frame) for t in msg.transforms):
                return True
            if n > 200:
                break
    return False


def write_results(path: str | Path, run: LocalizationRun, odom: PoseTrack | None = None,
                  inputs: str | Path | None = None,
                  input_topics: dict[str, str] | None = None,
                  base_frame: str = "base_link", salvage: bool = False) -> None:
    """Write a localization run as MCAP (docs/formats.md "Localization results"), atomically.

    ``/estimate`` and ``/localization`` one per cycle (frame ``map``), the box on
    ``/localization/markers``, ``/belief`` from ``run.beliefs`` (heights x 100 as int8),
    ``/map`` and ``/map/segments`` from ``run.line_map``, ``/ground_truth`` when present,
    attachment ``map.json``, metadata ``fuzzyseg.run`` = ``run.run_info``. With ``odom``
    (the log's odometry, ``odom`` -> ``base_link``): ``/tf`` ``map`` -> ``odom`` per cycle.
    With ``inputs`` (the log's path): its ``input_topics`` (log topic -> results topic,
    default :data:`INPUT_TOPICS` under their own names) copied as raw bytes; when that copy
    has no ``odom`` -> ``base_frame`` on ``/tf``, it is added from ``odom``; ``salvage``:
    the copy skips the input's damaged chunks (``--salvage``).
    """
    est = run.estimates
    if inputs is not None and input_topics is None:
        input_topics = {t: t for t in INPUT_TOPICS}

    def fill(out: McapOut) -> None:
        start = int(est.stamps_ns[0]) if len(est) else 0
        if run.line_map is not None and len(run.line_map):
            out.add_raw("/map", OCCUPANCY_GRID, map_grid_cdr(run.line_map, start), start)
            out.add_raw("/map/segments", MARKER_ARRAY, map_markers_cdr(run.line_map, start),
                        start)
        if odom is not None and len(odom) and len(est):
            stamps, poses = map_to_odom(est, odom)
            out.add_series("/tf", TF_MESSAGE, stamps,
                           lambda i, j, s=stamps, p=poses: pack_tf(s[i:j], p[i:j], "map", "odom"))
            copied = inputs is not None and "/tf" in input_topics
            if not (copied and _tf_has_odom(inputs, frame_name(base_frame), salvage)):
                add_tf(out, odom, "odom", frame_name(base_frame))
        def cycles() -> Iterator[tuple[int, int, bytes]]:
            # the per-cycle numbers as Python values, converted once for the whole run
            stamps = np.asarray(est.stamps_ns, dtype=np.int64).tolist()
            poses = np.asarray(est.poses, dtype=np.float64).tolist()
            boxes = np.concatenate([np.asarray(est.box_x, dtype=np.float64).reshape(-1, 2),
                                    np.asarray(est.box_y, dtype=np.float64).reshape(-1, 2),
                                    np.asarray(est.box_theta, dtype=np.float64).reshape(-1, 2)],
                                   axis=1).tolist()
            reliability = np.asarray(est.reliability, dtype=np.float64).tolist()
            converged = np.asarray(est.converged, dtype=bool).tolist()
            for i in range(len(est)):
                stamp = stamps[i]
                x, y, theta = poses[i]
                yield stamp, 0, pack_pose_cov(stamp, "map", x, y, theta,
                                              _covariance(est, i).tolist())
                yield stamp, 1, pack_state(stamp, "map", x, y, theta, reliability[i],
                                           converged[i], boxes[i])
                yield stamp, 2, box_markers_cdr(est, i)

        frame = _belief_frame(run.beliefs)

        def beliefs() -> Iterator[tuple[int, int, bytes]]:
            for b in run.beliefs:
                heights, (x0, y0) = _in_frame(b, frame)
                rows, cols = heights.shape
                data = np.clip(np.rint(np.nan_to_num(heights) * 100.0), 0, 100).astype(np.int8)
                yield int(b.stamp_ns), 0, occupancy_grid_cdr(
                    int(b.stamp_ns), "map", float(b.resolution), cols, rows, float(x0),
                    float(y0), data.reshape(-1))

        # made as they are written (the memory of a run does not grow with its log), when
        # in time order; else queued, and sorted on writing
        cycle_topics = [("/estimate", POSE_COV_STAMPED), ("/localization", LOCALIZATION_STATE),
                        ("/localization/markers", MARKER_ARRAY)]
        for topics, items, times in (
                (cycle_topics, cycles, est.stamps_ns),
                ([("/belief", OCCUPANCY_GRID)], beliefs, [b.stamp_ns for b in run.beliefs])):
            if len(times) == 0:
                continue
            if np.all(np.diff(np.asarray(times, dtype=np.int64)) >= 0):
                out.add_stream(topics, items())
            else:
                for stamp, k, raw in items():
                    out.add_raw(topics[k][0], topics[k][1], raw, stamp)
        if run.ground_truth is not None:
            add_track(out, "/ground_truth", run.ground_truth)

    attachments = {} if run.line_map is None else {MAP_ATTACHMENT: run.line_map.to_json().encode()}
    start = int(est.stamps_ns[0]) if len(est) else 0
    stream = () if inputs is None else _input_stream(inputs, input_topics, salvage)
    write_mcap(path, fill, attachments, {RUN_METADATA: run.run_info.to_metadata()}, start,
               stream)


def _belief_frame(beliefs: list[BeliefSnapshot]) -> tuple[float, float, int, int] | None:
    """One origin (x, y) [m] and shape (rows, cols) holding every snapshot of a run (they
    may be cropped to where the mass is): ``/belief`` keeps one frame per file."""
    if not beliefs:
        return None
    res = float(beliefs[0].resolution)
    x0 = min(b.origin[0] for b in beliefs)
    y0 = min(b.origin[1] for b in beliefs)
    cols = max(int(round((b.origin[0] - x0) / res)) + b.heights.shape[1] for b in beliefs)
    rows = max(int(round((b.origin[1] - y0) / res)) + b.heights.shape[0] for b in beliefs)
    return x0, y0, rows, cols


def _in_frame(b: BeliefSnapshot, frame: tuple[float, float, int, int]
              ) -> tuple[np.ndarray, tuple[float, float]]:
    """Snapshot ``b``'s heights padded (with 0) into ``frame``, and the frame's origin."""
    x0, y0, rows, cols = frame
    r = int(round((b.origin[1] - y0) / b.resolution))
    c = int(round((b.origin[0] - x0) / b.resolution))
    if (r, c) == (0, 0) and b.heights.shape == (rows, cols):
        return b.heights, (x0, y0)
    out = np.zeros((rows, cols), np.float32)
    out[r:r + b.heights.shape[0], c:c + b.heights.shape[1]] = b.heights
    return out, (x0, y0)


def read_results(path: str | Path, with_beliefs: bool = True) -> LocalizationRun:
    """Read a localization results MCAP back (name = file stem without ``.localized``);
    ``with_beliefs=False`` leaves ``/belief`` unread (the report does not draw it)."""
    path = Path(path)
    with open_bag(path) as bag:
        if "/localization" not in bag.topics:
            raise FuzzysegError(f"{bag.path}: not a fuzzyseg results file (no /localization); "
                                f"it has: {topic_list(bag)}")
        check_type(bag, "/localization", (LOCALIZATION_STATE,))
        wanted = {"/localization"}
        if with_beliefs and "/belief" in bag.topics and bag.topics["/belief"] == OCCUPANCY_GRID:
            wanted.add("/belief")
        gt = None
        if "/ground_truth" in bag.topics:
            check_type(bag, "/ground_truth", POSE_TYPES)
            gt = TrackBuilder(bag.topics["/ground_truth"])
            wanted.add("/ground_truth")
        stamps, rows, boxes, conv = [], [], [], []
        beliefs: list[BeliefSnapshot] = []
        for topic, log_time, msg in bag.read(wanted):
            if topic == "/localization":
                stamps.append(stamp_of(msg.header) or log_time)
                rows.append((msg.x, msg.y, msg.theta, msg.reliability))
                boxes.append(np.concatenate([msg.box_x, msg.box_y, msg.box_theta]))
                conv.append(bool(msg.converged))
            elif topic == "/belief":
                info = msg.info
                heights = (np.asarray(msg.data, dtype=np.float32) / 100.0).reshape(
                    info.height, info.width)
                beliefs.append(BeliefSnapshot(stamp_of(msg.header) or log_time, heights,
                                              float(info.resolution),
                                              (float(info.origin.position.x),
                                               float(info.origin.position.y))))
            elif topic == "/ground_truth" and gt is not None:
                gt.add(msg, log_time)
        data = bag.attachment(MAP_ATTACHMENT)
        line_map: LineMap | None = None
        if data is not None:
            line_map = line_map_from_json(data.decode("utf-8", "replace"),
                                          f"{bag.path}: attachment {MAP_ATTACHMENT}")
        run_info = bag.metadata().get(RUN_METADATA, {})
        scans = read_scans(bag, "/scan", run_info.get("base_frame", "base_link"))
    stamps_arr = np.asarray(stamps, dtype=np.int64)
    order = np.argsort(stamps_arr, kind="stable")
    rows_arr = np.asarray(rows, dtype=float).reshape(-1, 4)[order]
    boxes_arr = np.asarray(boxes, dtype=float).reshape(-1, 6)[order]
    est = Estimates(stamps_arr[order], rows_arr[:, :3].copy(), rows_arr[:, 3].copy(),
                    np.asarray(conv, dtype=bool)[order], boxes_arr[:, 0:2].copy(),
                    boxes_arr[:, 2:4].copy(), boxes_arr[:, 4:6].copy())
    beliefs.sort(key=lambda b: b.stamp_ns)
    name = file_stem(path)
    ground_truth = gt.track("map", "base_link") if gt is not None and gt.stamps else None
    return LocalizationRun(name, est, ground_truth, line_map, beliefs,
                           RunInfo.from_metadata(run_info), scans)

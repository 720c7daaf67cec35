"""Localization results files (docs/formats.md "Localization results").

``/estimate`` (PoseWithCovarianceStamped) and ``/localization`` (LocalizationState), one
per cycle in frame ``map``; ``/belief`` (OccupancyGrid); ``/ground_truth`` copied from the
log; the map as attachment ``map.json``; metadata ``fuzzyseg.run``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import FuzzysegError
from ..linemap import LineMap
from ..records import BeliefSnapshot, Estimates, LocalizationRun, RunInfo
from .cdr import header_msg, pose_msg, ros_time, stamp_of
from .container import McapOut, check_type, open_bag, topic_list, write_mcap
from .files import file_stem
from .linemap import line_map_from_json
from .logs import MAP_ATTACHMENT, TrackBuilder, add_track
from .messages import LOCALIZATION_STATE, OCCUPANCY_GRID, POSE_COV_STAMPED, POSE_TYPES, new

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


def write_results(path: str | Path, run: LocalizationRun) -> None:
    """Write a localization run as MCAP (docs/formats.md "Localization results"), atomically.

    ``/estimate`` and ``/localization`` one per cycle (frame ``map``), ``/belief`` from
    ``run.beliefs`` (heights x 100 as int8), ``/ground_truth`` when present, attachment
    ``map.json``, metadata ``fuzzyseg.run`` = ``run.run_info``.
    """
    est = run.estimates

    def fill(out: McapOut) -> None:
        for i in range(len(est)):
            stamp = int(est.stamps_ns[i])
            header = header_msg(stamp, "map")
            x, y, theta = (float(v) for v in est.poses[i])
            pose = new("geometry_msgs/msg/PoseWithCovariance", pose=pose_msg(x, y, theta),
                       covariance=_covariance(est, i))
            out.add("/estimate", POSE_COV_STAMPED, new(POSE_COV_STAMPED, header=header,
                                                       pose=pose), stamp)
            state = new(LOCALIZATION_STATE, header=header, x=x, y=y, theta=theta,
                        reliability=float(est.reliability[i]), converged=bool(est.converged[i]),
                        box_x=np.asarray(est.box_x[i], dtype=np.float64),
                        box_y=np.asarray(est.box_y[i], dtype=np.float64),
                        box_theta=np.asarray(est.box_theta[i], dtype=np.float64))
            out.add("/localization", LOCALIZATION_STATE, state, stamp)
        for b in run.beliefs:
            rows, cols = b.heights.shape
            data = np.clip(np.rint(np.nan_to_num(b.heights) * 100.0), 0, 100).astype(np.int8)
            info = new("nav_msgs/msg/MapMetaData", map_load_time=ros_time(b.stamp_ns),
                       resolution=float(b.resolution), width=cols, height=rows,
                       origin=pose_msg(b.origin[0], b.origin[1], 0.0))
            grid = new(OCCUPANCY_GRID, header=header_msg(b.stamp_ns, "map"), info=info,
                       data=data.reshape(-1))
            out.add("/belief", OCCUPANCY_GRID, grid, int(b.stamp_ns))
        if run.ground_truth is not None:
            add_track(out, "/ground_truth", run.ground_truth)

    attachments = {} if run.line_map is None else {MAP_ATTACHMENT: run.line_map.to_json().encode()}
    start = int(est.stamps_ns[0]) if len(est) else 0
    write_mcap(path, fill, attachments, {RUN_METADATA: run.run_info.to_metadata()}, start)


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
                           RunInfo.from_metadata(run_info))

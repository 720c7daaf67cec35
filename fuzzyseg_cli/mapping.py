"""Grid → lines: the walls of an occupancy grid as a line map (docs/method.md).

Lines: the boundary between occupied and **free** cells is traced as ordered chains of
occupied cells (their centres); a boundary between occupied and unknown cells (the outside
of the building, the unexplored) is not a wall anyone sees and is not emitted. Occupied
cells touching diagonally are one wall (8-connected), so staircase walls at any angle stay
one chain. Each chain is split with the laser's split-and-merge
(:func:`~fuzzyseg_cli.segments.fit.iterative_end_point_fit`), each group fitted with
:func:`~fuzzyseg_cli.segments.fit.fit_line` and its end points projected on the line;
nearly collinear neighbours are merged when their union still fits within ``delta_max``;
pieces shorter than ``min_length`` are dropped. A thin wall (1–2 cells) is traced on both
of its free sides, giving two lines at most a cell apart: the shorter of two such parallel,
overlapping lines is dropped, so the wall is one line. Every segment runs with free
space on its left (the occupied side on its right).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from .errors import FuzzysegError
from .io.linemap import load_line_map
from .io.rosmap import read_ros_map
from .linemap import MATERIALS, LineMap

THIN_WALL_GAP = 1.5  # cells, parallel lines closer than this are the two sides of one wall
THIN_WALL_ANGLE = math.radians(5.0)  # rad, "parallel" for the thin-wall test
THIN_WALL_OVERLAP = 0.8  # -, share of the shorter line that must lie beside the longer one
MERGE_INLIERS = 0.9  # -, share of a merged group's cells within delta_max of its line
MERGE_OUTLIER = 3.0  # -, no cell of a merged group farther than this × delta_max (a speck)
MIN_LENGTH = 0.1  # m, traced lines shorter than this are dropped. A map_server map (3-5 cm
#   cells) holds pillars, door frames and fixed furniture as 0.1-0.3 m pieces that the laser
#   sees; at 0.3 m the Olin map lost them: 11.7 % of the bag's scan points lay within 10 cm of
#   an occupied cell but not of a line (docs/real-data.md). Short observed segments are
#   discounted by the sensor model (obs_full_length), so short map lines cost little.


# ----------------------------------------------------------------------------- tracing
def boundary_chains(occupied: np.ndarray, free: np.ndarray) -> list[tuple[np.ndarray, bool]]:
    """Ordered chains of occupied cells along the occupied/free boundary.

    Returns ``[(cells, closed), ...]``: ``cells`` int (k, 2) as (row, col), consecutive
    cells 8-adjacent, with the occupied side on the right when walking over the image as
    displayed (row 0 at the top), i.e. free space on the left in ``map``; ``closed`` when
    the chain is a loop.
    """
    occ = np.asarray(occupied, dtype=bool)
    fre = np.asarray(free, dtype=bool) & ~occ
    rows, cols = occ.shape
    vc = cols + 1  # corner (r, c) -> r * vc + c
    starts, ends, drs, dcs, cells = [], [], [], [], []
    # vertical edges between (i, j) and (i, j + 1), at corner column j + 1
    a, b = occ[:, :-1] & fre[:, 1:], fre[:, :-1] & occ[:, 1:]
    for mask, down in ((a, True), (b, False)):
        i, j = np.nonzero(mask)
        top, bot = i * vc + j + 1, (i + 1) * vc + j + 1
        starts.append(top if down else bot)
        ends.append(bot if down else top)
        drs.append(np.full(i.size, 1 if down else -1))
        dcs.append(np.zeros(i.size, dtype=int))
        cells.append(np.stack([i, j if down else j + 1], axis=1))
    # horizontal edges between (i, j) and (i + 1, j), at corner row i + 1
    a, b = occ[:-1, :] & fre[1:, :], fre[:-1, :] & occ[1:, :]
    for mask, east in ((b, True), (a, False)):
        i, j = np.nonzero(mask)
        left, right = (i + 1) * vc + j, (i + 1) * vc + j + 1
        starts.append(left if east else right)
        ends.append(right if east else left)
        drs.append(np.zeros(i.size, dtype=int))
        dcs.append(np.full(i.size, 1 if east else -1))
        cells.append(np.stack([i + 1 if east else i, j], axis=1))
    start = np.concatenate(starts).astype(np.int64)
    end = np.concatenate(ends).astype(np.int64)
    dr, dc = np.concatenate(drs), np.concatenate(dcs)
    cell = np.concatenate(cells).reshape(-1, 2)
    n = start.size
    if n == 0:
        return []
    order = np.argsort(start, kind="stable")
    sorted_starts = start[order]
    first = np.searchsorted(sorted_starts, end, side="left")
    last = np.searchsorted(sorted_starts, end, side="right")
    vertices = np.unique(np.concatenate([start, end]))
    n_out = np.bincount(np.searchsorted(vertices, start), minlength=vertices.size)
    n_in = np.bincount(np.searchsorted(vertices, end), minlength=vertices.size)
    heads = vertices[n_out > n_in]
    used = np.zeros(n, dtype=bool)
    order_l, first_l, last_l = order.tolist(), first.tolist(), last.tolist()
    dr_l, dc_l = dr.tolist(), dc.tolist()
    out: list[tuple[np.ndarray, bool]] = []

    def trace(e: int) -> list[int]:
        chain = [e]
        used[e] = True
        while True:
            lo, hi = first_l[e], last_l[e]
            nxt = [order_l[k] for k in range(lo, hi) if not used[order_l[k]]]
            if not nxt:
                return chain
            e_next = nxt[0]
            if len(nxt) > 1:  # a saddle: turn left, so diagonal occupied cells stay one wall
                want = (-dc_l[e], dr_l[e])
                e_next = next((x for x in nxt if (dr_l[x], dc_l[x]) == want), nxt[0])
            used[e_next] = True
            chain.append(e_next)
            e = e_next

    head_edges = order[np.isin(sorted_starts, heads)].tolist()
    for e in head_edges + list(range(n)):
        if used[e]:
            continue
        chain = trace(e)
        closed = bool(end[chain[-1]] == start[chain[0]])
        c = cell[chain]
        keep = np.ones(len(c), dtype=bool)
        keep[1:] = np.any(c[1:] != c[:-1], axis=1)
        c = c[keep]
        if closed and len(c) > 1 and np.all(c[0] == c[-1]):
            c = c[:-1]
        out.append((c, closed))
    return out


# ----------------------------------------------------------------------------- fitting
def _fit_group(pts: np.ndarray, delta_max: float) -> tuple[np.ndarray, np.ndarray]:
    """Fit a line to a group of points (k, 2) [m]; refit once on its inliers (points within
    ``delta_max`` of the first fit). Returns the segment (start, end): the first and last
    inlier projected on the line."""
    from .segments.fit import fit_line  # numba: imported where lines are fitted, not with
    #                                     this module, so a map is read and refused without it
    rho, theta, _ = fit_line(pts)
    n = np.array([math.cos(theta), math.sin(theta)])
    d = pts @ n - rho
    inl = np.abs(d) <= delta_max
    if 2 <= inl.sum() < len(pts):
        rho, theta, _ = fit_line(pts[inl])
        n = np.array([math.cos(theta), math.sin(theta)])
    ends = pts[np.nonzero(inl)[0][[0, -1]]] if inl.sum() >= 2 else pts[[0, -1]]
    d = ends @ n - rho
    return ends[0] - d[0] * n, ends[1] - d[1] * n


def _fits(a: np.ndarray, b: np.ndarray, delta_max: float) -> bool:
    """Whether one line fits the consecutive groups ``a`` then ``b``: they run the same way
    (not up and back down the two sides of a thin wall), ≥ MERGE_INLIERS of their points
    lie within ``delta_max`` of it and none farther than MERGE_OUTLIER × ``delta_max`` (so
    a speck on a wall does not cut it)."""
    from .segments.fit import fit_line

    if float((a[-1] - a[0]) @ (b[-1] - b[0])) <= 0.0:
        return False
    pts = np.vstack([a, b])
    rho, theta, _ = fit_line(pts)
    d = np.abs(pts @ np.array([math.cos(theta), math.sin(theta)]) - rho)
    return bool((d <= delta_max).mean() >= MERGE_INLIERS and d.max() <= MERGE_OUTLIER * delta_max)


def polyline_segments(points: np.ndarray, delta_max: float, n_min: int, closed: bool = False
                      ) -> list[tuple[np.ndarray, np.ndarray]]:
    """Split an ordered polyline (N, 2) [m] into fitted segments ``[(start, end), ...]``.

    Split with the iterative end-point fit, then merge neighbouring groups whose union
    still fits one line (:func:`_fits`; for a closed chain across the seam too), and fit
    each group (:func:`_fit_group`).
    """
    from .segments.fit import iterative_end_point_fit

    pts = np.asarray(points, dtype=float)
    if len(pts) < max(n_min, 2):
        return []
    groups = [list(g) for g in iterative_end_point_fit(pts, delta_max, n_min)]
    merged: list[list[int]] = []
    for g in groups:
        if merged and _fits(pts[merged[-1][0]:g[0]], pts[g[0]:g[1] + 1], delta_max):
            merged[-1][1] = g[1]
            continue
        merged.append(g)
    parts = [pts[g[0]:g[1] + 1] for g in merged]
    if closed and len(parts) > 1 and _fits(parts[-1], parts[0], delta_max):
        parts = [np.vstack([parts[-1], parts[0]]), *parts[1:-1]]
    return [_fit_group(p, delta_max) for p in parts]


def _drop_thin_wall_twins(starts: np.ndarray, ends: np.ndarray, gap: float) -> np.ndarray:
    """Mask of segments kept: the shorter of two parallel, overlapping lines < ``gap`` apart."""
    d = ends - starts
    length = np.hypot(d[:, 0], d[:, 1])
    u = d / np.maximum(length, 1e-12)[:, None]
    keep = np.ones(len(starts), dtype=bool)
    for i in np.argsort(-length, kind="stable"):
        if not keep[i]:
            continue
        cand = keep.copy()
        cand[i] = False
        cand &= length <= length[i]
        idx = np.nonzero(cand)[0]
        if idx.size == 0:
            continue
        cross = np.abs(u[idx, 0] * u[i, 1] - u[idx, 1] * u[i, 0])
        rel_s, rel_e = starts[idx] - starts[i], ends[idx] - starts[i]
        lat_s = np.abs(rel_s[:, 0] * u[i, 1] - rel_s[:, 1] * u[i, 0])
        lat_e = np.abs(rel_e[:, 0] * u[i, 1] - rel_e[:, 1] * u[i, 0])
        a_s, a_e = rel_s @ u[i], rel_e @ u[i]
        lo, hi = np.minimum(a_s, a_e), np.maximum(a_s, a_e)
        overlap = np.clip(np.minimum(hi, length[i]) - np.maximum(lo, 0.0), 0.0, None)
        twin = ((cross < math.sin(THIN_WALL_ANGLE)) & (lat_s < gap) & (lat_e < gap)
                & (overlap >= THIN_WALL_OVERLAP * np.maximum(hi - lo, 1e-12)))
        keep[idx[twin]] = False
    return keep


def occupancy_to_line_map(occupied: np.ndarray, free: np.ndarray, resolution: float,
                          origin: tuple[float, float, float] = (0.0, 0.0, 0.0), *,
                          delta_max: float = 0.05, n_min: int = 4, min_length: float = MIN_LENGTH
                          ) -> LineMap:
    """Line map (frame ``map``, metres) of the occupied/free boundaries of a grid.

    ``occupied``, ``free`` (rows, cols) bool, row 0 the top (highest y) as in the image;
    ``resolution`` [m/cell]; ``origin`` ``(x, y, yaw)`` of the lower-left cell's corner.
    """
    rows = occupied.shape[0]
    ox, oy, yaw = (float(v) for v in origin)
    c, s = math.cos(yaw), math.sin(yaw)
    starts, ends = [], []
    for cells, closed in boundary_chains(occupied, free):
        if len(cells) < n_min:
            continue
        lx = (cells[:, 1] + 0.5) * resolution
        ly = (rows - cells[:, 0] - 0.5) * resolution
        pts = np.stack([ox + c * lx - s * ly, oy + s * lx + c * ly], axis=1)
        for a, b in polyline_segments(pts, delta_max, n_min, closed):
            if math.hypot(*(b - a)) >= min_length:
                starts.append(a)
                ends.append(b)
    st, en = np.array(starts).reshape(-1, 2), np.array(ends).reshape(-1, 2)
    keep = _drop_thin_wall_twins(st, en, THIN_WALL_GAP * resolution)
    st, en = st[keep], en[keep]
    return LineMap(st, en, np.full(len(st), "wall"))




# ----------------------------------------------------------------------------- loading
def load_ros_map(yaml_path: str | os.PathLike[str], *, delta_max: float = 0.05, n_min: int = 4,
                 min_length: float = MIN_LENGTH) -> LineMap:
    """Read a ROS ``map_server`` YAML and its image; return its walls as a line map.

    ``delta_max`` [m]: split-and-merge tolerance; ``n_min``: fewest cells per line;
    ``min_length`` [m]: shorter lines are dropped. Frame ``map``, metres.
    """
    grid = read_ros_map(yaml_path, require_walls=True)
    line_map = occupancy_to_line_map(grid.occupied, grid.free, grid.resolution, grid.origin,
                                     delta_max=delta_max, n_min=n_min, min_length=min_length)
    if grid.materials is not None:  # a map exported by fuzzyseg: its glass and dark kept
        line_map = split_by_material(line_map, grid.materials, grid.resolution, grid.origin)
    return line_map


MIN_RUN_CELLS = 2  # cells: a shorter run of one material along a line joins its neighbour


def split_by_material(line_map: LineMap, cells: np.ndarray, resolution: float,
                      origin: tuple[float, float, float]) -> LineMap:
    """The traced lines cut where the material of the cells along them changes, each
    piece with its material (a glass pane in a wall is traced with the wall as one line).

    Along each line, sampled every half cell, a point's material is the most common one
    of the occupied cells within one cell of it (points with none take their neighbour's);
    runs shorter than ``MIN_RUN_CELLS`` cells join the run before them. ``cells`` (rows,
    cols) int8 material indices, row 0 the top, -1 none (``RosMap.materials``)."""
    rows, cols = cells.shape
    ox, oy, yaw = (float(v) for v in origin)
    c, s = math.cos(yaw), math.sin(yaw)
    starts, ends, materials = [], [], []
    min_run = 2 * MIN_RUN_CELLS  # samples
    for a, b in zip(line_map.starts, line_map.ends, strict=True):
        n = int(np.ceil(np.linalg.norm(b - a) / (0.5 * resolution))) + 1
        t = np.linspace(0.0, 1.0, n)
        pts = a + t[:, None] * (b - a)
        dx, dy = pts[:, 0] - ox, pts[:, 1] - oy
        col = np.floor((c * dx + s * dy) / resolution).astype(int)
        row = rows - 1 - np.floor((-s * dx + c * dy) / resolution).astype(int)
        votes = np.zeros((n, len(MATERIALS)), dtype=int)
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                r, q = row + dr, col + dc
                ok = (r >= 0) & (r < rows) & (q >= 0) & (q < cols)
                found = np.full(n, -1)
                found[ok] = cells[r[ok], q[ok]]
                hit = found >= 0
                np.add.at(votes, (np.nonzero(hit)[0], found[hit]), 1)
        label = np.where(votes.any(axis=1), votes.argmax(axis=1), -1)
        known = np.nonzero(label >= 0)[0]
        if len(known) == 0:
            label[:] = MATERIALS.index("wall")
        else:  # points with no occupied cell near take the nearest known point's
            near = known[np.clip(np.searchsorted(known, np.arange(n)), 0, len(known) - 1)]
            label = label[near]
        # runs of one material; a short one joins the run before it (the first, the next)
        edges = np.nonzero(np.diff(label))[0] + 1
        bounds = [0, *edges.tolist(), n]
        runs = [[bounds[i], bounds[i + 1], int(label[bounds[i]])]
                for i in range(len(bounds) - 1)]
        merged: list[list[int]] = []
        for run in runs:
            if merged and (run[1] - run[0] < min_run or run[2] == merged[-1][2]):
                merged[-1][1] = run[1]
            else:
                merged.append(run)
        if len(merged) > 1 and merged[0][1] - merged[0][0] < min_run:
            merged[1][0] = 0
            merged.pop(0)
        for i, (lo, hi, code) in enumerate(merged):
            t0 = 0.0 if i == 0 else 0.5 * (t[lo - 1] + t[lo])
            t1 = 1.0 if i == len(merged) - 1 else 0.5 * (t[hi - 1] + t[hi])
            starts.append(a + t0 * (b - a))
            ends.append(a + t1 * (b - a))
            materials.append(MATERIALS[code])
    return LineMap(np.array(starts).reshape(-1, 2), np.array(ends).reshape(-1, 2),
                   np.array(materials, dtype="<U5"), line_map.frame_id)


def load_map(path: str | os.PathLike[str]) -> LineMap:
    """A map from ``.json`` (line map) or ``.yaml`` / ``.yml`` (``map_server``)."""
    suffix = Path(path).suffix.lower()
    if suffix == ".json":
        return load_line_map(path)
    if suffix in (".yaml", ".yml"):
        return load_ros_map(path)
    raise FuzzysegError(f"{path}: unknown map format {suffix or '(none)'!r} "
                        "(a .json line map or a map_server .yaml)")

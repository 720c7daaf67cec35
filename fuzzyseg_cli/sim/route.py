"""Driving the simulated robot: an automatic tour of a world, and a path follower.

Planning happens on a grid over the line map (``route_cell`` [m]): each cell's exact
clearance (distance to the nearest segment) is computed, cells with less than
``robot_radius + clearance_margin`` are blocked, and the free component the robot is in
(the building's inside) is kept. Tour waypoints are spread by farthest-point sampling
in geodesic distance (so rooms behind doorways get visited); shortest paths between
them are found by Dijkstra with a cost that pushes paths away from walls, then
shortcut where the straight line keeps the clearance. A pure-pursuit follower turns in
place when the heading error is large and drives arcs otherwise.

A ``--route`` file lists waypoints in ``map`` [m], either JSON ``{"waypoints": [[x, y],
...]}`` or CSV with one ``x,y`` per line (a non-numeric header line is skipped). The
robot starts at the first waypoint; consecutive waypoints are joined by the same
wall-avoiding shortest paths.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit
from scipy import ndimage, sparse
from scipy.sparse import csgraph

from ..config import SimConfig
from ..errors import FuzzysegError
from ..geometry import wrap
from ..io.files import read_text
from ..linemap import LineMap


@njit(cache=True)
def _distance_kernel(px, py, ax, ay, ex, ey, out):  # pragma: no cover - numba
    for i in range(len(px)):
        best = np.inf
        for j in range(len(ax)):
            wx = px[i] - ax[j]
            wy = py[i] - ay[j]
            ee = ex[j] * ex[j] + ey[j] * ey[j]
            u = (wx * ex[j] + wy * ey[j]) / ee if ee > 1e-18 else 0.0
            u = min(max(u, 0.0), 1.0)
            dx = wx - u * ex[j]
            dy = wy - u * ey[j]
            d = dx * dx + dy * dy
            if d < best:
                best = d
        out[i] = np.sqrt(best)


def distance_to_segments(points: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Euclidean distance [m] of each point (N, 2) to the nearest segment (S, 2)->(S, 2)."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    out = np.full(len(points), np.inf)
    if len(starts) == 0 or len(points) == 0:
        return out
    a = np.asarray(starts, dtype=float).reshape(-1, 2)
    e = np.asarray(ends, dtype=float).reshape(-1, 2) - a
    c = np.ascontiguousarray
    _distance_kernel(c(points[:, 0]), c(points[:, 1]), c(a[:, 0]), c(a[:, 1]), c(e[:, 0]),
                     c(e[:, 1]), out)
    return out


@dataclass
class PlanningGrid:
    """Cells of ``cell`` [m] from ``origin`` (x, y) of cell (0, 0)'s centre; ``clearance``
    (H, W) [m] to the nearest segment; ``free`` (H, W) the reachable inside cells."""

    origin: np.ndarray
    cell: float
    clearance: np.ndarray
    free: np.ndarray
    hard: float
    preferred: float

    def centres(self, flat: np.ndarray) -> np.ndarray:
        r, c = np.divmod(flat, self.free.shape[1])
        return np.column_stack([self.origin[0] + c * self.cell, self.origin[1] + r * self.cell])

    def flat_index(self, xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        c = np.rint((xy[:, 0] - self.origin[0]) / self.cell).astype(int)
        r = np.rint((xy[:, 1] - self.origin[1]) / self.cell).astype(int)
        h, w = self.free.shape
        inside = (r >= 0) & (r < h) & (c >= 0) & (c < w)
        return np.where(inside, np.clip(r, 0, h - 1) * w + np.clip(c, 0, w - 1), -1)

    def clearance_at(self, xy: np.ndarray) -> np.ndarray:
        """Bilinear clearance [m] at points (N, 2), lowered by the interpolation error."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        coords = np.vstack([(xy[:, 1] - self.origin[1]) / self.cell,
                            (xy[:, 0] - self.origin[0]) / self.cell])
        val = ndimage.map_coordinates(self.clearance, coords, order=1, mode="constant", cval=0.0)
        return val - 0.5 * self.cell


def planning_grid(world: LineMap, config: SimConfig) -> PlanningGrid:
    """Clearance grid of ``world`` and its free cells (inside the outer walls)."""
    cell = config.route_cell
    xmin, ymin, xmax, ymax = world.bounds(margin=2.0 * cell + config.robot_radius)
    xmin, ymin = cell * math.floor(xmin / cell), cell * math.floor(ymin / cell)  # round cells
    w = int(math.ceil((xmax - xmin) / cell)) + 1
    h = int(math.ceil((ymax - ymin) / cell)) + 1
    gx, gy = np.meshgrid(xmin + cell * np.arange(w), ymin + cell * np.arange(h))
    clear = distance_to_segments(np.column_stack([gx.ravel(), gy.ravel()]),
                                 world.starts, world.ends).reshape(h, w)
    hard = config.robot_radius + config.clearance_margin
    ok = clear >= hard
    labels, n = ndimage.label(ok, structure=np.ones((3, 3)))
    border = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    # the building's inside: among the enclosed components (not reaching the grid's
    # border), the one spanning the largest bounding box, then the largest; closed-off
    # blocks of unvisitable rooms and the insides of furniture are left out
    score = np.zeros((n + 1, 2))
    for k, sl in enumerate(ndimage.find_objects(labels), start=1):
        if sl is not None and k not in border:
            score[k] = ((sl[0].stop - sl[0].start) * (sl[1].stop - sl[1].start),
                        np.count_nonzero(labels[sl] == k))
    if n == 0 or score[:, 1].max() == 0:
        raise FuzzysegError("world has no enclosed free space wide enough for the robot "
                            f"(needs {hard:.2f} m clearance)")
    best = int(np.lexsort((score[:, 1], score[:, 0]))[-1])
    free = labels == best
    preferred = max(config.preferred_clearance, hard)
    return PlanningGrid(np.array([xmin, ymin]), cell, clear, free, hard, preferred)


def _graph(grid: PlanningGrid) -> sparse.csr_matrix:
    """8-connected graph of the free cells; a step's cost grows near walls."""
    h, w = grid.free.shape
    n = h * w
    penalty = 1.0 + 6.0 * np.clip((grid.preferred - grid.clearance) /
                                  max(grid.preferred - grid.hard, 1e-6), 0.0, 1.0) ** 2
    rows, cols, vals = [], [], []
    idx = np.arange(n).reshape(h, w)
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        r0, r1 = max(0, -dr), h - max(0, dr)
        c0, c1 = max(0, -dc), w - max(0, dc)
        a = idx[r0:r1, c0:c1]
        b = idx[r0 + dr:r1 + dr, c0 + dc:c1 + dc]
        ok = grid.free.ravel()[a] & grid.free.ravel()[b]
        a, b = a[ok], b[ok]
        cost = grid.cell * math.hypot(dr, dc) * 0.5 * (penalty.ravel()[a] + penalty.ravel()[b])
        rows += [a, b]
        cols += [b, a]
        vals += [cost, cost]
    return sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                             shape=(n, n))


def _walk(pred: np.ndarray, src: int, dst: int) -> list[int]:
    path = [dst]
    while path[-1] != src:
        p = int(pred[path[-1]])
        if p < 0:
            raise FuzzysegError("route: waypoints are not connected through free space")
        path.append(p)
    return path[::-1]


def _shortcut(grid: PlanningGrid, pts: np.ndarray) -> np.ndarray:
    """Drop path vertices where the straight line keeps the clearance the path had."""
    if len(pts) < 3:
        return pts
    clear = grid.clearance_at(pts)
    out = [0]
    i = 0
    while i < len(pts) - 1:
        j = i + 1
        while j + 1 < len(pts):
            cand = j + 1
            need = min(grid.preferred, clear[i:cand + 1].min()) - 0.02
            n = max(2, int(np.linalg.norm(pts[cand] - pts[i]) / (0.5 * grid.cell)) + 1)
            line = pts[i] + np.linspace(0.0, 1.0, n)[:, None] * (pts[cand] - pts[i])
            if grid.clearance_at(line).min() < need or (cand - i) > 400:
                break
            j = cand
        out.append(j)
        i = j
    return pts[out]


def _plan_through(grid: PlanningGrid, graph: sparse.csr_matrix, stops: np.ndarray) -> np.ndarray:
    """Shortest wall-avoiding polyline (M, 2) through the cells ``stops`` in order."""
    uniq, inv = np.unique(stops, return_inverse=True)
    _, pred = csgraph.dijkstra(graph, indices=uniq, return_predecessors=True)
    legs = [grid.centres(np.array(stops[:1]))]
    for a, b in zip(inv[:-1], inv[1:], strict=True):
        if uniq[a] == uniq[b]:
            continue
        cells = _walk(pred[a], int(uniq[a]), int(uniq[b]))
        legs.append(_shortcut(grid, grid.centres(np.array(cells)))[1:])  # leg by leg
    return np.vstack(legs)


def auto_route(world: LineMap, config: SimConfig, rng: np.random.Generator,
               length: float, grid: PlanningGrid | None = None) -> np.ndarray:
    """A tour (M, 2) [m] in ``map`` of at least ``length`` [m] over the whole free space.

    The start is a random free cell (from ``rng``) with comfortable clearance; waypoints
    are spread by geodesic farthest-point sampling, ordered greedily (nearest next), and
    the tour is repeated (back and forth) until it is long enough. ``grid`` (from
    :func:`planning_grid`) may be passed to avoid recomputing it.
    """
    grid = planning_grid(world, config) if grid is None else grid
    graph = _graph(grid)
    free = np.flatnonzero(grid.free.ravel())
    comfy = free[grid.clearance.ravel()[free] >= 0.5 * (grid.hard + grid.preferred)]
    pool = comfy if len(comfy) else free
    start = int(pool[rng.integers(len(pool))])
    n_wp = max(3, int(round(len(free) * grid.cell ** 2 / config.waypoint_area)))
    # farthest-point sampling in geodesic distance, among comfortable cells
    chosen = [start]
    mind = csgraph.dijkstra(graph, indices=start)
    for _ in range(n_wp):
        d = np.where(np.isfinite(mind[pool]), mind[pool], -1.0)
        nxt = int(pool[int(np.argmax(d))])
        if d.max() <= 0:
            break
        chosen.append(nxt)
        mind = np.minimum(mind, csgraph.dijkstra(graph, indices=nxt))
    dist = csgraph.dijkstra(graph, indices=chosen)[:, chosen]
    order = [0]
    left = set(range(1, len(chosen)))
    while left:
        nxt = min(left, key=lambda k: dist[order[-1], k])
        order.append(nxt)
        left.remove(nxt)
    tour = [chosen[k] for k in order]
    if len(tour) < 2:
        raise FuzzysegError("world's free space is too small for a tour")
    leg = _plan_through(grid, graph, np.array(tour))
    one = float(np.linalg.norm(np.diff(leg, axis=0), axis=1).sum())
    stops = list(tour)
    forward = False
    for _ in range(int(math.ceil(length / max(one, 1e-3)))):
        stops += (tour if forward else tour[::-1])[1:]
        forward = not forward
    return _plan_through(grid, graph, np.array(stops))


def plan_route(world: LineMap, config: SimConfig, waypoints: np.ndarray,
               grid: PlanningGrid | None = None) -> np.ndarray:
    """Wall-avoiding polyline (M, 2) [m] through user ``waypoints`` (N, 2), starting at the
    first one. A waypoint must lie in free space (within 1.5 cells of a free cell)."""
    waypoints = np.asarray(waypoints, dtype=float).reshape(-1, 2)
    if len(waypoints) < 2:
        raise FuzzysegError("route: needs at least two waypoints")
    grid = planning_grid(world, config) if grid is None else grid
    graph = _graph(grid)
    free = np.flatnonzero(grid.free.ravel())
    centres = grid.centres(free)
    stops = []
    for i, p in enumerate(waypoints):
        d = np.linalg.norm(centres - p, axis=1)
        k = int(np.argmin(d))
        if d[k] > 1.5 * grid.cell:
            raise FuzzysegError(f"route: waypoint {i} ({p[0]:.2f}, {p[1]:.2f}) is not in free "
                                f"space (needs {grid.hard:.2f} m clearance from every wall)")
        stops.append(int(free[k]))
    path = _plan_through(grid, graph, np.array(stops))
    path[0] = waypoints[0]
    return path


def load_route(path: str | os.PathLike[str]) -> np.ndarray:
    """Waypoints (N, 2) [m] from a JSON ``{"waypoints": [[x, y], ...]}`` or an ``x,y`` CSV."""
    path = Path(path)
    text = read_text(path, "route")
    rows: list[list[float]] = []
    if text.lstrip().startswith("{"):
        try:
            data = json.loads(text)
            rows = [[float(v) for v in p] for p in data["waypoints"]]
        except (json.JSONDecodeError, KeyError, TypeError, ValueError):
            raise FuzzysegError(f"{path}: expected JSON {{\"waypoints\": [[x, y], ...]}}") from None
    else:
        for n, line in enumerate(text.splitlines()):
            parts = [p.strip() for p in line.replace(";", ",").split(",") if p.strip()]
            if not parts or parts[0].startswith("#"):
                continue
            try:
                rows.append([float(v) for v in parts])
            except ValueError:
                if rows or n > 0:
                    raise FuzzysegError(f"{path}:{n + 1}: expected x,y") from None
    if any(len(r) != 2 for r in rows):
        raise FuzzysegError(f"{path}: every waypoint needs exactly two numbers x, y")
    if len(rows) < 2:
        raise FuzzysegError(f"{path}: a route needs at least two waypoints")
    out = np.array(rows)
    if not np.isfinite(out).all():
        raise FuzzysegError(f"{path}: waypoints must be finite numbers")
    return out


class PathFollower:
    """Pure pursuit along a polyline (M, 2) [m]; turns in place when far off heading."""

    def __init__(self, path: np.ndarray, config: SimConfig, grid: PlanningGrid | None = None):
        self.path = np.asarray(path, dtype=float)
        seg = np.diff(self.path, axis=0)
        self.seg_len = np.linalg.norm(seg, axis=1)
        self.cum = np.concatenate([[0.0], np.cumsum(self.seg_len)])
        self.total = float(self.cum[-1])
        # densified path for projection
        n = max(2, int(self.total / 0.02) + 1)
        self.s_dense = np.linspace(0.0, self.total, n)
        self.p_dense = self.point_at(self.s_dense)
        self.progress = 0.0
        self.config = config
        self.grid = grid
        self.turn_in_place = math.radians(config.turn_in_place_deg)
        self.turn_sign = 0.0

    def point_at(self, s: np.ndarray) -> np.ndarray:
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.total)
        k = np.clip(np.searchsorted(self.cum, s, side="right") - 1, 0, len(self.seg_len) - 1)
        frac = np.where(self.seg_len[k] > 0, (s - self.cum[k]) / np.maximum(self.seg_len[k],
                                                                            1e-12), 0.0)
        return self.path[k] + frac[..., None] * (self.path[k + 1] - self.path[k])

    def done(self) -> bool:
        return self.progress >= self.total - 1e-3

    def command(self, pose: tuple[float, float, float]) -> tuple[float, float]:
        """Commanded forward speed [m/s] and yaw rate [rad/s] at true ``pose``."""
        cfg = self.config
        x, y, th = pose
        lo = np.searchsorted(self.s_dense, self.progress - 0.05)
        hi = np.searchsorted(self.s_dense, self.progress + 0.6)
        win = self.p_dense[lo:hi + 1]
        if len(win):
            d = np.hypot(win[:, 0] - x, win[:, 1] - y)
            k = int(np.flatnonzero(d <= d.min() + 0.03)[-1])  # the latest of the nearest
            self.progress = max(self.progress, float(self.s_dense[lo + k]))
        end = self.path[-1]
        if self.total - self.progress < 0.05 or (
                self.total - self.progress < cfg.lookahead
                and math.hypot(end[0] - x, end[1] - y) < 0.08):
            self.progress = self.total
            return 0.0, 0.0
        # in tight places (doorways) look less far ahead and turn in place sooner: the
        # robot then cuts no corners where there is no room for it
        tight = 1.0
        if self.grid is not None:
            c = float(self.grid.clearance_at(np.array([[x, y]]))[0])
            tight = (c - self.grid.hard) / max(self.grid.preferred - self.grid.hard, 1e-6)
            tight = min(max(tight, 0.0), 1.0)
        look = cfg.lookahead * (0.5 + 0.5 * tight)
        tx, ty = self.point_at(min(self.progress + look, self.total))
        dist = math.hypot(tx - x, ty - y)
        for _ in range(100):  # a path that doubles back on itself: skip the loop
            if dist >= 0.3 * look or self.progress + look >= self.total:
                break
            self.progress += 0.05
            tx, ty = self.point_at(min(self.progress + look, self.total))
            dist = math.hypot(tx - x, ty - y)
        alpha = math.atan2(ty - y, tx - x) - th
        alpha = wrap(alpha)
        if abs(alpha) > self.turn_in_place * (0.5 + 0.5 * tight) or dist < 0.02:
            # keep turning the way we started while the target is still well behind (a
            # target straight behind would otherwise flip the direction every tick)
            if self.turn_sign == 0.0 or abs(alpha) < 0.5 * math.pi:
                self.turn_sign = math.copysign(1.0, alpha)
            return 0.0, self.turn_sign * min(cfg.w_max, max(0.25, 2.0 * abs(alpha)))
        self.turn_sign = 0.0
        v = (cfg.v_min + (cfg.v_max - cfg.v_min) * tight) * max(0.5, math.cos(alpha))
        curvature = 2.0 * math.sin(alpha) / max(dist, 1e-3)
        w = v * curvature
        if abs(w) > cfg.w_max:
            w = math.copysign(cfg.w_max, w)
            v = abs(w / curvature)
        return v, w

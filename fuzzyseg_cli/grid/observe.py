"""The sensor model S(·|r) of one observed fuzzy segment (docs/method.md §5 "Observation").

For an observed segment ``r = (ρ_o, θ_o, tρ, tθ)`` in ``base_link`` and a map segment ``j``
(normal ``φ_j``, offset ``p_j``) at cell centre ``(x, y)``: ``d_j = |x cos φ_j + y sin φ_j − p_j|``,
``ψ_j`` the direction from the cell towards the line, and

* position possibility ``μ_tρ'(d_j − ρ_o)`` with ``tρ'`` = ``tρ`` floored at
  ``rho_core_min`` / ``rho_support_min``, plus half a cell's extent along the normal
  (the robot may be anywhere in the cell), plus the map's own ``t_rho`` for a fuzzy map;
* the induced heading trapezoid centred at ``ψ_j − θ_o``, half-widths of ``tθ`` plus
  ``heading_core_map_deg`` / ``heading_support_map_deg`` (plus the map's ``t_theta``);
* only where ``j`` is visible from the cell (no occluding map segment, within range) and
  the observed endpoints, placed through the cell's candidate pose, project inside ``j``
  with ``extent_margin`` plus ``extent_margin_rel`` times the observed length (a long
  local-map segment carries the odometric drift of the way along it).

The union over ``j`` keeps one heading trapezoid per cell (envelope if they overlap, else
the higher), or two disjoint ones with ``grid.belief = "hypotheses"``. The result is
sparse: only cells inside some segment's distance band.

**Band index.** For every map segment, the cells that see it, sorted by distance to its
line: an observation at range ρ only touches the contiguous run of entries with distance
in ρ + support(tρ'). Built once per map and sensor kind (materials: the laser sees and is
blocked by ``wall``, is blocked by ``dark`` and passes ``glass``; sonar sees everything).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy import ndimage

from ..config import GridConfig
from ..geometry import line_from_endpoints
from ..linemap import LineMap
from ..records import FuzzySegments, Sensor
from .belief import PossibilityGrid, insert2, trap_union, wrap

LASER_TARGETS = ("wall",)
LASER_OCCLUDERS = ("wall", "dark")


@dataclass
class BandIndex:
    """Per map segment ``j``: entries ``off[j]:off[j+1]`` sorted by ``dist`` (unsigned, m).

    ``cell`` int32 flat cell index (row·cols + col); ``side`` int8 +1 if the cell lies on the
    side the normal φ_j points to (then ψ_j = φ_j + π), −1 otherwise (ψ_j = φ_j).
    Segment arrays: ``phi`` (S,), ``start``, ``unit`` (S, 2), ``length`` (S,).
    """

    off: np.ndarray
    cell: np.ndarray
    dist: np.ndarray
    side: np.ndarray
    phi: np.ndarray
    start: np.ndarray
    unit: np.ndarray
    length: np.ndarray
    bbox: np.ndarray  # (S, 4) int: rows r0..r1-1 and cols c0..c1-1 holding the band's cells
    rho_extra: np.ndarray  # (S, 4) map t_rho (zeros for a plain map)
    theta_extra: np.ndarray  # (S, 2) map heading core/support half-widths [rad]

    def arrays(self) -> tuple:
        """Every array, in the order the sensor-model kernel unpacks them."""
        return (self.off, self.cell, self.dist, self.side, self.phi, self.start, self.unit,
                self.length, self.bbox, self.rho_extra, self.theta_extra)


@dataclass
class SensorModel:
    """S(·|r) as sparse cells: ``cells`` int32 (n,), ``height``, ``heading``, ``core``,
    ``support`` (n,), ``low`` (n,) the possibility of every heading at that cell (from
    hypotheses of other map segments the one trapezoid could not hold), and the ``floor``
    (the possibility of every other cell and heading)."""

    cells: np.ndarray
    height: np.ndarray
    heading: np.ndarray
    core: np.ndarray
    support: np.ndarray
    low: np.ndarray
    floor: float
    # a second, disjoint heading set per cell (grid.belief = "hypotheses"; height2 0: none)
    height2: np.ndarray | None = None
    heading2: np.ndarray | None = None
    core2: np.ndarray | None = None
    support2: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.height2 is None:
            n = len(self.cells)
            self.height2 = np.zeros(n, np.float32)
            self.heading2 = np.zeros(n, np.float32)
            self.core2 = np.zeros(n, np.float32)
            self.support2 = np.zeros(n, np.float32)


@njit(cache=True)
def _visibility(x0: float, y0: float, cs: float, rows: int, cols: int, starts: np.ndarray,
                ends: np.ndarray, occluder: np.ndarray, target: np.ndarray, max_range: float,
                nbins: int, cap: int) -> tuple[np.ndarray, np.ndarray, bool]:
    """(cell, segment) pairs where a target segment is the first hit along some bin ray;
    the flag is False when more than ``cap`` pairs exist (call again with a larger cap)."""
    n_seg = len(starts)
    out_cell = np.empty(cap, np.int32)
    out_seg = np.empty(cap, np.int32)
    n = 0
    zbuf = np.empty(nbins)
    owner = np.empty(nbins, np.int32)
    seen = np.zeros(n_seg, np.bool_)
    step = 2.0 * math.pi / nbins
    cosb = np.empty(nbins)
    sinb = np.empty(nbins)
    for b in range(nbins):
        cosb[b] = math.cos(-math.pi + (b + 0.5) * step)
        sinb[b] = math.sin(-math.pi + (b + 0.5) * step)
    use = np.zeros(n_seg, np.bool_)
    for k in range(n_seg):
        use[k] = occluder[k] or target[k]
    for r in range(rows):
        cy = y0 + (r + 0.5) * cs
        for c in range(cols):
            cx = x0 + (c + 0.5) * cs
            zbuf[:] = np.inf
            owner[:] = -1
            for k in range(n_seg):
                if not use[k]:
                    continue
                ax, ay = starts[k, 0] - cx, starts[k, 1] - cy
                ex, ey = ends[k, 0] - starts[k, 0], ends[k, 1] - starts[k, 1]
                ll = ex * ex + ey * ey
                u = 0.0 if ll <= 0 else min(max(-(ax * ex + ay * ey) / ll, 0.0), 1.0)
                qx, qy = ax + u * ex, ay + u * ey
                if qx * qx + qy * qy > max_range * max_range:
                    continue
                a0 = math.atan2(ay, ax)
                a1 = math.atan2(ay + ey, ax + ex)
                span = wrap(a1 - a0)
                lo = a0 if span >= 0 else a1
                width = abs(span)
                b0 = int(math.ceil((lo + math.pi) / step - 0.5))
                b1 = int(math.floor((lo + width + math.pi) / step - 0.5))
                num = ax * ey - ay * ex
                tk = target[k]
                for bb in range(b0, b1 + 1):
                    b = bb % nbins
                    den = cosb[b] * ey - sinb[b] * ex
                    if abs(den) < 1e-12:
                        continue
                    t = num / den
                    if t <= 0 or t >= zbuf[b]:
                        continue
                    zbuf[b] = t
                    owner[b] = k if (tk and t <= max_range) else -2
            for b in range(nbins):
                k = owner[b]
                if k >= 0 and not seen[k]:
                    seen[k] = True
                    if n >= cap:
                        return out_cell[:n], out_seg[:n], False
                    out_cell[n] = r * cols + c
                    out_seg[n] = k
                    n += 1
            for b in range(nbins):
                if owner[b] >= 0:
                    seen[owner[b]] = False
    return out_cell[:n], out_seg[:n], True


def collinear_extents(line_map: LineMap, p: np.ndarray, phi: np.ndarray, gap: float,
                      offset: float, angle: float
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per segment: ``start`` (S, 2), ``unit`` (S, 2), ``length`` (S,) of the extent the
    extent check allows, i.e. the segment grown over every collinear map segment (same line
    within ``offset`` [m] and ``angle`` [rad]) that lies within ``gap`` [m] of it, repeatedly.

    Observed segments are fused over time across doorways and between pillars standing on
    one line, so an observation may legitimately span several collinear map segments.
    """
    d = line_map.ends - line_map.starts
    length = np.linalg.norm(d, axis=1)
    unit = d / np.maximum(length, 1e-12)[:, None]
    n = len(length)
    start = np.array(line_map.starts, dtype=float)
    lo, hi = np.zeros(n), length.copy()
    mid = 0.5 * (line_map.starts + line_map.ends)
    for j in range(n):
        # lines are undirected: the angle between them is taken modulo π; the offset is
        # that of each segment's midpoint from line j (not of the lines at the origin,
        # which a small angle difference far from the origin would inflate)
        dphi = np.abs(np.angle(np.exp(2j * (phi - phi[j])))) / 2
        off = np.abs(mid @ np.array([np.cos(phi[j]), np.sin(phi[j])]) - p[j])
        same = (off < offset) & (dphi < angle)
        same[j] = False
        ks = np.nonzero(same)[0]
        if len(ks) == 0:
            continue
        ta = (line_map.starts[ks] - start[j]) @ unit[j]
        tb = (line_map.ends[ks] - start[j]) @ unit[j]
        k_lo, k_hi = np.minimum(ta, tb), np.maximum(ta, tb)
        changed = True
        while changed:
            changed = False
            near = (k_lo <= hi[j] + gap) & (k_hi >= lo[j] - gap)
            if near.any():
                new_lo, new_hi = min(lo[j], k_lo[near].min()), max(hi[j], k_hi[near].max())
                if new_lo < lo[j] or new_hi > hi[j]:
                    lo[j], hi[j], changed = new_lo, new_hi, True
    start = start + lo[:, None] * unit
    return start, unit, hi - lo


def _dilate_visibility(cells: np.ndarray, segs: np.ndarray, rows: int, cols: int, n_seg: int,
                       radius_cells: float) -> tuple[np.ndarray, np.ndarray]:
    """Grow each segment's set of seeing cells by a disc of ``radius_cells``: a segment seen
    from a cell centre is seen by a sensor anywhere near it (conservative visibility)."""
    r = int(math.floor(radius_cells))
    if r < 1:
        return cells, segs
    yy, xx = np.mgrid[-r:r + 1, -r:r + 1]
    disc = xx * xx + yy * yy <= radius_cells * radius_cells
    out_c, out_s = [], []
    order = np.argsort(segs, kind="stable")
    bounds = np.searchsorted(segs[order], np.arange(n_seg + 1))
    for j in range(n_seg):
        mine = cells[order[bounds[j]:bounds[j + 1]]]
        if len(mine) == 0:
            continue
        rr, cc = mine // cols, mine % cols
        # dilate inside the segment's bounding box grown by the radius only
        ra, rb = max(0, rr.min() - r), min(rows, rr.max() + r + 1)
        ca, cb = max(0, cc.min() - r), min(cols, cc.max() + r + 1)
        mask = np.zeros((rb - ra, cb - ca), bool)
        mask[rr - ra, cc - ca] = True
        gr, gc = np.nonzero(ndimage.binary_dilation(mask, structure=disc))
        idx = ((gr + ra) * cols + (gc + ca)).astype(np.int32)
        out_c.append(idx)
        out_s.append(np.full(len(idx), j, np.int32))
    if not out_c:
        return cells, segs
    return np.concatenate(out_c), np.concatenate(out_s)


def build_band_index(grid: PossibilityGrid, line_map: LineMap, config: GridConfig,
                     kind: str, max_range: float) -> BandIndex:
    """The band index of ``line_map`` for ``kind`` ``"laser"`` or ``"sonar"`` (frame ``map``)."""
    mats = line_map.materials
    if kind == "laser":
        target = np.isin(mats, LASER_TARGETS)
        occluder = np.isin(mats, LASER_OCCLUDERS)
    else:
        target = np.ones(len(mats), bool)
        occluder = target.copy()
    rows, cols = grid.shape
    cap = rows * cols * 16 + 1024
    while True:
        cells, segs, complete = _visibility(
            grid.origin[0], grid.origin[1], grid.cell_size, rows, cols, line_map.starts,
            line_map.ends, occluder, target, float(max_range + config.range_slack),
            int(config.visibility_bins), cap)
        if complete:
            break
        cap *= 2
    cells, segs = _dilate_visibility(cells, segs, rows, cols, len(mats),
                                     config.visibility_slack / grid.cell_size)
    p, phi = line_from_endpoints(line_map.starts, line_map.ends)
    xs, ys = grid.cell_centres()
    cx = xs[cells % cols]
    cy = ys[cells // cols]
    signed = cx * np.cos(phi[segs]) + cy * np.sin(phi[segs]) - p[segs]
    dist = np.abs(signed)
    order = np.lexsort((dist, segs))
    segs, cells, dist, signed = segs[order], cells[order], dist[order], signed[order]
    off = np.searchsorted(segs, np.arange(len(mats) + 1)).astype(np.int64)
    start, unit, length = collinear_extents(line_map, p, phi, config.collinear_gap,
                                            config.collinear_offset,
                                            math.radians(config.collinear_angle_deg))
    if line_map.is_fuzzy:
        rho_extra = np.asarray(line_map.t_rho, float)
        theta_extra = np.abs(np.asarray(line_map.t_theta, float)[:, [2, 3]])
    else:
        rho_extra = np.zeros((len(mats), 4))
        theta_extra = np.zeros((len(mats), 2))
    bbox = np.zeros((len(mats), 4), np.int64)
    rr, cc = cells // cols, cells % cols
    for j in range(len(mats)):
        if off[j + 1] > off[j]:
            sl = slice(off[j], off[j + 1])
            bbox[j] = rr[sl].min(), rr[sl].max() + 1, cc[sl].min(), cc[sl].max() + 1
    return BandIndex(off, cells.astype(np.int32), dist.astype(np.float32),
                     np.where(signed > 0, 1, -1).astype(np.int8), phi,
                     start, unit, length, bbox, rho_extra,
                     theta_extra)


@njit(cache=True)
def _sensor_model(band, geom, obs, window, mass, scratch, two):  # noqa: ANN001, ANN202
    """Fill the scratch arrays with the union over map segments; returns the touched count.

    Tuples, unpacked here: ``band`` (the :class:`BandIndex` arrays, :meth:`BandIndex.arrays`),
    ``geom`` (x0, y0 [m], cell size [m], cols), ``obs`` (the observed line ρ [m], θ [rad],
    tρ (4,), heading core and support [rad], end points (2, 2), extent margin [m]),
    ``window`` (r0, r1, c0, c1), ``mass`` (sub-cell offsets x, y (cells,), spread),
    ``scratch`` (heights, centres, cores, supports, lows, touched cells, and the second
    hypothesis' heights, centres, cores, supports); ``two``: keep a second hypothesis.
    """
    off, cell, dist, side, phi, start, unit, length, bbox, rho_extra, theta_extra = band
    x0, y0, cs, cols = geom
    rho_o, theta_o, tr, k_th, s_th, ends_b, margin = obs
    r0, r1, c0, c1 = window
    off_x, off_y, spread = mass
    s_h, s_c, s_k, s_s, s_low, touched, s_h2, s_c2, s_k2, s_s2 = scratch
    n = 0
    half = 0.5 * cs
    for j in range(len(off) - 1):
        lo_i, hi_i = off[j], off[j + 1]
        if hi_i <= lo_i:
            continue
        if bbox[j, 0] >= r1 or bbox[j, 1] <= r0 or bbox[j, 2] >= c1 or bbox[j, 3] <= c0:
            continue  # no cell of this band lies in the window
        reach = half * (abs(math.cos(phi[j])) + abs(math.sin(phi[j])))  # centre to corner
        grow = spread * reach  # the robot may be anywhere near its cell's mass
        ta = tr[0] + rho_extra[j, 0] - grow
        td = tr[3] + rho_extra[j, 3] + grow
        tb = tr[1] + rho_extra[j, 1] - grow
        tc = tr[2] + rho_extra[j, 2] + grow
        band = dist[lo_i:hi_i]  # distances of cell centres: search a cell's reach wider
        i0 = lo_i + np.searchsorted(band, rho_o + ta - reach)
        i1 = lo_i + np.searchsorted(band, rho_o + td + reach, side="right")
        kj = k_th + theta_extra[j, 0]
        sj = s_th + theta_extra[j, 1]
        for i in range(i0, i1):
            q = cell[i]
            qr = q // cols
            qc = q - qr * cols
            if qr < r0 or qr >= r1 or qc < c0 or qc >= c1:
                continue
            # distance from the cell's mass (its sub-cell position), not its centre
            mx, my = off_x[q] * cs, off_y[q] * cs
            d_mass = abs(side[i] * dist[i] + mx * math.cos(phi[j]) + my * math.sin(phi[j]))
            e = d_mass - rho_o
            if e < tb:
                mu = (e - ta) / max(tb - ta, 1e-12)
            elif e > tc:
                mu = (td - e) / max(td - tc, 1e-12)
            else:
                mu = 1.0
            if mu <= 0.0:
                continue
            psi = phi[j] + math.pi if side[i] > 0 else phi[j]
            th = wrap(psi - theta_o)
            x = x0 + (q % cols + 0.5) * cs + mx
            y = y0 + (q // cols + 0.5) * cs + my
            ct, st = math.cos(th), math.sin(th)
            ok = True
            for m in range(2):
                px = x + ct * ends_b[m, 0] - st * ends_b[m, 1] - start[j, 0]
                py = y + st * ends_b[m, 0] + ct * ends_b[m, 1] - start[j, 1]
                t = px * unit[j, 0] + py * unit[j, 1]
                if t < -margin or t > length[j] + margin:
                    ok = False
                    break
            if not ok:
                continue
            if s_h[q] <= 0.0:
                touched[n] = q
                n += 1
                s_h[q], s_c[q], s_k[q], s_s[q] = mu, th, kj, sj
            elif two:
                a = insert2(s_h[q], s_c[q], s_k[q], s_s[q], s_h2[q], s_c2[q], s_k2[q], s_s2[q],
                            mu, th, kj, sj, 0.0)
                s_h[q], s_c[q], s_k[q], s_s[q] = a[0], a[1], a[2], a[3]
                s_h2[q], s_c2[q], s_k2[q], s_s2[q] = a[4], a[5], a[6], a[7]
                if a[8] > s_low[q]:
                    s_low[q] = a[8]
            else:
                h, c, k, s, dropped = trap_union(s_h[q], s_c[q], s_k[q], s_s[q], mu, th, kj, sj)
                s_h[q], s_c[q], s_k[q], s_s[q] = h, c, k, s
                if dropped > s_low[q]:
                    s_low[q] = dropped
    return n


def observation_floor(length: float, config: GridConfig) -> float:
    """The floor of S(·|r) for an observed segment ``length`` [m] long (``obs_floor``,
    discounted for segments shorter than ``obs_full_length``; see the config)."""
    if config.obs_full_length <= 0.0:
        return float(config.obs_floor)
    r = min(1.0, max(0.0, length / config.obs_full_length))
    return float(1.0 - (1.0 - config.obs_floor) * r)


class Observer:
    """Evaluates S(·|r) on one grid geometry; holds the band indexes and scratch arrays."""

    def __init__(self, grid: PossibilityGrid, line_map: LineMap, config: GridConfig,
                 laser_range: float | None = None, sonar_range: float | None = None) -> None:
        self.config = config
        self.shape = grid.shape
        self.origin = grid.origin
        self.cell_size = grid.cell_size
        lr = config.laser_range if laser_range is None else min(laser_range, config.laser_range)
        sr = config.sonar_range if sonar_range is None else min(sonar_range, config.sonar_range)
        self._ranges = {"laser": lr, "sonar": sr}
        self._grid, self._line_map = grid, line_map
        self._bands: dict[str, BandIndex] = {}
        ncell = grid.height.size
        self._h = np.zeros(ncell, np.float32)
        self._c = np.zeros(ncell, np.float32)
        self._k = np.zeros(ncell, np.float32)
        self._s = np.zeros(ncell, np.float32)
        self._low = np.zeros(ncell, np.float32)
        self._two = config.belief != "paper"
        self._h2 = np.zeros(ncell, np.float32)
        self._c2 = np.zeros(ncell, np.float32)
        self._k2 = np.zeros(ncell, np.float32)
        self._s2 = np.zeros(ncell, np.float32)
        self._zero_offsets = np.zeros(ncell, np.float32)
        self._touched = np.zeros(ncell, np.int32)

    def band(self, kind: str) -> BandIndex:
        """The band index for ``"laser"`` or ``"sonar"``, built on first use (a log without
        sonar never pays for the sonar's)."""
        if kind not in self._bands:
            from .bandcache import cached_band_index  # on disk, per map and parameters

            self._bands[kind] = cached_band_index(self._grid, self._line_map, self.config, kind,
                                                  self._ranges[kind])
        return self._bands[kind]

    def model(self, segs: FuzzySegments, i: int,
              window: tuple[int, int, int, int] | None = None,
              grid: PossibilityGrid | None = None) -> SensorModel:
        """S(·|r) of row ``i`` of ``segs`` (frame ``base_link``), evaluated in ``window``
        (rows r0..r1-1, cols c0..c1-1; default the whole grid). With ``grid``, distances
        are taken from each cell's mass position (its sub-cell offset) instead of its centre."""
        r0, r1, c0, c1 = window if window is not None else (0, self.shape[0], 0, self.shape[1])
        if grid is not None:
            off_x, off_y = grid.offset_x, grid.offset_y
        else:
            off_x = off_y = self._zero_offsets
        cfg = self.config
        band = self.band("sonar" if int(segs.source[i]) == Sensor.SONAR else "laser")
        t = np.asarray(segs.t_rho[i], float)
        v1 = max(0.5 * (t[2] - t[1]), cfg.rho_core_min)
        v0 = max(0.5 * (t[3] - t[0]), cfg.rho_support_min, v1)
        tr = np.array([-v0, -v1, v1, v0])
        tt = np.asarray(segs.t_theta[i], float)
        k_th = 0.5 * (tt[2] - tt[1]) + math.radians(cfg.heading_core_map_deg)
        s_th = max(0.5 * (tt[3] - tt[0]) + math.radians(cfg.heading_support_map_deg), k_th)
        if int(segs.source[i]) == Sensor.SONAR:  # a sonar line's orientation is its weakest part
            k_th += math.radians(cfg.sonar_heading_extra_deg)
            s_th += math.radians(cfg.sonar_heading_extra_deg)
        ends_b = np.stack([segs.start[i], segs.end[i]]).astype(float)
        geom = (float(self.origin[0]), float(self.origin[1]), float(self.cell_size),
                int(self.shape[1]))
        obs = (float(segs.rho[i]), float(segs.theta[i]), tr, float(k_th), float(s_th), ends_b,
               float(cfg.extent_margin + cfg.extent_margin_rel * segs.lengths[i]))
        scratch = (self._h, self._c, self._k, self._s, self._low, self._touched,
                   self._h2, self._c2, self._k2, self._s2)
        n = _sensor_model(band.arrays(), geom, obs, (int(r0), int(r1), int(c0), int(c1)),
                          (off_x.reshape(-1), off_y.reshape(-1), float(cfg.cell_spread)),
                          scratch, self._two)
        cells = self._touched[:n].copy()
        out = SensorModel(cells, self._h[cells].copy(), self._c[cells].copy(),
                          self._k[cells].copy(), self._s[cells].copy(),
                          self._low[cells].copy(), observation_floor(float(segs.lengths[i]), cfg),
                          self._h2[cells].copy(), self._c2[cells].copy(), self._k2[cells].copy(),
                          self._s2[cells].copy())
        self._h[cells] = 0.0
        self._h2[cells] = 0.0
        self._low[cells] = 0.0
        return out

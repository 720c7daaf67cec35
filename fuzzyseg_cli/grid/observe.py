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
in ρ + support(tρ'). The entries are kept per block of ``BLOCK`` × ``BLOCK`` cells and, in a
block, per segment (ascending) and by distance, so that a query reads only the blocks of
the active window and, in each, the distance run of each segment seen there: the cost
follows the window, not the grid or the map. Per cell the segments still come in ascending
order, so the union is the one a scan of every segment gives. A query skips, before reading
any entry, a pair whose distance range cannot reach ρ, a segment whose extent cannot hold
the observed end points from any cell, and a pair whose block fails the extent check from
every cell (bounds looser than the exact tests, which decide the rest: same output).
Built once per map and sensor kind (materials: the laser sees and is blocked by ``wall``,
is blocked by ``dark`` and passes ``glass``; sonar sees everything).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..config import GridConfig
from ..geometry import line_from_endpoints
from ..linemap import LineMap
from ..records import FuzzySegments, Sensor
from .belief import PossibilityGrid, insert2, trap_union, wrap

LASER_TARGETS = ("wall",)
LASER_OCCLUDERS = ("wall", "dark")


VISIBILITY_BRUTE_MAX = 256  # segments: more are swept with buckets (same pairs, see the test)
VISIBILITY_BUCKET_SEGMENTS = 16  # -, segments per bucket of the visibility sweep, on average
COLLINEAR_EXACT_MAX = 20_000  # segments: more take the compiled collinear growth
BLOCK = 8  # cells, side of the band index's square blocks (measured: 8 beats 4 and 16)


@dataclass
class BandIndex:
    """Band entries grouped by block of ``BLOCK`` × ``BLOCK`` cells, then by map segment.

    ``blocks`` (3,) int: block side [cells], block rows, block columns. Block ``b``
    (row-major) holds the pairs ``block_beg[b]:block_beg[b+1]``; pair ``p`` is map segment
    ``pair_seg[p]`` (ascending within a block) with the entries ``pair_beg[p]:pair_beg[p+1]``,
    sorted by ``dist`` (unsigned distance of the cell centre to the segment's line, m).
    ``cell`` int32 flat cell index (row·cols + col); ``side`` int8 +1 if the cell lies on the
    side the normal φ_j points to (then ψ_j = φ_j + π), −1 otherwise (ψ_j = φ_j).
    Segment arrays: ``phi`` (S,), ``start``, ``unit`` (S, 2), ``length`` (S,).
    """

    blocks: np.ndarray
    block_beg: np.ndarray
    pair_seg: np.ndarray
    pair_beg: np.ndarray
    cell: np.ndarray
    dist: np.ndarray
    side: np.ndarray
    phi: np.ndarray
    start: np.ndarray
    unit: np.ndarray
    length: np.ndarray
    rho_extra: np.ndarray  # (S, 4) map t_rho (zeros for a plain map)
    theta_extra: np.ndarray  # (S, 2) map heading core/support half-widths [rad]

    def arrays(self) -> tuple:
        """Every array, in the order the sensor-model kernel unpacks them: the fields, then
        per pair the lowest and highest distance of its entries less the map's outer
        t_rho of its segment (``pair_lo``, ``pair_hi`` [m], float64), which let the kernel
        skip a pair that cannot reach ρ without touching its entries, and per segment
        cos φ, sin φ (as the kernel's own ``math.cos``, ``math.sin`` give them); derived
        here, not stored."""
        if self._derived is None:
            self._derived = pair_ranges(self.pair_seg, self.pair_beg, self.dist,
                                        self.rho_extra) + _cos_sin(self.phi)
        return (self.blocks, self.block_beg, self.pair_seg, self.pair_beg, self.cell,
                self.dist, self.side, self.phi, self.start, self.unit, self.length,
                self.rho_extra, self.theta_extra) + self._derived

    def __post_init__(self) -> None:
        self._derived: tuple[np.ndarray, ...] | None = None


@njit(cache=True)
def _cos_sin(phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(cos φ, sin φ)`` per segment, by the compiled scalar ``math.cos``/``math.sin``."""
    c = np.empty(len(phi))
    s = np.empty(len(phi))
    for j in range(len(phi)):
        c[j] = math.cos(phi[j])
        s[j] = math.sin(phi[j])
    return c, s


def pair_ranges(pair_seg: np.ndarray, pair_beg: np.ndarray, dist: np.ndarray,
                rho_extra: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per (block, segment) pair ``p``: ``(dist[first] − t_rho[j, 3], dist[last] −
    t_rho[j, 0])`` [m] for segment ``j`` of ``p`` (its entries sorted by distance): with
    ρ + tρ and the reach added, the band query at ρ finds entries only where
    ``pair_lo ≤ ρ + …`` and ``pair_hi ≥ ρ − …``."""
    if len(pair_seg) == 0:
        return np.zeros(0), np.zeros(0)
    seg = pair_seg.astype(np.int64)
    lo = dist[pair_beg[:-1]].astype(np.float64) - rho_extra[seg, 3]
    hi = dist[pair_beg[1:] - 1].astype(np.float64) - rho_extra[seg, 0]
    return lo, hi


def group_by_block(segs: np.ndarray, cells: np.ndarray, dist: np.ndarray, rows: int,
                   cols: int, n_seg: int, block: int = BLOCK
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The block layout of (segment, cell, distance) entries: ``(order, blocks,
    block_beg, pair_seg, pair_beg)``, ``order`` the permutation that sorts the entries by
    block, segment and distance (stable: equal distances keep their order)."""
    b_rows, b_cols = -(-rows // block), -(-cols // block)
    blk = (cells // cols // block).astype(np.int64) * b_cols + (cells % cols) // block
    order = np.lexsort((dist, segs, blk))
    key = blk[order] * max(n_seg, 1) + segs[order]
    first = np.ones(len(key), bool)
    first[1:] = key[1:] != key[:-1]
    starts = np.nonzero(first)[0]
    pair_beg = np.append(starts, len(key)).astype(np.int64)
    pair_seg = segs[order][starts].astype(np.int32)
    block_beg = np.searchsorted(blk[order][starts], np.arange(b_rows * b_cols + 1)
                                ).astype(np.int64)
    return (order, np.array([block, b_rows, b_cols], np.int64), block_beg, pair_seg,
            pair_beg)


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


@dataclass
class ObservedRows:
    """Per observed segment (``base_link``), the sensor model's inputs: ``rho`` [m],
    ``theta`` [rad], ``t_rho`` (n, 4) [m] (tρ floored, centred), heading core ``k_th`` and
    support ``s_th`` half-widths [rad], end points ``ends`` (n, 2, 2) [m], extent ``margin``
    [m], ``floor`` [-] of S(·|r), ``sonar`` (bool: the sonar band index, else the laser's)."""

    rho: np.ndarray
    theta: np.ndarray
    t_rho: np.ndarray
    k_th: np.ndarray
    s_th: np.ndarray
    ends: np.ndarray
    margin: np.ndarray
    floor: np.ndarray
    sonar: np.ndarray


@njit(cache=True)
def _bin_rays(nbins: int) -> tuple[float, np.ndarray, np.ndarray]:
    """The bin width [rad] and the unit vectors (cos, sin) of the ``nbins`` bin rays, bin
    ``b`` at heading ``-π + (b + ½)·width``."""
    step = 2.0 * math.pi / nbins
    cosb = np.empty(nbins)
    sinb = np.empty(nbins)
    for b in range(nbins):
        cosb[b] = math.cos(-math.pi + (b + 0.5) * step)
        sinb[b] = math.sin(-math.pi + (b + 0.5) * step)
    return step, cosb, sinb


@njit(cache=True)
def _cast(k: int, cx: float, cy: float, starts: np.ndarray, ends: np.ndarray, is_target: bool,
          max_range: float, zlim2: float, step: float, cosb: np.ndarray, sinb: np.ndarray,
          zbuf: np.ndarray, zk: np.ndarray, owner: np.ndarray) -> None:
    """Segment ``k`` against the bin rays from (cx, cy): where it is hit nearer than
    ``zbuf`` (at a tie, by the lower segment index), it becomes the bin's first hit:
    ``owner`` = k for a target within ``max_range``, -2 for an occluder. A segment whose
    closest point lies beyond ``max_range`` or beyond ``sqrt(zlim2)`` is skipped."""
    nbins = len(zbuf)
    ax, ay = starts[k, 0] - cx, starts[k, 1] - cy
    ex, ey = ends[k, 0] - starts[k, 0], ends[k, 1] - starts[k, 1]
    ll = ex * ex + ey * ey
    u = 0.0 if ll <= 0 else min(max(-(ax * ex + ay * ey) / ll, 0.0), 1.0)
    qx, qy = ax + u * ex, ay + u * ey
    if qx * qx + qy * qy > max_range * max_range or qx * qx + qy * qy > zlim2:
        return
    a0 = math.atan2(ay, ax)
    a1 = math.atan2(ay + ey, ax + ex)
    span = wrap(a1 - a0)
    lo = a0 if span >= 0 else a1
    width = abs(span)
    b0 = int(math.ceil((lo + math.pi) / step - 0.5))
    b1 = int(math.floor((lo + width + math.pi) / step - 0.5))
    num = ax * ey - ay * ex
    for bb in range(b0, b1 + 1):
        b = bb % nbins
        den = cosb[b] * ey - sinb[b] * ex
        if abs(den) < 1e-12:
            continue
        t = num / den
        if t <= 0 or t > zbuf[b] or (t == zbuf[b] and k > zk[b]):
            continue
        zbuf[b] = t
        zk[b] = k
        owner[b] = k if (is_target and t <= max_range) else -2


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
    zk = np.empty(nbins, np.int64)
    owner = np.empty(nbins, np.int32)
    seen = np.zeros(n_seg, np.bool_)
    step, cosb, sinb = _bin_rays(nbins)
    use = np.zeros(n_seg, np.bool_)
    for k in range(n_seg):
        use[k] = occluder[k] or target[k]
    for r in range(rows):
        cy = y0 + (r + 0.5) * cs
        for c in range(cols):
            cx = x0 + (c + 0.5) * cs
            zbuf[:] = np.inf
            owner[:] = -1
            zk[:] = n_seg
            for k in range(n_seg):
                if use[k]:
                    _cast(k, cx, cy, starts, ends, target[k], max_range, np.inf, step, cosb,
                          sinb, zbuf, zk, owner)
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


@njit(cache=True)
def _block_hidden(cx: float, cy: float, xa: float, ya: float, side: float, zbuf: np.ndarray,
                  step: float) -> bool:
    """Whether every bin ray from (cx, cy) towards the square [xa, xa+side]×[ya, ya+side]
    (not holding the point) already hits something nearer than the square (with margins:
    one bin each way, a relative 1e-9): nothing in it can be the first hit of any bin."""
    dx = max(xa - cx, 0.0, cx - (xa + side))
    dy = max(ya - cy, 0.0, cy - (ya + side))
    dmin = math.sqrt(dx * dx + dy * dy)
    if dmin <= 0.0:
        return False
    mid = math.atan2(ya + 0.5 * side - cy, xa + 0.5 * side - cx)
    lo, hi = 0.0, 0.0
    for corner in range(4):
        px = xa + (side if corner % 2 else 0.0)
        py = ya + (side if corner >= 2 else 0.0)
        rel = wrap(math.atan2(py - cy, px - cx) - mid)
        lo, hi = min(lo, rel), max(hi, rel)
    nbins = len(zbuf)
    b0 = int(math.ceil((mid + lo + math.pi) / step - 0.5)) - 1
    b1 = int(math.floor((mid + hi + math.pi) / step - 0.5)) + 1
    for bb in range(b0, b1 + 1):
        if zbuf[bb % nbins] * (1.0 + 1e-9) + 1e-9 >= dmin:
            return False
    return True


@njit(cache=True)
def _visibility_buckets(x0: float, y0: float, cs: float, rows: int, cols: int,
                        starts: np.ndarray, ends: np.ndarray, occluder: np.ndarray,
                        target: np.ndarray, max_range: float, nbins: int, cap: int,
                        bucket: int) -> tuple[np.ndarray, np.ndarray, bool]:
    """:func:`_visibility` with the segments bucketed by block of ``bucket`` cells (each in
    every block its bounding box overlaps): a cell visits the blocks ring by ring around
    its own and stops once the next ring lies beyond the range or beyond the farthest hit
    of every bin, so a map of many segments costs what the segments near each cell cost.
    Per bin the hit is the nearest, ties to the lower segment index, as in the plain
    sweep (which visits segments in index order and keeps the first of equal hits). The
    output grows past ``cap`` as needed (the flag is always True)."""
    n_seg = len(starts)
    b_rows, b_cols = (rows + bucket - 1) // bucket, (cols + bucket - 1) // bucket
    use = np.zeros(n_seg, np.bool_)
    lo_r = np.zeros(n_seg, np.int64)
    hi_r = np.zeros(n_seg, np.int64)
    lo_c = np.zeros(n_seg, np.int64)
    hi_c = np.zeros(n_seg, np.int64)
    count = np.zeros(b_rows * b_cols + 1, np.int64)
    side = bucket * cs
    for k in range(n_seg):
        use[k] = occluder[k] or target[k]
        if not use[k]:
            continue
        xa, xb = min(starts[k, 0], ends[k, 0]), max(starts[k, 0], ends[k, 0])
        ya, yb = min(starts[k, 1], ends[k, 1]), max(starts[k, 1], ends[k, 1])
        lo_c[k] = min(max(int(math.floor((xa - x0) / side)), 0), b_cols - 1)
        hi_c[k] = min(max(int(math.floor((xb - x0) / side)), 0), b_cols - 1)
        lo_r[k] = min(max(int(math.floor((ya - y0) / side)), 0), b_rows - 1)
        hi_r[k] = min(max(int(math.floor((yb - y0) / side)), 0), b_rows - 1)
        for br in range(lo_r[k], hi_r[k] + 1):
            for bc in range(lo_c[k], hi_c[k] + 1):
                count[br * b_cols + bc + 1] += 1
    for b in range(b_rows * b_cols):
        count[b + 1] += count[b]
    fill = count[:-1].copy()
    members = np.empty(count[-1], np.int32)
    for k in range(n_seg):
        if not use[k]:
            continue
        for br in range(lo_r[k], hi_r[k] + 1):
            for bc in range(lo_c[k], hi_c[k] + 1):
                b = br * b_cols + bc
                members[fill[b]] = k
                fill[b] += 1
    out_cell = np.empty(max(cap, 16), np.int32)
    out_seg = np.empty(max(cap, 16), np.int32)
    n = 0
    zbuf = np.empty(nbins)
    zk = np.empty(nbins, np.int64)
    owner = np.empty(nbins, np.int32)
    seen = np.zeros(n_seg, np.bool_)
    done = np.full(n_seg, -1, np.int64)
    step, cosb, sinb = _bin_rays(nbins)
    max_ring = max(b_rows, b_cols)
    for r in range(rows):
        cy = y0 + (r + 0.5) * cs
        for c in range(cols):
            cx = x0 + (c + 0.5) * cs
            cell_id = r * cols + c
            zbuf[:] = np.inf
            zk[:] = n_seg
            owner[:] = -1
            br0, bc0 = r // bucket, c // bucket
            zlim2 = np.inf
            for ring in range(max_ring + 1):
                # every segment not yet visited lies outside the square of the rings so
                # far: at least ``bound`` from the cell centre (a side at the grid's edge
                # does not count: segments beyond it are listed in the edge blocks)
                if ring >= 1:
                    bound = np.inf
                    if bc0 - ring + 1 > 0:
                        bound = min(bound, cx - (x0 + (bc0 - ring + 1) * side))
                    if bc0 + ring < b_cols:
                        bound = min(bound, x0 + (bc0 + ring) * side - cx)
                    if br0 - ring + 1 > 0:
                        bound = min(bound, cy - (y0 + (br0 - ring + 1) * side))
                    if br0 + ring < b_rows:
                        bound = min(bound, y0 + (br0 + ring) * side - cy)
                    if bound > max_range * (1.0 + 1e-9) + 1e-9:
                        break
                    zmax = 0.0
                    for b in range(nbins):
                        if zbuf[b] > zmax:
                            zmax = zbuf[b]
                    zlim = zmax * (1.0 + 1e-9) + 1e-9
                    if bound > zlim:
                        break
                    zlim2 = zlim * zlim  # a segment farther than every bin's hit is hidden
                for br in range(br0 - ring, br0 + ring + 1):
                    if br < 0 or br >= b_rows:
                        continue
                    edge = br == br0 - ring or br == br0 + ring
                    bc_step = 1 if edge else 2 * ring
                    for bc in range(bc0 - ring, bc0 + ring + 1, max(bc_step, 1)):
                        if bc < 0 or bc >= b_cols:
                            continue
                        blk = br * b_cols + bc
                        if count[blk + 1] == count[blk]:
                            continue
                        # (checked only while some bin is open: else the ring bound
                        # above prunes as well, for less)
                        if (ring >= 1 and zlim2 == np.inf and count[blk + 1] - count[blk] > 32
                                and 0 < br < b_rows - 1 and 0 < bc < b_cols - 1
                                and _block_hidden(cx, cy, x0 + bc * side, y0 + br * side,
                                                  side, zbuf, step)):
                            continue  # every bin towards this block hits nearer
                        for m in range(count[blk], count[blk + 1]):
                            k = members[m]
                            if done[k] == cell_id:
                                continue
                            done[k] = cell_id
                            _cast(k, cx, cy, starts, ends, target[k], max_range, zlim2,
                                  step, cosb, sinb, zbuf, zk, owner)
            for b in range(nbins):
                k = owner[b]
                if k >= 0 and not seen[k]:
                    seen[k] = True
                    if n >= len(out_cell):  # grow (a dense map sees many per cell)
                        grown_c = np.empty(2 * len(out_cell), np.int32)
                        grown_s = np.empty(2 * len(out_cell), np.int32)
                        grown_c[:n] = out_cell[:n]
                        grown_s[:n] = out_seg[:n]
                        out_cell, out_seg = grown_c, grown_s
                    out_cell[n] = cell_id
                    out_seg[n] = k
                    n += 1
            for b in range(nbins):
                if owner[b] >= 0:
                    seen[owner[b]] = False
    return out_cell[:n], out_seg[:n], True


@njit(cache=True)
def _collinear_candidates(phi: np.ndarray, p: np.ndarray, mid: np.ndarray, starts: np.ndarray,
                          ends: np.ndarray, unit: np.ndarray, length: np.ndarray,
                          offset: float, angle: float, gap: float
                          ) -> tuple[np.ndarray, np.ndarray]:
    """Per segment ``j``, a superset (ascending) of its collinear segments: within
    ``angle`` [rad] (mod π), midpoint within ``offset`` [m] of line ``j``, each threshold a
    little looser than the exact test; none when no such segment lies within ``gap`` [m]
    (looser too) of ``j``'s extent, even through others (then the extent cannot grow).
    CSR ``(beg (S+1,), index)``. Segments are bucketed by direction, so only those of the
    neighbouring buckets are compared. (All of them, not only the reachable ones, go to
    the exact test: its matrix products round alike only on the same rows.)"""
    n = len(phi)
    slack_a, slack_o, slack_g = angle * 1e-6 + 1e-9, offset * 1e-6 + 1e-9, gap * 1e-6 + 1e-9
    nb = max(1, min(4096, int(math.pi / max(angle + slack_a, 1e-9))))
    width = math.pi / nb
    cos2 = math.cos(2.0 * min(angle + slack_a, 0.5 * math.pi))
    c2 = np.empty(n)
    s2 = np.empty(n)
    key = np.empty(n, np.int64)
    for k in range(n):
        key[k] = min(int((phi[k] % math.pi) / width), nb - 1)
        c2[k], s2[k] = math.cos(2.0 * phi[k]), math.sin(2.0 * phi[k])
    order = np.argsort(key, kind="mergesort")
    beg_b = np.zeros(nb + 1, np.int64)
    for k in range(n):
        beg_b[key[k] + 1] += 1
    for b in range(nb):
        beg_b[b + 1] += beg_b[b]
    counts = np.zeros(n + 1, np.int64)
    out = np.empty(max(n, 16), np.int32)
    cand = np.empty(n, np.int32)
    k_lo = np.empty(n)
    k_hi = np.empty(n)
    for j in range(n):
        cj, sj = math.cos(phi[j]), math.sin(phi[j])
        m = 0
        for db in range(3 if nb > 2 else nb):
            b = (key[j] - 1 + db) % nb if nb > 2 else db
            for t in range(beg_b[b], beg_b[b + 1]):
                k = order[t]
                if k == j:
                    continue
                # |Δφ mod π| < angle  ⇔  cos 2Δφ > cos 2·angle
                if c2[k] * c2[j] + s2[k] * s2[j] <= cos2 - 1e-9:
                    continue
                if abs(mid[k, 0] * cj + mid[k, 1] * sj - p[j]) >= offset + slack_o:
                    continue
                ta = (starts[k, 0] - starts[j, 0]) * unit[j, 0] + (starts[k, 1]
                                                                    - starts[j, 1]) * unit[j, 1]
                tb = (ends[k, 0] - starts[j, 0]) * unit[j, 0] + (ends[k, 1]
                                                                 - starts[j, 1]) * unit[j, 1]
                cand[m] = k
                k_lo[m], k_hi[m] = min(ta, tb), max(ta, tb)
                m += 1
        # the exact growth starts only from a segment within gap of [0, length]
        lo, hi = 0.0, length[j]
        reach = False
        for i in range(m):
            if k_lo[i] <= hi + gap + slack_g and k_hi[i] >= lo - gap - slack_g:
                reach = True
                break
        fill = counts[j]
        for i in range(m if reach else 0):
            if fill >= len(out):
                grown = np.empty(2 * len(out), np.int32)
                grown[:fill] = out[:fill]
                out = grown
            out[fill] = cand[i]
            fill += 1
        out[counts[j]:fill].sort()
        counts[j + 1] = fill
    return counts, out[:counts[n]]


@njit(cache=True)
def _collinear_growth(phi: np.ndarray, p: np.ndarray, mid: np.ndarray, starts: np.ndarray,
                      ends: np.ndarray, unit: np.ndarray, length: np.ndarray, offset: float,
                      angle: float, gap: float) -> tuple[np.ndarray, np.ndarray]:
    """The extents ``(lo, hi)`` of :func:`collinear_extents` computed here in one pass, for
    maps of more than ``COLLINEAR_EXACT_MAX`` segments: the same tests in plain arithmetic
    (a product may round differently in the last bit from numpy's, at a threshold only)."""
    n = len(phi)
    nb = max(1, min(4096, int(math.pi / max(angle, 1e-9))))
    width = math.pi / nb
    cos2 = math.cos(2.0 * min(angle, 0.5 * math.pi))
    c2 = np.empty(n)
    s2 = np.empty(n)
    key = np.empty(n, np.int64)
    for k in range(n):
        key[k] = min(int((phi[k] % math.pi) / width), nb - 1)
        c2[k], s2[k] = math.cos(2.0 * phi[k]), math.sin(2.0 * phi[k])
    order = np.argsort(key, kind="mergesort")
    beg_b = np.zeros(nb + 1, np.int64)
    for k in range(n):
        beg_b[key[k] + 1] += 1
    for b in range(nb):
        beg_b[b + 1] += beg_b[b]
    lo_out = np.zeros(n)
    hi_out = length.copy()
    k_lo = np.empty(n)
    k_hi = np.empty(n)
    for j in range(n):
        cj, sj = math.cos(phi[j]), math.sin(phi[j])
        m = 0
        for db in range(3 if nb > 2 else nb):
            b = (key[j] - 1 + db) % nb if nb > 2 else db
            for t in range(beg_b[b], beg_b[b + 1]):
                k = order[t]
                if k == j or c2[k] * c2[j] + s2[k] * s2[j] <= cos2:
                    continue
                if abs(mid[k, 0] * cj + mid[k, 1] * sj - p[j]) >= offset:
                    continue
                ta = ((starts[k, 0] - starts[j, 0]) * unit[j, 0]
                      + (starts[k, 1] - starts[j, 1]) * unit[j, 1])
                tb = ((ends[k, 0] - starts[j, 0]) * unit[j, 0]
                      + (ends[k, 1] - starts[j, 1]) * unit[j, 1])
                k_lo[m], k_hi[m] = min(ta, tb), max(ta, tb)
                m += 1
        lo, hi = 0.0, length[j]
        changed = True
        while changed:
            changed = False
            for i in range(m):
                if k_lo[i] <= hi + gap and k_hi[i] >= lo - gap:
                    if k_lo[i] < lo:
                        lo, changed = k_lo[i], True
                    if k_hi[i] > hi:
                        hi, changed = k_hi[i], True
        lo_out[j], hi_out[j] = lo, hi
    return lo_out, hi_out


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
    if n > COLLINEAR_EXACT_MAX:
        lo, hi = _collinear_growth(np.asarray(phi, float), np.asarray(p, float), mid,
                                   np.asarray(line_map.starts, float),
                                   np.asarray(line_map.ends, float), unit, length, offset,
                                   angle, gap)
        return start + lo[:, None] * unit, unit, hi - lo
    # a superset of each segment's collinear ones (looser thresholds, plain arithmetic),
    # then the exact test below on those only: a map of many segments is not n² numpy work
    cand_beg, cands = _collinear_candidates(
        np.asarray(phi, float), np.asarray(p, float), mid, np.asarray(line_map.starts, float),
        np.asarray(line_map.ends, float), unit, length, offset, angle, gap)
    for j in range(n):
        cand = cands[cand_beg[j]:cand_beg[j + 1]]
        if len(cand) == 0:
            continue
        # lines are undirected: the angle between them is taken modulo π; the offset is
        # that of each segment's midpoint from line j (not of the lines at the origin,
        # which a small angle difference far from the origin would inflate)
        dphi = np.abs(np.angle(np.exp(2j * (phi[cand] - phi[j])))) / 2
        off = np.abs(mid[cand] @ np.array([np.cos(phi[j]), np.sin(phi[j])]) - p[j])
        ks = cand[(off < offset) & (dphi < angle)]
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


@njit(cache=True)
def _dilate_kernel(cells: np.ndarray, segs: np.ndarray, rows: int, cols: int, n_seg: int,
                   r: int, disc: np.ndarray, cap: int
                   ) -> tuple[np.ndarray, np.ndarray, bool]:
    """Per segment (ascending), its seeing cells grown by ``disc`` ((2r+1)², centred), in
    row-major order; the flag is False when more than ``cap`` pairs result."""
    order = np.argsort(segs, kind="mergesort")
    out_c = np.empty(cap, np.int32)
    out_s = np.empty(cap, np.int32)
    n = 0
    i = 0
    m = len(order)
    while i < m:
        j = segs[order[i]]
        e = i
        ra, rb, ca, cb = rows, -1, cols, -1
        while e < m and segs[order[e]] == j:
            q = cells[order[e]]
            qr, qc = q // cols, q % cols
            ra, rb, ca, cb = min(ra, qr), max(rb, qr), min(ca, qc), max(cb, qc)
            e += 1
        ra, rb = max(0, ra - r), min(rows, rb + r + 1)
        ca, cb = max(0, ca - r), min(cols, cb + r + 1)
        h, w = rb - ra, cb - ca
        mask = np.zeros((h, w), np.bool_)
        for t in range(i, e):
            q = cells[order[t]]
            qr, qc = q // cols - ra, q % cols - ca
            for dr in range(-r, r + 1):
                rr = qr + dr
                if rr < 0 or rr >= h:
                    continue
                for dc in range(-r, r + 1):
                    cc = qc + dc
                    if 0 <= cc < w and disc[dr + r, dc + r]:
                        mask[rr, cc] = True
        for rr in range(h):
            for cc in range(w):
                if mask[rr, cc]:
                    if n >= cap:
                        return out_c[:n], out_s[:n], False
                    out_c[n] = (rr + ra) * cols + cc + ca
                    out_s[n] = j
                    n += 1
        i = e
    return out_c[:n], out_s[:n], True


def _dilate_visibility(cells: np.ndarray, segs: np.ndarray, rows: int, cols: int, n_seg: int,
                       radius_cells: float) -> tuple[np.ndarray, np.ndarray]:
    """Grow each segment's set of seeing cells by a disc of ``radius_cells``: a segment seen
    from a cell centre is seen by a sensor anywhere near it (conservative visibility).
    Pairs grouped by segment (ascending), each segment's cells in row-major order."""
    r = int(math.floor(radius_cells))
    if r < 1 or len(cells) == 0:
        return cells, segs
    yy, xx = np.mgrid[-r:r + 1, -r:r + 1]
    disc = xx * xx + yy * yy <= radius_cells * radius_cells
    cap = 8 * len(cells) + 1024  # doubled (and the work redone) when it does not hold
    while True:
        out_c, out_s, complete = _dilate_kernel(cells.astype(np.int64), segs.astype(np.int64),
                                                rows, cols, n_seg, r, disc, cap)
        if complete:
            return out_c, out_s
        cap *= 2


def build_band_index(grid: PossibilityGrid, line_map: LineMap, config: GridConfig,
                     kind: str, max_range: float, block: int = BLOCK) -> BandIndex:
    """The band index of ``line_map`` for ``kind`` ``"laser"`` or ``"sonar"`` (frame ``map``),
    in blocks of ``block`` cells (one block as large as the grid: a scan of every segment)."""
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
        args = (grid.origin[0], grid.origin[1], grid.cell_size, rows, cols, line_map.starts,
                line_map.ends, occluder, target, float(max_range + config.range_slack),
                int(config.visibility_bins), cap)
        n_use = np.count_nonzero(occluder | target)
        if n_use > VISIBILITY_BRUTE_MAX:
            # buckets of ~VISIBILITY_BUCKET_SEGMENTS segments (2 to 32 cells a side)
            side = math.sqrt(VISIBILITY_BUCKET_SEGMENTS * rows * cols / n_use)
            cells, segs, complete = _visibility_buckets(*args, int(min(max(side, 2), 32)))
        else:
            cells, segs, complete = _visibility(*args)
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
    order, blocks, block_beg, pair_seg, pair_beg = group_by_block(
        segs, cells, dist, rows, cols, len(mats), block)
    cells, dist, signed = cells[order], dist[order], signed[order]
    start, unit, length = collinear_extents(line_map, p, phi, config.collinear_gap,
                                            config.collinear_offset,
                                            math.radians(config.collinear_angle_deg))
    if line_map.is_fuzzy:
        rho_extra = np.asarray(line_map.t_rho, float)
        theta_extra = np.abs(np.asarray(line_map.t_theta, float)[:, [2, 3]])
    else:
        rho_extra = np.zeros((len(mats), 4))
        theta_extra = np.zeros((len(mats), 2))
    return BandIndex(blocks, block_beg, pair_seg, pair_beg, cells.astype(np.int32),
                     dist.astype(np.float32), np.where(signed > 0, 1, -1).astype(np.int8),
                     phi, start, unit, length, rho_extra, theta_extra)


@njit(cache=True)
def _block_extent(bx: float, by: float, reach: float, ct: float, st: float, ends_b: np.ndarray,
                  sx: float, sy: float, ux: float, uy: float, length: float, margin: float,
                  e_mag: float) -> tuple[bool, bool]:
    """The extent check of the sensor model for every cell mass within ``reach`` [m] (per
    axis) of (bx, by) at the induced heading (cos ``ct``, sin ``st``): ``(fail, pass)``,
    ``fail`` when some observed end point projects outside [-margin, length + margin] of
    the map segment (start, unit) from every such mass, ``pass`` when both project inside
    from every one. Bounds carry a rounding slack (``e_mag`` the sum of the end points'
    absolute coordinates [m]; ``ct``, ``st`` may be off by rounding), so neither is claimed
    near a threshold (the per-cell check decides there)."""
    fail, ok = False, True
    dev = reach * (abs(ux) + abs(uy))
    for m in range(2):
        a = ct * ends_b[m, 0] - st * ends_b[m, 1] - sx
        b = st * ends_b[m, 0] + ct * ends_b[m, 1] - sy
        t = (bx + a) * ux + (by + b) * uy
        slack = 1e-9 * (abs(bx) + abs(by) + abs(a) + abs(b) + dev + length + margin + e_mag
                        + abs(sx) + abs(sy) + 1.0)
        lo, hi = t - dev - slack, t + dev + slack
        if hi < -margin or lo > length + margin:
            fail = True
        if lo < -margin or hi > length + margin:
            ok = False
    return fail, ok and not fail


@njit(cache=True)
def _sensor_model(band, geom, obs, window, mass, scratch, two):  # noqa: ANN001, ANN202
    """The union over map segments in ``window``, as compact arrays of the touched cells:
    ``(cells, o)``, ``o`` (9, n) float32 the rows height, heading, core, support, low,
    height2, heading2, core2, support2; the scratch arrays are left zero again.

    Tuples, unpacked here: ``band`` (the :class:`BandIndex` arrays, :meth:`BandIndex.arrays`),
    ``geom`` (x0, y0 [m], cell size [m], cols), ``obs`` (the observed line ρ [m], θ [rad],
    tρ (4,), heading core and support [rad], end points (2, 2), extent margin [m]),
    ``window`` (r0, r1, c0, c1), ``mass`` (sub-cell offsets x, y (cells,), spread),
    ``scratch`` ((9, cells) float32: heights, centres, cores, supports, lows and the second
    hypothesis' heights, centres, cores, supports; touched cells; (S, 16) float64
    per-segment terms; (2, S) int32 marks and the list of marked segments, marks left
    zero; (9·cells,) float32 room for ``o``). ``two``: keep a second hypothesis.
    ``cells`` and ``o`` are views of the scratch (``touched``, the room for ``o``): the
    next call overwrites them.
    Only the blocks the window overlaps are read; a cell lies in one block, where its
    segments come in ascending order, as in a scan of every segment.

    Pairs whose distance range cannot reach ρ are skipped before any other work (a bound
    looser than the exact test, which follows for the rest); a segment's terms are computed
    once per call, at its first pair that can reach ρ.
    """
    (blocks, block_beg, pair_seg, pair_beg, cell, dist, side, phi, start, unit, length,
     rho_extra, theta_extra, pair_lo, pair_hi, cos_phi, sin_phi) = band
    x0, y0, cs, cols = geom
    rho_o, theta_o, tr, k_th, s_th, ends_b, margin = obs
    r0, r1, c0, c1 = window
    off_x, off_y, spread = mass
    sc, touched, memo, marks, out = scratch
    mark, seen = marks[0], marks[1]
    s_h, s_c, s_k, s_s, s_low = sc[0], sc[1], sc[2], sc[3], sc[4]
    s_h2, s_c2, s_k2, s_s2 = sc[5], sc[6], sc[7], sc[8]
    n = 0
    n_seen = 0
    half = 0.5 * cs
    inv_cols = 1.0 / cols
    n_rows = len(off_x) // cols
    c_o, s_o = math.cos(theta_o), math.sin(theta_o)
    ex, ey = ends_b[1, 0] - ends_b[0, 0], ends_b[1, 1] - ends_b[0, 1]
    e_mag = abs(ends_b[0, 0]) + abs(ends_b[0, 1]) + abs(ends_b[1, 0]) + abs(ends_b[1, 1])
    # every pair that reaches ρ has its distance range within this of ρ + tρ (reach ≤
    # half·√2, grown by the spread), with room for rounding: a looser test than the exact one
    bound = half * 1.4142135623730951 * (1.0 + abs(spread)) + 1e-4 * (1.0 + abs(rho_o))
    pr_hi = rho_o + tr[3] + bound
    pr_lo = rho_o + tr[0] - bound
    bs, b_rows, b_cols = blocks[0], blocks[1], blocks[2]
    br1 = min((r1 - 1) // bs + 1, b_rows) if r1 > r0 else 0
    bc1 = min((c1 - 1) // bs + 1, b_cols) if c1 > c0 else 0
    for br in range(max(r0, 0) // bs, br1):
        for bc in range(max(c0, 0) // bs, bc1):
            b = br * b_cols + bc
            inside = (br * bs >= r0 and (br + 1) * bs <= r1 and bc * bs >= c0
                      and (bc + 1) * bs <= c1)
            # centre of the block's cell centres [m]; reach_b: from it to any cell's mass
            bx = x0 + (bc * bs + 0.5 * bs) * cs
            by = y0 + (br * bs + 0.5 * bs) * cs
            reach_b = -1.0
            for p in range(block_beg[b], block_beg[b + 1]):
                if pair_lo[p] > pr_hi or pair_hi[p] < pr_lo:
                    continue  # its distances cannot reach ρ
                j = pair_seg[p]
                if mark[j] == 2:
                    continue  # the observation cannot lie within j's extent (below)
                sx, sy, ux, uy, lj = start[j, 0], start[j, 1], unit[j, 0], unit[j, 1], length[j]
                # the induced rotation's cos and sin (φ_j − θ_o; the other side: negated),
                # by angle addition: a bound's input only, within rounding of the exact
                ca = cos_phi[j] * c_o + sin_phi[j] * s_o
                sa = sin_phi[j] * c_o - cos_phi[j] * s_o
                if mark[j] == 0:
                    # the two end points' positions along j differ by |R(e1 − e0)·u| from
                    # every cell: more than j's extent allows fails the check everywhere
                    span = abs((ca * ex - sa * ey) * ux + (sa * ex + ca * ey) * uy)
                    if span - 1e-9 * (1.0 + span + lj + margin) - 1e-9 * e_mag > lj + 2.0 * margin:
                        mark[j] = 2
                        seen[n_seen] = j
                        n_seen += 1
                        continue
                if reach_b < 0.0:  # the block's cell masses: centres ± the largest offset
                    mo = 0.0
                    for rr in range(br * bs, min((br + 1) * bs, n_rows)):
                        for cc in range(bc * bs, min((bc + 1) * bs, cols)):
                            mo = max(mo, abs(off_x[rr * cols + cc]), abs(off_y[rr * cols + cc]))
                    reach_b = (0.5 * (bs - 1) + mo) * cs
                # the extent check over the whole block, per side of the line: True when
                # every entry of that side fails it (skip), or passes it (no check)
                fail_p, pass_p = _block_extent(bx, by, reach_b, -ca, -sa, ends_b, sx, sy, ux,
                                               uy, lj, margin, e_mag)
                fail_m, pass_m = _block_extent(bx, by, reach_b, ca, sa, ends_b, sx, sy, ux,
                                               uy, lj, margin, e_mag)
                if fail_p and fail_m:
                    continue
                cphi, sphi = cos_phi[j], sin_phi[j]
                if mark[j] == 0:
                    mark[j] = 1
                    seen[n_seen] = j
                    n_seen += 1
                    reach = half * (abs(cphi) + abs(sphi))
                    grow = spread * reach  # the robot may be anywhere near its cell's mass
                    ta = tr[0] + rho_extra[j, 0] - grow
                    td = tr[3] + rho_extra[j, 3] + grow
                    memo[j, 0] = ta
                    memo[j, 1] = td
                    memo[j, 2] = tr[1] + rho_extra[j, 1] - grow
                    memo[j, 3] = tr[2] + rho_extra[j, 2] + grow
                    # distances of cell centres: a cell's reach wider
                    memo[j, 4] = rho_o + ta - reach
                    memo[j, 5] = rho_o + td + reach
                    memo[j, 6] = k_th + theta_extra[j, 0]
                    memo[j, 7] = s_th + theta_extra[j, 1]
                    # the induced heading of either side of the line, and its cos and sin
                    th_p = wrap(phi[j] + math.pi - theta_o)
                    th_m = wrap(phi[j] - theta_o)
                    memo[j, 10], memo[j, 11] = th_p, th_m
                    memo[j, 12], memo[j, 13] = math.cos(th_p), math.sin(th_p)
                    memo[j, 14], memo[j, 15] = math.cos(th_m), math.sin(th_m)
                lo_i, hi_i = pair_beg[p], pair_beg[p + 1]
                dband = dist[lo_i:hi_i]
                i0 = lo_i + np.searchsorted(dband, memo[j, 4])
                i1 = lo_i + np.searchsorted(dband, memo[j, 5], side="right")
                if i1 <= i0:
                    continue
                ta, td, tb, tc = memo[j, 0], memo[j, 1], memo[j, 2], memo[j, 3]
                kj, sj = memo[j, 6], memo[j, 7]
                th_p, th_m = memo[j, 10], memo[j, 11]
                ct_p, st_p, ct_m, st_m = memo[j, 12], memo[j, 13], memo[j, 14], memo[j, 15]
                for i in range(i0, i1):
                    if side[i] > 0:
                        if fail_p:
                            continue
                        check = not pass_p
                    else:
                        if fail_m:
                            continue
                        check = not pass_m
                    q = cell[i]
                    # q // cols without an integer division (the estimate is corrected)
                    qr = int(q * inv_cols)
                    while qr * cols > q:
                        qr -= 1
                    while (qr + 1) * cols <= q:
                        qr += 1
                    qc = q - qr * cols
                    if not inside and (qr < r0 or qr >= r1 or qc < c0 or qc >= c1):
                        continue
                    # distance from the cell's mass (its sub-cell position), not its centre
                    mx, my = off_x[q] * cs, off_y[q] * cs
                    d_mass = abs(side[i] * dist[i] + mx * cphi + my * sphi)
                    e = d_mass - rho_o
                    if e < tb:
                        mu = (e - ta) / max(tb - ta, 1e-12)
                    elif e > tc:
                        mu = (td - e) / max(td - tc, 1e-12)
                    else:
                        mu = 1.0
                    if mu <= 0.0:
                        continue
                    if side[i] > 0:
                        th, ct, st = th_p, ct_p, st_p
                    else:
                        th, ct, st = th_m, ct_m, st_m
                    x = x0 + (qc + 0.5) * cs + mx
                    y = y0 + (qr + 0.5) * cs + my
                    ok = True
                    for m in range(2 if check else 0):
                        px = x + ct * ends_b[m, 0] - st * ends_b[m, 1] - sx
                        py = y + st * ends_b[m, 0] + ct * ends_b[m, 1] - sy
                        t = px * ux + py * uy
                        if t < -margin or t > lj + margin:
                            ok = False
                            break
                    if not ok:
                        continue
                    if s_h[q] <= 0.0:
                        touched[n] = q
                        n += 1
                        s_h[q], s_c[q], s_k[q], s_s[q] = mu, th, kj, sj
                    elif two:
                        a = insert2(s_h[q], s_c[q], s_k[q], s_s[q], s_h2[q], s_c2[q], s_k2[q],
                                    s_s2[q], mu, th, kj, sj, 0.0)
                        s_h[q], s_c[q], s_k[q], s_s[q] = a[0], a[1], a[2], a[3]
                        s_h2[q], s_c2[q], s_k2[q], s_s2[q] = a[4], a[5], a[6], a[7]
                        if a[8] > s_low[q]:
                            s_low[q] = a[8]
                    else:
                        h, c, k, s, dropped = trap_union(s_h[q], s_c[q], s_k[q], s_s[q], mu,
                                                         th, kj, sj)
                        s_h[q], s_c[q], s_k[q], s_s[q] = h, c, k, s
                        if dropped > s_low[q]:
                            s_low[q] = dropped
    for i in range(n_seen):
        mark[seen[i]] = 0
    # views of the scratch's output buffers, valid until the next call: no new array per
    # observation (a fresh process's allocator otherwise maps and unmaps their pages anew)
    cells = touched[:n]
    o = out[:9 * n].reshape((9, n))
    for i in range(n):
        q = cells[i]
        o[0, i], o[1, i], o[2, i], o[3, i], o[4, i] = s_h[q], s_c[q], s_k[q], s_s[q], s_low[q]
        o[5, i], o[6, i], o[7, i], o[8, i] = s_h2[q], s_c2[q], s_k2[q], s_s2[q]
        s_h[q] = 0.0
        s_h2[q] = 0.0
        s_low[q] = 0.0
    return cells, o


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
        self._band_arrays: dict[str, tuple] = {}
        ncell = grid.height.size
        self._two = config.belief != "paper"
        # per cell, reset after every call: height, centre, core, support, low, and the
        # second hypothesis' height, centre, core, support; stored cell by cell (a (9,
        # cells) view of (cells, 9)), so that the kernel's reads and writes of one cell
        # fall on one or two cache lines instead of nine
        self._scratch = np.zeros((ncell, 9), np.float32).T
        self._zero_offsets = np.zeros(ncell, np.float32)
        self._touched = np.zeros(ncell, np.int32)
        self._out = np.zeros(9 * ncell, np.float32)  # room for the kernel's output rows
        # per map segment, reset after every call: its terms for this observation, a mark
        # (computed) and the list of the marked ones
        n_seg = len(line_map.starts)
        self._memo = np.zeros((n_seg, 16))
        self._marks = np.zeros((2, n_seg), np.int32)
        self._geom = (float(self.origin[0]), float(self.origin[1]), float(self.cell_size),
                      int(self.shape[1]))

    def band(self, kind: str) -> BandIndex:
        """The band index for ``"laser"`` or ``"sonar"``, built on first use (a log without
        sonar never pays for the sonar's)."""
        if kind not in self._bands:
            from .bandcache import cached_band_index  # on disk, per map and parameters

            self._bands[kind] = cached_band_index(self._grid, self._line_map, self.config, kind,
                                                  self._ranges[kind])
            self._band_arrays[kind] = self._bands[kind].arrays()
        return self._bands[kind]

    def prepare(self, segs: FuzzySegments) -> ObservedRows:
        """The sensor model's terms of every row of ``segs`` (``base_link``), for
        :meth:`kernel_args`: computed once per cycle, the same digits as row by row."""
        cfg = self.config
        n = len(segs)
        t = np.asarray(segs.t_rho, dtype=float).reshape(n, 4)
        tt = np.asarray(segs.t_theta, dtype=float).reshape(n, 4)
        v1 = np.maximum(0.5 * (t[:, 2] - t[:, 1]), cfg.rho_core_min)
        v0 = np.maximum(np.maximum(0.5 * (t[:, 3] - t[:, 0]), cfg.rho_support_min), v1)
        k_th = 0.5 * (tt[:, 2] - tt[:, 1]) + math.radians(cfg.heading_core_map_deg)
        s_th = np.maximum(0.5 * (tt[:, 3] - tt[:, 0]) + math.radians(cfg.heading_support_map_deg),
                          k_th)
        sonar = np.asarray(segs.source) == Sensor.SONAR
        extra = math.radians(cfg.sonar_heading_extra_deg)  # a sonar line's orientation is
        k_th = np.where(sonar, k_th + extra, k_th)  # its weakest part
        s_th = np.where(sonar, s_th + extra, s_th)
        ends = np.empty((n, 2, 2))
        ends[:, 0] = segs.start
        ends[:, 1] = segs.end
        # as FuzzySegments.lengths computes it (np.linalg.norm: the same digits)
        dx, dy = ends[:, 1, 0] - ends[:, 0, 0], ends[:, 1, 1] - ends[:, 0, 1]
        length = np.sqrt(dx * dx + dy * dy)
        if cfg.obs_full_length <= 0.0:
            floor = np.full(n, float(cfg.obs_floor))
        else:
            share = np.minimum(1.0, np.maximum(0.0, length / cfg.obs_full_length))
            floor = 1.0 - (1.0 - cfg.obs_floor) * share
        return ObservedRows(np.asarray(segs.rho, dtype=float), np.asarray(segs.theta, dtype=float),
                            np.ascontiguousarray(np.stack([-v0, -v1, v1, v0], axis=1)), k_th,
                            s_th, ends, cfg.extent_margin + cfg.extent_margin_rel * length,
                            floor, sonar)

    def kernel_args(self, rows: ObservedRows, i: int,
                    window: tuple[int, int, int, int] | None = None,
                    grid: PossibilityGrid | None = None) -> tuple[tuple, float]:
        """``_sensor_model``'s arguments for row ``i`` of ``rows`` (:meth:`prepare`) in
        ``window`` (default the whole grid; with ``grid``, from each cell's mass position),
        and the row's floor."""
        r0, r1, c0, c1 = window if window is not None else (0, self.shape[0], 0, self.shape[1])
        if grid is not None:
            off_x, off_y = grid.offset_x.reshape(-1), grid.offset_y.reshape(-1)
        else:
            off_x = off_y = self._zero_offsets
        kind = "sonar" if rows.sonar[i] else "laser"
        if kind not in self._band_arrays:
            self.band(kind)
        obs = (float(rows.rho[i]), float(rows.theta[i]), rows.t_rho[i], float(rows.k_th[i]),
               float(rows.s_th[i]), rows.ends[i], float(rows.margin[i]))
        return ((self._band_arrays[kind], self._geom, obs, (int(r0), int(r1), int(c0), int(c1)),
                 (off_x, off_y, float(self.config.cell_spread)),
                 (self._scratch, self._touched, self._memo, self._marks, self._out),
                 self._two),
                float(rows.floor[i]))

    def model(self, segs: FuzzySegments, i: int,
              window: tuple[int, int, int, int] | None = None,
              grid: PossibilityGrid | None = None) -> SensorModel:
        """S(·|r) of row ``i`` of ``segs`` (frame ``base_link``), evaluated in ``window``
        (rows r0..r1-1, cols c0..c1-1; default the whole grid). With ``grid``, distances
        are taken from each cell's mass position (its sub-cell offset) instead of its centre."""
        args, floor = self.kernel_args(self.prepare(segs.select(np.array([i]))), 0, window,
                                       grid)
        cells, o = _sensor_model(*args)
        cells, o = cells.copy(), o.copy()  # (views of the scratch)
        return SensorModel(cells, o[0], o[1], o[2], o[3], o[4], floor, o[5], o[6], o[7], o[8])

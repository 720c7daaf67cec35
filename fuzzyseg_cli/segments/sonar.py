"""Fuzzy segments from a ring of sonar transducers (docs/method.md §3.2), in the ``odom`` frame.

A buffer of ``n`` transducers × ``m`` readings. Each valid reading (below the range
threshold) becomes the point on the transducer's axis at the measured range, in the
odometry frame, using the robot's odometric pose at that time, and overwrites that
transducer's oldest cell. A side-looking transducer thus traces the wall it passes.

Grouping walks each transducer's readings oldest first (a transducer's consecutive
readings are consecutive cells; the walk does not run on from one transducer into the
next, whose readings lie elsewhere): accept the next point when it is closer than
``δmax`` to the last accepted one and, from the third point on, the step direction turns
by less than ``ang``; more than ``gap`` outliers in a row, or the end of the readings,
close the candidate (the direction test is against the candidate's chord by default, see
:func:`group_readings`); it becomes a segment with at least ``min_points`` readings and
``min_length`` and the walk goes on after its last point; a smaller candidate is
dropped and the walk restarts at the point after the candidate's first.

New evidence: every reading gets a sequence number. :meth:`SonarRing.extract` regroups
all buffered readings each time (so a segment grows as the robot passes the wall) but
returns only the segments that contain a reading added since the previous extraction.
A segment made only of readings that were already there adds no evidence and is not
returned again. A returned segment still counts all its readings in ``k``, old ones
included: the local map caps ``k`` when it fuses, which bounds the double counting.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .. import fuzzy
from ..config import SonarSegmentConfig
from ..errors import FuzzysegError
from ..geometry import wrap
from ..records import FuzzySegments, Sensor
from .fit import build_segments, fit_group, t1_trapezoids


def group_readings(points: np.ndarray, delta_max: float, gap: int, ang: float,
                   min_points: int, chord: bool = True) -> list[np.ndarray]:
    """The grouping walk of docs/method.md §3.2 over ordered points (N, 2) [m] of one transducer.

    ``delta_max`` [m], ``gap`` (max consecutive outliers), ``ang`` [rad]. Returns the
    index arrays of the candidate sets with at least ``min_points`` points, in order.

    The direction test, from the third point on: with ``chord=False`` (the paper's test)
    the step ``P_u → o_i`` must turn by less than ``ang`` from the step ``P_{u−1} → P_u``;
    with ``chord=True`` the direction ``P_w → o_i`` must differ by less than ``ang`` from
    the candidate's chord ``P_1 → P_u``, where ``P_w`` is the latest member at least
    ``δmax`` before ``o_i`` (``P_1`` if none is). Steps of 0.1 m with a few cm of range
    noise turn by ~20° at random, so the step test breaks a straight wall trace into
    pieces; over a baseline of ``δmax`` the noise is a few degrees, the chord's direction
    settles as the candidate grows, and a turn is still caught within ``δmax``.
    """
    pts = np.ascontiguousarray(points, dtype=float).reshape(-1, 2)
    members, offsets = _group_walk(pts, float(delta_max), int(gap), float(ang), int(min_points),
                                   bool(chord))
    return [members[offsets[g]:offsets[g + 1]] for g in range(len(offsets) - 1)]


_wrap = njit(cache=True, inline="always")(wrap)  # geometry.wrap, compiled for _group_walk


@njit(cache=True)
def _group_walk(pts: np.ndarray, delta_max: float, gap: int, ang: float, min_points: int,
                chord: bool) -> tuple[np.ndarray, np.ndarray]:
    """:func:`group_readings` compiled: the groups' member indices one after another, and
    the offsets (G + 1,) where each group starts."""
    n = pts.shape[0]
    d2 = delta_max * delta_max
    out = np.empty(n, np.int64)  # each point is in at most one kept group
    offsets = [0]
    used = 0
    members = np.empty(n, np.int64)
    i = 0
    while i < n - 1:
        members[0] = i
        m = 1
        outliers = 0
        prev_dir = 0.0
        for j in range(i + 1, n):
            u = members[m - 1]
            dx, dy = pts[j, 0] - pts[u, 0], pts[j, 1] - pts[u, 1]
            ok = dx * dx + dy * dy < d2
            direction = math.atan2(dy, dx)
            if ok and m >= 2:
                if chord:
                    p1 = members[0]
                    w = p1
                    for q in range(m - 1, -1, -1):  # latest member at least δmax behind o_j
                        v = members[q]
                        if (pts[j, 0] - pts[v, 0]) ** 2 + (pts[j, 1] - pts[v, 1]) ** 2 >= d2:
                            w = v
                            break
                    direction = math.atan2(pts[j, 1] - pts[w, 1], pts[j, 0] - pts[w, 0])
                    prev_dir = math.atan2(pts[u, 1] - pts[p1, 1], pts[u, 0] - pts[p1, 0])
                turn = _wrap(direction - prev_dir)
                ok = abs(turn) < ang
            if ok:
                members[m] = j
                m += 1
                prev_dir = direction
                outliers = 0
            else:
                outliers += 1
                if outliers > gap:
                    break
        if m >= min_points:
            out[used:used + m] = members[:m]
            used += m
            offsets.append(used)
            i = members[m - 1] + 1
        else:
            i += 1  # restart at i_next
    return out[:used].copy(), np.array(offsets, dtype=np.int64)


@njit(cache=True)
def _block_sum(a: np.ndarray, lo: int, n: int) -> float:
    """numpy's pairwise sum of ``a[lo:lo + n]`` for ``n ≤ 128``: a plain loop below 8, else
    eight accumulators combined as a tree, then the rest."""
    if n < 8:
        res = 0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - n % 8:
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(cache=True)
def _pairwise_sum(a: np.ndarray, lo: int, n: int) -> float:
    """``a[lo:lo + n].sum()`` in numpy's order (its pairwise summation of float64: blocks of
    up to 128 by :func:`_block_sum`, longer runs split in two halves, each a multiple of
    8 long but the last, and summed left + right), so that a mean here equals numpy's to
    the bit. The halving is walked with a stack, not by recursion."""
    if n <= 128:
        return _block_sum(a, lo, n)
    depth = 64
    los = np.empty(depth, np.int64)
    ns = np.empty(depth, np.int64)
    left = np.empty(depth)  # the finished left half of each open split
    has_left = np.zeros(depth, np.bool_)
    top = 0
    los[0], ns[0] = lo, n
    value = 0.0
    while True:
        # descend along left halves to a block
        while ns[top] > 128:
            n2 = ns[top] // 2
            n2 -= n2 % 8
            los[top + 1], ns[top + 1] = los[top], n2
            has_left[top + 1] = False
            top += 1
        value = _block_sum(a, los[top], ns[top])
        # climb: a finished left half starts its right half; a finished right half closes
        while True:
            if top == 0:
                return value
            parent = top - 1
            n2 = ns[parent] // 2
            n2 -= n2 % 8
            if not has_left[top]:
                # `value` is the parent's left half: go down its right half
                left[parent] = value
                los[top], ns[top] = los[parent] + n2, ns[parent] - n2
                has_left[top] = True
                break
            value = left[parent] + value
            top = parent


@njit(cache=True)
def _nan_min(a: np.ndarray) -> float:
    """``a.min()`` as numpy gives it (NaN if any element is NaN)."""
    low = a[0]
    for v in a:
        if np.isnan(v):
            return v
        if v < low:
            low = v
    return low


@njit(cache=True)
def _ring_segments(points: np.ndarray, ranges: np.ndarray, stamps_ns: np.ndarray,
                   travelled: np.ndarray, seq: np.ndarray, next_cell: np.ndarray, seen: int,
                   delta_max: float, gap: int, ang: float, min_points: int, chord: bool,
                   half_min_length: float, ox: float, oy: float, odom_travelled: float
                   ) -> tuple:
    """:meth:`SonarRing.extract`'s walk over the buffer, compiled: every transducer's readings
    oldest first, grouped (:func:`_group_walk`), the groups with a reading newer than
    ``seen`` fitted. Returns ``(fits (G, 7), k (G,), d (G,), a (G,), oldest (G,))``: the fit
    ``(ρ, θ, s, x0, y0, x1, y1)`` with ``s`` seen from ``(ox, oy)``, the readings, their mean
    range [m], the travel since the oldest [m] (≥ 0) and its stamp [ns]."""
    n_sensors, m = seq.shape
    size = n_sensors * m
    fits = np.empty((size, 7))
    k = np.empty(size, np.int64)
    d = np.empty(size)
    a = np.empty(size)
    oldest = np.empty(size, np.int64)
    count = 0
    order = np.empty(m, np.int64)
    for sensor in range(n_sensors):
        n = 0
        for j in range(m):  # oldest first
            cell = (next_cell[sensor] + j) % m
            if seq[sensor, cell] >= 0:
                order[n] = cell
                n += 1
        if n < min_points or seq[sensor, order[n - 1]] < seen:
            continue
        pts = np.empty((n, 2))
        for q in range(n):
            pts[q, 0] = points[sensor, order[q], 0]
            pts[q, 1] = points[sensor, order[q], 1]
        members, offsets = _group_walk(pts, delta_max, gap, ang, min_points, chord)
        for g in range(len(offsets) - 1):
            size_g = offsets[g + 1] - offsets[g]
            cells = np.empty(size_g, np.int64)
            newest = -1
            for q in range(size_g):
                cells[q] = order[members[offsets[g] + q]]
                newest = max(newest, seq[sensor, cells[q]])
            if newest < seen:
                continue  # nothing new since the last extraction
            xs = np.empty(size_g)
            ys = np.empty(size_g)
            for q in range(size_g):
                xs[q] = pts[members[offsets[g] + q], 0]
                ys[q] = pts[members[offsets[g] + q], 1]
            if (xs.max() - xs.min() < half_min_length
                    and ys.max() - ys.min() < half_min_length):
                continue  # cheap reject before the fit
            if size_g < 3:
                raise ValueError("a fuzzy segment needs at least 3 points")
            rho, theta, _, x0, y0, x1, y1 = fit_group(xs, ys, 0, size_g - 1)
            s = fit_group(xs - ox, ys - oy, 0, size_g - 1)[2]
            fits[count, 0] = rho
            fits[count, 1] = theta
            fits[count, 2] = s
            fits[count, 3] = x0
            fits[count, 4] = y0
            fits[count, 5] = x1
            fits[count, 6] = y1
            k[count] = size_g
            rng = np.empty(size_g)
            trav = np.empty(size_g)
            first = stamps_ns[sensor, cells[0]]
            for q in range(size_g):
                rng[q] = ranges[sensor, cells[q]]
                trav[q] = travelled[sensor, cells[q]]
                first = min(first, stamps_ns[sensor, cells[q]])
            d[count] = _pairwise_sum(rng, 0, size_g) / size_g
            since = odom_travelled - _nan_min(trav)
            a[count] = 0.0 if 0.0 > since else since
            oldest[count] = first
            count += 1
    return fits[:count], k[:count], d[:count], a[:count], oldest[:count]


@njit(cache=True)
def _add_readings(points: np.ndarray, ranges: np.ndarray, stamps_ns: np.ndarray,
                  travelled: np.ndarray, seq: np.ndarray, next_cell: np.ndarray,
                  mounts: np.ndarray, count: int, min_range: float, limit: float,
                  b_stamps: np.ndarray, b_sensor: np.ndarray, b_ranges: np.ndarray,
                  b_poses: np.ndarray, b_travelled: np.ndarray) -> tuple:
    """:meth:`SonarRing.add` of readings in order, compiled (the same arithmetic; the
    transducer indices are checked by the caller). Returns ``(count, seen, x, y)``: the
    readings added so far, whether any reading was not blanked, and the robot position of
    the last one that was not."""
    m = points.shape[1]
    seen = False
    rx = 0.0
    ry = 0.0
    for j in range(len(b_stamps)):
        rng = b_ranges[j]
        if not rng > min_range:
            continue
        x, y, yaw = b_poses[j, 0], b_poses[j, 1], b_poses[j, 2]
        seen = True
        rx, ry = x, y
        if not (np.isfinite(rng) and 0.0 < rng < limit):
            continue
        sensor = b_sensor[j]
        mx, my, myaw = mounts[sensor, 0], mounts[sensor, 1], mounts[sensor, 2]
        c, s = math.cos(yaw), math.sin(yaw)
        sx, sy, a = x + c * mx - s * my, y + s * mx + c * my, yaw + myaw
        cell = next_cell[sensor]
        points[sensor, cell, 0] = sx + rng * math.cos(a)
        points[sensor, cell, 1] = sy + rng * math.sin(a)
        ranges[sensor, cell] = rng
        stamps_ns[sensor, cell] = b_stamps[j]
        travelled[sensor, cell] = b_travelled[j]
        seq[sensor, cell] = count
        count += 1
        next_cell[sensor] = (cell + 1) % m
    return count, seen, rx, ry


class SonarRing:
    """The sonar ring buffer: ``n`` transducers × ``m`` readings, points in ``odom``."""

    def __init__(self, mounts: np.ndarray, max_range: float, config: SonarSegmentConfig,
                 min_range: float = 0.0):
        """``mounts`` (n, 3): transducer poses (x, y, yaw) in ``base_link`` [m, m, rad];
        ``max_range`` [m]: a reading at or beyond it is "no echo"; ``min_range`` [m]: a
        reading at or below it is blanked (the transducer's ringing) and skipped."""
        self.mounts = np.asarray(mounts, dtype=float).reshape(-1, 3)
        self.max_range = float(max_range)
        self.min_range = float(min_range)
        self.config = config
        if config.ang_test not in ("chord", "step"):
            raise FuzzysegError(f"parameter sonar.ang_test: {config.ang_test!r} is neither "
                                "'chord' nor 'step'")
        n, m = len(self.mounts), max(int(config.buffer_size), 1)
        self.points = np.zeros((n, m, 2))
        self.ranges = np.zeros((n, m))
        self.stamps_ns = np.zeros((n, m), dtype=np.int64)
        self.travelled = np.zeros((n, m))
        self.seq = np.full((n, m), -1, dtype=np.int64)  # -1: empty cell
        self._next = np.zeros(n, dtype=np.int64)  # cell to overwrite next (the oldest)
        self._count = 0  # readings added so far
        self._seen = 0  # readings added before the previous extraction
        self._robot = np.zeros(2)  # latest odometric robot position given to add()

    def add(self, stamp_ns: int, sensor: int, rng: float, odom_pose: np.ndarray,
            odom_travelled: float) -> None:
        """Add one reading of transducer ``sensor``: ``rng`` [m] at ``stamp_ns``, with the
        robot at ``odom_pose`` (x, y, yaw) in ``odom`` and ``odom_travelled`` [m] the
        odometric distance travelled so far. Invalid or too long readings are ignored, and
        blanked ones (at or below ``min_range``, or NaN) are skipped altogether."""
        if not rng > self.min_range:
            return
        if not 0 <= sensor < len(self.mounts):
            raise IndexError(f"sonar transducer {sensor} out of range")
        x, y, yaw = (float(v) for v in odom_pose)
        self._robot = np.array([x, y])
        limit = min(self.config.range_threshold, self.max_range)
        if not (np.isfinite(rng) and 0.0 < rng < limit):
            return
        mx, my, myaw = self.mounts[sensor]
        c, s = np.cos(yaw), np.sin(yaw)
        sx, sy, a = x + c * mx - s * my, y + s * mx + c * my, yaw + myaw
        cell = self._next[sensor]
        self.points[sensor, cell] = (sx + rng * np.cos(a), sy + rng * np.sin(a))
        self.ranges[sensor, cell] = rng
        self.stamps_ns[sensor, cell] = stamp_ns
        self.travelled[sensor, cell] = odom_travelled
        self.seq[sensor, cell] = self._count
        self._count += 1
        self._next[sensor] = (cell + 1) % self.points.shape[1]

    def add_many(self, stamps_ns: np.ndarray, sensor: np.ndarray, ranges: np.ndarray,
                 odom_poses: np.ndarray, odom_travelled: np.ndarray) -> None:
        """:meth:`add` of each reading (m,) in order: ``odom_poses`` (m, 3), compiled."""
        sensor = np.asarray(sensor, dtype=np.int64)
        ranges = np.asarray(ranges, dtype=float)
        kept = ranges > self.min_range
        if np.any(kept & ((sensor < 0) | (sensor >= len(self.mounts)))):
            for j in range(len(ranges)):  # add() raises at the bad transducer, in order
                self.add(int(stamps_ns[j]), int(sensor[j]), float(ranges[j]), odom_poses[j],
                         float(odom_travelled[j]))
            return
        limit = min(self.config.range_threshold, self.max_range)
        count, seen, x, y = _add_readings(
            self.points, self.ranges, self.stamps_ns, self.travelled, self.seq, self._next,
            self.mounts, self._count, self.min_range, float(limit),
            np.asarray(stamps_ns, dtype=np.int64), sensor, ranges,
            np.ascontiguousarray(odom_poses, dtype=float),
            np.asarray(odom_travelled, dtype=float))
        self._count = int(count)
        if seen:
            self._robot = np.array([x, y])

    def extract(self, odom_travelled: float) -> FuzzySegments:
        """Segments in ``odom`` that contain a reading newer than the last extraction.

        ``odom_travelled`` [m]: the odometric distance travelled now, for ``t3``.
        ``tρ = t1 ⊕ t2 ⊕ t3``: ``t2`` from the mean range (eq. 6), ``t3`` from the distance
        travelled since the oldest reading of the segment (eq. 7). The segments carry
        their oldest reading's stamp. ``t1``'s offset error is taken as seen from the robot's latest
        position (the segments are used in ``base_link``), not from the ``odom`` origin.
        """
        cfg = self.config
        seen, self._seen = self._seen, self._count
        ox, oy = (float(v) for v in self._robot)
        f, k_arr, d_arr, a_arr, oldest = _ring_segments(
            self.points, self.ranges, self.stamps_ns, self.travelled, self.seq, self._next,
            int(seen), float(cfg.delta_max), int(cfg.gap), float(np.deg2rad(cfg.ang_deg)),
            int(cfg.min_points), cfg.ang_test == "chord", 0.5 * cfg.min_length, ox, oy,
            float(odom_travelled))
        if len(k_arr) == 0:
            return FuzzySegments.empty()
        t2 = fuzzy.centred(cfg.k1 * d_arr, cfg.k2 * d_arr)
        t3 = fuzzy.centred(cfg.k3 * a_arr, cfg.k4 * a_arr)
        t_rho = fuzzy.tsum(t1_trapezoids(f[:, 2], k_arr, float(getattr(cfg, "rho_floor", 0.0))),
                           fuzzy.tsum(t2, t3))
        segs = build_segments(f[:, 0], f[:, 1], t_rho, f[:, 3:5], f[:, 5:7], k_arr,
                              Sensor.SONAR, oldest)
        return segs.select(segs.lengths >= cfg.min_length)

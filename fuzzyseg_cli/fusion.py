"""Fusing fuzzy segments (docs/method.md §4): collinearity, eq. 11-12, the local and global maps.

All functions work on :class:`~fuzzyseg_cli.segments.fit.FuzzySegments` in one frame
(metres, radians). Lines are undirected: ``(ρ, θ)`` and ``(−ρ, θ + π)`` are the same line,
which matters for lines through (or near) the origin.

Pair geometry (shared by :func:`collinear_pairs` and :func:`fuse_pair`): the second line is
first aligned to the first (flipped by π when the normals point apart), the mean
orientation ``φ`` is the k-weighted circular mean, and the common line direction is
``u = (−sin φ, cos φ)``. The overlap of the two segments' projections on ``u`` has a centre
``O``; each line's offset is measured along ``n = (cos φ, sin φ)`` at ``O`` (a frame rotated to
the mean orientation, at the overlap), so that a small angle difference far from the
origin does not show up as a large ρ difference.

Source of a fused segment: ``Sensor.LASER`` if either part is laser-backed, else
``Sensor.SONAR``; so ``Sensor.SONAR`` means "only sonar supports it" (the global map calls it
``glass``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from . import fusion_kernels as kernels
from . import fuzzy, geometry
from .config import Config, FusionConfig
from .errors import FuzzysegError
from .linemap import LineMap
from .records import FuzzySegments, Sensor
from .segments.fit import transform_segments

__all__ = ["collinear_pairs", "fuse_pair", "fuse_all", "LocalMap", "build_global_map",
           "line_map_to_segments", "segments_to_line_map", "theta_from_rho"]


# True: the fusion rounds run the compiled kernels of fusion_kernels.py (equal to the
# numpy functions below to the last bit, tests/test_fusion_kernels.py); False: numpy only.
COMPILED = True

# ---------------------------------------------------------------------------- helpers

def theta_from_rho(t_rho: np.ndarray, length: np.ndarray) -> np.ndarray:
    """``tθ`` from ``tρ`` (n, 4) [m] and segment length (n,) [m] by eq. 4 [rad]."""
    t_rho = np.asarray(t_rho, dtype=float)
    ell = np.maximum(np.asarray(length, dtype=float), 1e-6)
    th0 = np.arctan(2.0 * t_rho[..., 3] / ell)
    th1 = np.arctan(2.0 * t_rho[..., 2] / ell)
    return fuzzy.centred(th1, th0)


@dataclass
class _PairGeometry:
    """Geometry of pairs ``(I, J)``; see the module docstring. Arrays of shape (P,)."""

    theta2: np.ndarray  # θ_J aligned to θ_I (within ±π/2) [rad]
    phi: np.ndarray  # k-weighted mean orientation [rad]
    w1: np.ndarray  # weight of I, k_I / (k_I + k_J)
    origin: np.ndarray  # (P, 2) centre of the overlap on the mean line [m]
    off1: np.ndarray  # offset of line I along n at the origin [m]
    off2: np.ndarray  # offset of line J [m]
    sep: np.ndarray  # max distance between the lines at the ends of the overlap [m]
    gap: np.ndarray  # gap between the projections (negative: overlap length) [m]


def _pair_geometry(segs: FuzzySegments, I: np.ndarray, J: np.ndarray,
                   laser_dominates: bool = False) -> _PairGeometry:
    th1, th2 = segs.theta[I], segs.theta[J]
    r1, r2 = segs.rho[I], segs.rho[J]
    d = geometry.wrap_angle(th2 - th1)
    flip = np.abs(d) > 0.5 * np.pi
    d = np.where(flip, geometry.wrap_angle(d + np.pi), d)
    theta2 = th1 + d
    r2 = np.where(flip, -r2, r2)
    k1, k2 = segs.k[I].astype(float), segs.k[J].astype(float)
    w1 = k1 / np.maximum(k1 + k2, 1e-12)
    if laser_dominates:  # laser part with a sonar-only part: the laser part's line alone
        li, lj = segs.source[I] == Sensor.LASER, segs.source[J] == Sensor.LASER
        w1 = np.where(li & ~lj, 1.0, np.where(lj & ~li, 0.0, w1))
    phi = th1 + (1.0 - w1) * d
    cos_phi, sin_phi = np.cos(phi), np.sin(phi)
    ux, uy = -sin_phi, cos_phi  # u = (−sin φ, cos φ), in columns (np.stack costs more here)
    si, ei, sj, ej = segs.start[I], segs.end[I], segs.start[J], segs.end[J]
    a1, b1 = si[:, 0] * ux + si[:, 1] * uy, ei[:, 0] * ux + ei[:, 1] * uy
    a2, b2 = sj[:, 0] * ux + sj[:, 1] * uy, ej[:, 0] * ux + ej[:, 1] * uy
    lo = np.maximum(np.minimum(a1, b1), np.minimum(a2, b2))
    hi = np.minimum(np.maximum(a1, b1), np.maximum(a2, b2))
    sc = 0.5 * (lo + hi)
    mid = 0.25 * (si + ei + sj + ej)
    along = sc - (mid[:, 0] * ux + mid[:, 1] * uy)
    origin = np.empty_like(mid)
    origin[:, 0] = mid[:, 0] + along * ux
    origin[:, 1] = mid[:, 1] + along * uy

    def line(rho: np.ndarray, th: np.ndarray) -> Callable[[np.ndarray | float], np.ndarray]:
        # point origin + s·u + t·n on the line x cos th + y sin th = rho, solved for t
        base = rho - (origin[:, 0] * np.cos(th) + origin[:, 1] * np.sin(th))
        slope, scale = np.sin(th - phi), np.cos(th - phi)
        return lambda s: (base - s * slope) / scale

    offset1, offset2 = line(r1, th1), line(r2, theta2)
    off1, off2 = offset1(0.0), offset2(0.0)
    half = 0.5 * np.abs(hi - lo)
    sep = np.maximum(np.abs(offset1(half) - offset2(half)),
                     np.abs(offset1(-half) - offset2(-half)))
    return _PairGeometry(theta2, phi, w1, origin, off1, off2, sep, lo - hi)


def _match_scores(segs: FuzzySegments, I: np.ndarray, J: np.ndarray, config: FusionConfig
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Collinearity mask and score ``M_θ · M_ρ`` for the pairs ``(I, J)``."""
    g = _pair_geometry(segs, I, J, config.laser_dominates)
    m_th = fuzzy.angular_matching_degree(segs.theta[I], segs.t_theta[I], g.theta2,
                                         segs.t_theta[J])
    m_rho = fuzzy.matching_degree(fuzzy.shift(segs.t_rho[I], g.off1),
                                  fuzzy.shift(segs.t_rho[J], g.off2))
    ok = (m_th > config.eps_theta) & (m_rho > config.eps_rho) & (g.gap <= config.gap)
    return ok, m_th * m_rho


def _candidates(segs: FuzzySegments, config: FusionConfig,
                active: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Pairs i < j that can be collinear by a cheap bound (orientation, distance).

    With ``active`` only pairs with at least one active segment are returned.
    """
    n = len(segs)
    if n < 2:
        e = np.zeros(0, dtype=np.int64)
        return e, e
    I, J = np.triu_indices(n, 1)
    if active is not None:
        keep = active[I] | active[J]
        I, J = I[keep], J[keep]
    d = np.abs(geometry.wrap_angle(segs.theta[J] - segs.theta[I]))
    d = np.minimum(d, np.pi - d)  # undirected lines
    reach = np.minimum(segs.t_theta[I, 3] + segs.t_theta[J, 3], np.radians(config.max_angle_deg))
    keep = d < reach
    I, J = I[keep], J[keep]
    # endpoints' bounding boxes within gap + offset supports
    lo1 = np.minimum(segs.start[I], segs.end[I])
    hi1 = np.maximum(segs.start[I], segs.end[I])
    lo2 = np.minimum(segs.start[J], segs.end[J])
    hi2 = np.maximum(segs.start[J], segs.end[J])
    slack = (config.gap + segs.t_rho[I, 3] + segs.t_rho[J, 3])[:, None]
    keep = np.all((lo1 <= hi2 + slack) & (lo2 <= hi1 + slack), axis=1)
    return I[keep], J[keep]


def _scored_pairs(segs: FuzzySegments, config: FusionConfig,
                  active: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    I, J = _candidates(segs, config, active)
    if len(I) == 0:
        return np.zeros((0, 2), dtype=np.int64), np.zeros(0)
    ok, score = _match_scores(segs, I, J, config)
    return np.stack([I[ok], J[ok]], axis=-1), score[ok]


# ---------------------------------------------------------------------------- public API

def collinear_pairs(segs: FuzzySegments, config: FusionConfig) -> np.ndarray:
    """Index pairs ``(i, j)``, ``i < j``, of collinear segments (docs/method.md §4), shape (P, 2).

    Collinear: ``M(θi+tθi, θj+tθj) > eps_theta``, ``M(ρi+tρi, ρj+tρj) > eps_rho`` with the
    offsets compared at the overlap, and projections overlapping or within ``gap`` [m].
    """
    return _scored_pairs(segs, config)[0]


def _scored_pairs_compiled(segs: FuzzySegments, config: FusionConfig,
                           active: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_scored_pairs` by the compiled kernel (same pairs, order and scores)."""
    if len(segs) < 2:
        return np.zeros((0, 2), dtype=np.int64), np.zeros(0)
    use_active = active is not None
    act = active if use_active else np.zeros(0, dtype=bool)
    return kernels.scored_pairs(segs.rho, segs.theta, segs.t_rho, segs.t_theta, segs.start,
                                segs.end, segs.k, segs.source, act, use_active,
                                float(np.radians(config.max_angle_deg)), float(config.gap),
                                float(config.eps_theta), float(config.eps_rho),
                                bool(config.laser_dominates))


def _fuse_pairs_compiled(segs: FuzzySegments, I: np.ndarray, J: np.ndarray,
                         config: FusionConfig, k_cap: int | None = None) -> FuzzySegments:
    """:func:`_fuse_pairs` by the compiled kernel (same segments to the last bit)."""
    k_cap = config.k_cap if k_cap is None else k_cap
    rho, theta, t_rho, start, end, length = kernels.fuse_pairs(
        segs.rho, segs.theta, segs.t_rho, segs.start, segs.end, segs.k, segs.source, I, J,
        bool(config.laser_dominates), float(config.widen_gain))
    t_theta = theta_from_rho(t_rho, length)  # numpy's arctan (see fusion_kernels)
    laser_backed = (segs.source[I] == Sensor.LASER) | (segs.source[J] == Sensor.LASER)
    source = np.where(laser_backed, Sensor.LASER, Sensor.SONAR)
    return FuzzySegments(rho, theta, t_rho, t_theta, start, end,
                         np.minimum(segs.k[I] + segs.k[J], k_cap).astype(segs.k.dtype),
                         source.astype(segs.source.dtype),
                         np.minimum(segs.oldest_ns[I], segs.oldest_ns[J]))


def _fuse_pairs(segs: FuzzySegments, I: np.ndarray, J: np.ndarray, config: FusionConfig,
                k_cap: int | None = None) -> FuzzySegments:
    """Fuse the pairs ``(I[p], J[p])`` into one segment each (eq. 11-12), vectorised."""
    k_cap = config.k_cap if k_cap is None else k_cap
    g = _pair_geometry(segs, I, J, config.laser_dominates)
    w1 = g.w1
    w2 = 1.0 - w1
    n = np.stack([np.cos(g.phi), np.sin(g.phi)], axis=-1)
    point = g.origin + (w1 * g.off1 + w2 * g.off2)[:, None] * n
    rho = (point * n).sum(1)
    # endpoints: extreme projections of the four endpoints on the new line
    u = np.stack([-n[:, 1], n[:, 0]], axis=-1)
    pts = np.stack([segs.start[I], segs.end[I], segs.start[J], segs.end[J]], axis=1)  # (P,4,2)
    s = (pts * u[:, None, :]).sum(2)
    if config.laser_dominates:
        # a laser-backed part with a sonar-only one: the ends come from the laser part
        li, lj = segs.source[I] == Sensor.LASER, segs.source[J] == Sensor.LASER
        use = np.stack([~lj | li, ~lj | li, ~li | lj, ~li | lj], axis=1)
        lo = np.where(use, s, np.inf).min(1)
        hi = np.where(use, s, -np.inf).max(1)
    else:
        lo, hi = s.min(1), s.max(1)
    base = point - (point * u).sum(1)[:, None] * u  # foot of the normal from the origin
    start = base + lo[:, None] * u
    end = base + hi[:, None] * u
    flip = rho < 0
    theta = geometry.wrap_angle(np.where(flip, g.phi + np.pi, g.phi))
    rho = np.abs(rho)
    k1, k2 = segs.k[I], segs.k[J]
    # each part's set re-centred on the fused line is widened by its distance from it
    # (w2·sep for part 1, w1·sep for part 2); their k-weighted mean adds 2·w1·w2·sep
    widen = config.widen_gain * 2.0 * w1 * w2 * g.sep
    t_rho = (w1[:, None] * segs.t_rho[I] + w2[:, None] * segs.t_rho[J]
             + fuzzy.centred(widen, widen))
    length = hi - lo
    t_theta = theta_from_rho(t_rho, length)
    laser_backed = (segs.source[I] == Sensor.LASER) | (segs.source[J] == Sensor.LASER)
    source = np.where(laser_backed, Sensor.LASER, Sensor.SONAR)
    return FuzzySegments(rho, theta, t_rho, t_theta, start, end,
                         np.minimum(k1 + k2, k_cap).astype(segs.k.dtype),
                         source.astype(segs.source.dtype),
                         np.minimum(segs.oldest_ns[I], segs.oldest_ns[J]))


def fuse_pair(segs: FuzzySegments, i: int, j: int, config: FusionConfig) -> FuzzySegments:
    """Fuse segments ``i`` and ``j`` of ``segs`` into one fuzzy segment (eq. 11-12).

    ``θ``: k-weighted circular mean; ``ρ``: k-weighted mean of the offsets measured at the
    overlap; endpoints: extreme projections of the four endpoints; ``k = min(k1+k2, k_cap)``;
    ``tρ``: k-weighted mean of ``tρ1, tρ2`` ⊕ ``widen_gain × 2·w1·w2·d`` (``w = k / (k1+k2)``)
    where ``d`` [m] is the largest distance between the two lines at the ends of their
    overlap: the k-weighted mean of each part's set re-centred on the fused line and widened
    by its distance from it, so that it keeps covering both parts. With a k cap this acts as
    a moving average, so repeated fusion converges (the widening does not pile up).
    ``tθ`` by eq. 4.
    """
    if not (0 <= i < len(segs) and 0 <= j < len(segs)) or i == j:
        raise FuzzysegError(f"fuse_pair: bad indices {i}, {j} for {len(segs)} segments")
    return _fuse_pairs(segs, np.array([i]), np.array([j]), config)


def _fuse_all_tracked(segs: FuzzySegments, config: FusionConfig,
                      tags: dict[str, tuple[np.ndarray, np.ufunc]] | None = None,
                      active: np.ndarray | None = None, k_cap: int | None = None
                      ) -> tuple[FuzzySegments, dict[str, np.ndarray]]:
    """:func:`fuse_all`, carrying per-segment ``tags`` through the fusions.

    ``tags`` maps a name to ``(values (n,), combine)``: ``combine`` (``np.maximum``,
    ``np.add``, ``np.logical_or``) gives a fused segment's value from
    its two parts'. With ``active`` (bool (n,)) only pairs touching an active segment are
    tried; a fused segment is active in the next round.
    """
    tags = dict(tags or {})
    vals = {name: np.asarray(v).copy() for name, (v, _) in tags.items()}
    act = None if active is None else np.asarray(active, dtype=bool).copy()
    for _ in range(max(len(segs), 1)):  # each round removes at least one segment
        if COMPILED:
            pairs, score = _scored_pairs_compiled(segs, config, act)
        else:
            pairs, score = _scored_pairs(segs, config, act)
        if len(pairs) == 0:
            break
        order = np.argsort(-score, kind="stable")
        if COMPILED:
            I, J, used = kernels.greedy_disjoint(pairs, order, len(segs))
            fused = _fuse_pairs_compiled(segs, I, J, config, k_cap)
        else:
            used = np.zeros(len(segs), dtype=bool)
            pick_i, pick_j = [], []
            for p in order:
                i, j = pairs[p]
                if not (used[i] or used[j]):
                    used[i] = used[j] = True
                    pick_i.append(i)
                    pick_j.append(j)
            I, J = np.array(pick_i), np.array(pick_j)
            fused = _fuse_pairs(segs, I, J, config, k_cap)
        rest = ~used
        segs = FuzzySegments.concat([segs.select(rest), fused])
        for name, (_, combine) in tags.items():
            v = vals[name]
            vals[name] = np.concatenate([v[rest], combine(v[I], v[J])])
        if act is not None:
            act = np.concatenate([act[rest], np.ones(len(I), dtype=bool)])
    return segs, vals


def fuse_all(segs: FuzzySegments, config: FusionConfig) -> FuzzySegments:
    """Fuse collinear pairs until none is left; the best-matching pairs go first.

    Each round fuses a set of disjoint pairs chosen greedily by ``M_θ · M_ρ``, so the
    number of segments falls every round and the loop always ends.
    """
    return _fuse_all_tracked(segs, config)[0]


def _dense_enough(segs: FuzzySegments, config: FusionConfig) -> np.ndarray:
    """Segments whose readings lie on average at most ``max_spacing`` [m] apart."""
    return segs.lengths <= config.max_spacing * np.maximum(segs.k - 1, 1)


# ---------------------------------------------------------------------------- local map

class LocalMap:
    """The local fuzzy segment map (docs/method.md §4), kept in the odometric frame ``odom``.

    Each cycle the localizer calls :meth:`insert` with the new segments (in ``odom``) and
    the odometer reading, then :meth:`observations` for the segments that received new
    evidence, in ``base_link``.
    """

    def __init__(self, config: FusionConfig) -> None:
        self.config = config
        self._segs = FuzzySegments.empty()
        self._fresh = np.zeros(0, dtype=bool)  # received new evidence since observations()
        self._updated_at = np.zeros(0)  # odometer reading of the last new evidence [m]
        self._odometer: float | None = None

    @property
    def segments(self) -> FuzzySegments:
        """All kept segments, in ``odom``."""
        return self._segs

    def __len__(self) -> int:
        return len(self._segs)

    def insert(self, new: FuzzySegments, odom_travelled: float) -> None:
        """Add ``new`` segments (frame ``odom``) and fuse them with what is kept.

        ``odom_travelled`` [m] is the odometer: the total distance travelled by odometry
        since the start (monotone; not the increment). Kept segments first get the
        dead-reckoning growth ``t3(Δa)`` for the travel ``Δa`` since the previous call.
        Every new segment, and every segment fused with one, is marked as new evidence.
        """
        cfg = self.config
        now = float(odom_travelled)
        delta = 0.0 if self._odometer is None else max(now - self._odometer, 0.0)
        self._odometer = now if self._odometer is None else max(now, self._odometer)
        kept = self._segs
        if len(kept) and delta > 0:
            grow = fuzzy.centred(cfg.inflate_core_per_m * delta, cfg.inflate_support_per_m * delta)
            kept.t_rho = kept.t_rho + grow
            kept.t_theta = theta_from_rho(kept.t_rho, kept.lengths)
        new = new.select(_dense_enough(new, cfg))
        segs = FuzzySegments.concat([kept, new])
        fresh = np.concatenate([self._fresh, np.ones(len(new), dtype=bool)])
        updated = np.concatenate([self._updated_at, np.full(len(new), now)])
        active = np.concatenate([np.zeros(len(kept), dtype=bool), np.ones(len(new), dtype=bool)])
        segs, vals = _fuse_all_tracked(segs, cfg, {"fresh": (fresh, np.logical_or),
                                                  "updated": (updated, np.maximum)}, active=active)
        fresh, updated = vals["fresh"], vals["updated"]
        keep = ((now - updated <= cfg.max_travel) & (segs.t_rho[:, 3] <= cfg.max_t_rho)
                & (segs.lengths >= cfg.min_length))
        self._segs = segs.select(keep)
        self._fresh = fresh[keep]
        self._updated_at = updated[keep]

    def observations(self, odom_pose: np.ndarray) -> FuzzySegments:
        """Segments with new evidence since the last call, in ``base_link`` at ``odom_pose``.

        ``odom_pose`` (3,) is the robot's pose (x, y, yaw) in ``odom``. Clears the marks.
        """
        out = transform_segments(self._segs.select(self._fresh), geometry.inverse(odom_pose))
        self._fresh = np.zeros(len(self._segs), dtype=bool)
        return out


# ---------------------------------------------------------------------------- global map

def line_map_to_segments(m: LineMap) -> FuzzySegments:
    """A fuzzy :class:`LineMap` as :class:`FuzzySegments` (frame ``map``).

    A plain map gets crisp lines (zero-width trapezoids) and ``k = 1``; ``glass`` and
    ``dark`` segments count as sonar-only, ``wall`` as laser-backed.
    """
    n = len(m)
    if m.is_fuzzy:
        rho, theta = np.asarray(m.rho, float), np.asarray(m.theta, float)
        t_rho, t_theta = np.asarray(m.t_rho, float), np.asarray(m.t_theta, float)
        k = np.asarray(m.k, dtype=np.int64)
    else:
        rho, theta = geometry.line_from_endpoints(m.starts, m.ends)
        t_rho, t_theta = np.zeros((n, 4)), np.zeros((n, 4))
        k = np.ones(n, dtype=np.int64)
    source = np.where(m.materials == "wall", Sensor.LASER, Sensor.SONAR).astype(np.int8)
    return FuzzySegments(rho, theta, t_rho, t_theta, m.starts.copy(), m.ends.copy(), k, source,
                         np.zeros(n, dtype=np.int64))


def segments_to_line_map(segs: FuzzySegments, frame_id: str = "map") -> LineMap:
    """Fuzzy segments as a fuzzy :class:`LineMap`: ``wall`` if laser-backed, else ``glass``."""
    mats = np.where(segs.source == Sensor.LASER, "wall", "glass")
    return LineMap(segs.start.copy(), segs.end.copy(), mats, frame_id, segs.rho.copy(),
                   segs.theta.copy(), segs.t_rho.copy(), segs.t_theta.copy(),
                   segs.k.astype(np.int64))


def _clip_by_laser(sonar: FuzzySegments, laser: FuzzySegments, config: FusionConfig
                   ) -> FuzzySegments:
    """The parts of sonar-only ``sonar`` segments that no collinear ``laser`` segment covers.

    A laser segment collinear with a sonar one (the collinearity test of :func:`collinear_pairs`)
    covers its projection on the sonar line, grown by ``global_sonar_margin`` [m] at both ends
    (the sonar cone smears a wall's end). What is left of each sonar segment becomes pieces
    on its line with its ``tρ``, ``k`` shared by length and ``tθ`` by eq. 4; pieces shorter
    than ``global_min_length`` [m] are dropped. Same frame for both inputs.
    """
    ns, nl = len(sonar), len(laser)
    if ns == 0 or nl == 0:
        return sonar
    both = FuzzySegments.concat([sonar, laser])
    I = np.repeat(np.arange(ns), nl)
    J = ns + np.tile(np.arange(nl), ns)
    ok, _ = _match_scores(both, I, J, config)
    ok = ok.reshape(ns, nl)
    pieces: list[FuzzySegments] = []
    for i in range(ns):
        p, q = sonar.start[i], sonar.end[i]
        ell = float(np.linalg.norm(q - p))
        u = (q - p) / max(ell, 1e-12)
        free = [(0.0, ell)]
        for j in np.flatnonzero(ok[i]):
            a = float((laser.start[j] - p) @ u)
            b = float((laser.end[j] - p) @ u)
            lo = min(a, b) - config.global_sonar_margin
            hi = max(a, b) + config.global_sonar_margin
            free = [(x0, x1) for s0, s1 in free
                    for x0, x1 in ((s0, min(s1, lo)), (max(s0, hi), s1)) if x1 > x0]
        for s0, s1 in free:
            if s1 - s0 < config.global_min_length:
                continue
            piece = sonar.select(np.array([i]))
            piece.start = (p + s0 * u)[None]
            piece.end = (p + s1 * u)[None]
            piece.k = np.maximum(np.round(piece.k * (s1 - s0) / max(ell, 1e-12)), 1
                                 ).astype(sonar.k.dtype)
            piece.t_theta = theta_from_rho(piece.t_rho, piece.lengths)
            pieces.append(piece)
    return FuzzySegments.concat(pieces) if pieces else FuzzySegments.empty()


def build_global_map(log, poses, config: Config, sensors: tuple[str, ...] = ("laser", "sonar"),
                     progress: Callable[[int, int], None] | None = None) -> LineMap:
    """One fuzzy segment map of the whole log, in ``map`` (``fuzzyseg map``).

    ``log`` is a :class:`records.Log`; ``poses`` a :class:`records.PoseTrack` of base_link in
    ``map`` (ground truth, odometry or an estimate). Laser segments are extracted with
    ``laser.n_min = global_laser_n_min`` (the rest of ``config`` as given). Every
    extraction's segments are placed with the pose interpolated at its stamp, widened by
    the placement trapezoid (``place_core``, ``place_support``), and fused incrementally
    into the map. Kept at the end: segments from ≥ ``global_min_obs`` extractions,
    ≥ ``global_min_k`` readings and ≥ ``global_min_length`` long. Materials: ``wall``
    laser-backed, ``glass`` sonar only.

    With ``global_sonar_layer`` the sonar-only segments are also fused among themselves in a
    layer of their own; the map's ``glass`` segments are that layer's supported segments
    minus what the collinear laser-backed segments cover (see :func:`_clip_by_laser`). In
    the joint fusion a laser wall collinear with a glass pane (a window in a wall) absorbs
    the pane's sonar evidence and, as the laser dominates, drops its extent.
    """
    from .segments import segments_from_log

    if poses is None or len(poses) < 2:
        raise FuzzysegError("map: the chosen pose track has fewer than two poses")
    cfg = config.fusion

    def extracting(done: int, total: int) -> None:
        if progress is not None:
            progress(done, 2 * total)

    from .segments import median_scan_step

    n_min = cfg.global_laser_n_min
    if median_scan_step(log) > cfg.sparse_step:  # a sparse log (config: fusion.sparse_step)
        n_min = max(n_min, config.laser.n_min)
    ext_config = dataclasses.replace(config, laser=dataclasses.replace(config.laser, n_min=n_min))
    stamps, laser, sonar = segments_from_log(log, ext_config, sensors=sensors,
                                             progress=extracting)
    n_total = len(stamps)
    pose_at, _, inside = geometry.interpolate_track(poses.stamps_ns, poses.poses, stamps)
    place_t = fuzzy.centred(cfg.place_core, cfg.place_support)

    def fuse_in(m: FuzzySegments, obs: np.ndarray, placed: FuzzySegments
                ) -> tuple[FuzzySegments, np.ndarray]:
        both = FuzzySegments.concat([m, placed])
        active = np.concatenate([np.zeros(len(m), bool), np.ones(len(placed), bool)])
        cnt = np.concatenate([obs, np.ones(len(placed), dtype=np.int64)])
        m, vals = _fuse_all_tracked(both, cfg, {"obs": (cnt, np.add)}, active=active,
                                    k_cap=cfg.global_k_cap)
        return m, vals["obs"]

    # m: laser and sonar fused together (laser dominates); glass: sonar-only segments fused
    # among themselves, so that a laser wall collinear with a glass pane cannot absorb it
    m, obs = FuzzySegments.empty(), np.zeros(0, dtype=np.int64)
    glass, glass_obs = FuzzySegments.empty(), np.zeros(0, dtype=np.int64)
    for i in range(n_total):
        segs = FuzzySegments.concat([laser[i], sonar[i]])
        segs = segs.select(_dense_enough(segs, cfg))
        if len(segs) and inside[i]:
            placed = transform_segments(segs, pose_at[i])
            placed.t_rho = placed.t_rho + place_t
            placed.t_theta = theta_from_rho(placed.t_rho, placed.lengths)
            m, obs = fuse_in(m, obs, placed)
            if cfg.global_sonar_layer and np.any(placed.source != Sensor.LASER):
                glass, glass_obs = fuse_in(glass, glass_obs,
                                           placed.select(placed.source != Sensor.LASER))
        if progress is not None:
            progress(n_total + i + 1, 2 * n_total)

    def supported(m: FuzzySegments, obs: np.ndarray) -> np.ndarray:
        return ((obs >= cfg.global_min_obs) & (m.k >= cfg.global_min_k)
                & (m.lengths >= cfg.global_min_length))

    m = m.select(supported(m, obs))
    if cfg.global_sonar_layer:
        walls = m.select(m.source == Sensor.LASER)
        glass = _clip_by_laser(glass.select(supported(glass, glass_obs)), walls, cfg)
        m = FuzzySegments.concat([walls, glass])
    if len(m) == 0:
        raise FuzzysegError("map: no segment has enough support (try other sensors or poses)")
    return segments_to_line_map(m, poses.frame_id or "map")

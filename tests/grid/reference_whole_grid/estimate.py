"""Defuzzification (docs/method.md §5 "Output"): pose, reliability, convergence, uncertainty box.

Never changes the belief.

* Pose: centre of gravity (weights h, at each cell's mass position) of the region of
  highest possibility: the connected blob of cells with ``h ≥ peak_threshold · max h``
  holding the maximum; heading = circular mean of their trapezoid centres (weights h).
  **Tracking** (with a ``prior``, the previous estimate moved by odometry): when that
  pose lies more than ``track_radius`` from the prior or turned more than
  ``track_angle_deg`` from it, and top cells within ``track_radius`` of the prior hold its
  heading, the pose is the centre of gravity of those cells instead. Every top cell is
  (nearly) fully possible, so this only breaks the tie a plateau leaves: along a
  corridor, whose walls say nothing of the position along it nor of which way along it
  the robot faces, the centre of the whole plateau can be metres from the robot (or
  face backwards), while the pose the motion leads to is one of its points.
  Reliability, convergence and box are unchanged: they still report the plateau.
* Rival: the highest cell farther than ``rival_distance`` from that blob.
* Reliability = ``(max h − max(max b, rival)) · min(1, peak_area_ref / blob area)``: high
  only when the blob clearly beats the bias and every other place, *and* is small.
* Converged: reliability ≥ ``reliability_threshold``, the blob fits in a ``blob_size`` ×
  ``blob_size`` square, and no rival reaches ``rival_ratio · max h`` (two separated blobs, as
  in a symmetric building, are not converged, however high each is).
* Box: the x/y extent (cell edges, plus one cell) of the cells whose possibility
  ``max(b, h)`` reaches ``box_threshold``, and the smallest heading interval holding
  every heading whose possibility reaches it (the complement of the largest gap on the
  circle; 2π if any cell's bias reaches it, or the heading sets cover the circle).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from fuzzyseg_cli.config import GridConfig
from fuzzyseg_cli.geometry import wrap_angle
from fuzzyseg_cli.grid.belief import FULL, PossibilityGrid
from fuzzyseg_cli.grid.estimate import _follow  # the package's tracking rule (see estimate())

_BINS = 720  # heading bins of the box's interval (0.5°)


@dataclass(frozen=True)
class Estimate:
    """The defuzzified belief at one cycle, in ``map``.

    ``pose`` (3,) (x [m], y [m], θ [rad]); ``reliability`` in [0, 1]; ``converged``;
    the uncertainty box ``box_x``, ``box_y`` (2,) [m] and ``box_theta`` (2,) [rad] (a
    heading interval ``[lo, hi]`` may wrap across ±π; ``hi − lo = 2π`` means any heading).
    """

    pose: np.ndarray
    reliability: float
    converged: bool
    box_x: np.ndarray
    box_y: np.ndarray
    box_theta: np.ndarray


def heading_interval(centres: np.ndarray, half_widths: np.ndarray) -> tuple[float, float]:
    """Smallest interval ``(lo, hi)`` [rad] on the circle holding every ``centre ± half_width``.

    ``hi − lo = 2π`` when they cover the circle. ``lo`` in [-π, π), ``hi`` may exceed π.
    """
    if len(centres) == 0:
        return -math.pi, math.pi
    if np.any(half_widths >= FULL - 1e-6):
        return -math.pi, math.pi
    step = 2 * math.pi / _BINS
    lo = np.floor((centres - half_widths + math.pi) / step).astype(np.int64)
    hi = np.floor((centres + half_widths + math.pi) / step).astype(np.int64)
    cover = np.zeros(_BINS + 1, np.int64)
    lo_m, n_b = lo % _BINS, hi - lo + 1
    full = n_b >= _BINS
    if np.any(full):
        return -math.pi, math.pi
    end = lo_m + n_b
    wraps = end > _BINS
    np.add.at(cover, lo_m, 1)
    np.add.at(cover, np.minimum(end, _BINS), -1)
    np.add.at(cover, np.zeros(int(wraps.sum()), np.int64), 1)
    np.add.at(cover, end[wraps] - _BINS, -1)
    covered = np.cumsum(cover[:_BINS]) > 0
    if covered.all():
        return -math.pi, math.pi
    # largest run of uncovered bins on the circle
    free = ~covered
    start0 = int(np.argmax(~free))  # a covered bin: rotate so the sequence starts covered
    rolled = np.roll(free, -start0)
    best_len, best_end, run = 0, 0, 0
    for i, f in enumerate(rolled):
        run = run + 1 if f else 0
        if run > best_len:
            best_len, best_end = run, i
    gap_hi = (best_end + start0) % _BINS  # last free bin of the gap
    first_cov = (gap_hi + 1) % _BINS
    lo_a = -math.pi + first_cov * step
    width = (_BINS - best_len) * step
    return lo_a, lo_a + width


def _mass_positions(grid: PossibilityGrid, rr: np.ndarray, cc: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Where the mass of cells (rr, cc) sits [m]: cell centres plus sub-cell offsets."""
    xs, ys = grid.cell_centres()
    cs = grid.cell_size
    return xs[cc] + cs * grid.offset_x[rr, cc], ys[rr] + cs * grid.offset_y[rr, cc]


def _headings(grid: PossibilityGrid, rr: np.ndarray, cc: np.ndarray, ref: float,
              level: float) -> tuple[np.ndarray, np.ndarray]:
    """Per cell (rr, cc): the heading centre [rad] and core half-width of the hypothesis
    nearer ``ref`` among the first one and a second one reaching ``level``."""
    th = grid.heading[rr, cc].astype(float)
    core = grid.core[rr, cc].astype(float)
    alt = grid.height2[rr, cc] >= level
    if alt.any():
        th2 = grid.heading2[rr, cc].astype(float)
        closer = alt & (np.abs(wrap_angle(th2 - ref)) < np.abs(wrap_angle(th - ref)))
        th = np.where(closer, th2, th)
        core = np.where(closer, grid.core2[rr, cc].astype(float), core)
    return th, core


def _centre(grid: PossibilityGrid, rr: np.ndarray, cc: np.ndarray, px: np.ndarray,
            py: np.ndarray, theta_if_vague: float, level: float = 2.0
            ) -> tuple[float, float, float]:
    """Centre of gravity (weights h) of cells (rr, cc) at mass positions (px, py), and the
    circular mean of their heading centres leaving out vague cells (``theta_if_vague``
    when all are vague) [m, m, rad]. A cell whose second hypothesis reaches ``level`` gives
    the heading of the one nearer ``theta_if_vague``."""
    w = grid.height[rr, cc].astype(float)
    x, y = float((w * px).sum() / w.sum()), float((w * py).sum() / w.sum())
    th, core = _headings(grid, rr, cc, theta_if_vague, level)
    wt = w * (core < FULL)
    if wt.sum() <= 0:
        return x, y, theta_if_vague
    return x, y, float(math.atan2((wt * np.sin(th)).sum(), (wt * np.cos(th)).sum()))


def estimate(grid: PossibilityGrid, config: GridConfig, prior: np.ndarray | None = None
             ) -> Estimate:
    """The :class:`Estimate` of ``grid`` (frame ``map``).

    ``prior`` (3,): the previous estimate moved by odometry, for tracking (module docstring).
    """
    h = grid.height
    cs = grid.cell_size
    xs, ys = grid.cell_centres()
    hmax = float(h.max())
    bmax = float(grid.bias.max())
    top = h >= config.peak_threshold * max(hmax, 1e-12)
    # the region of highest possibility: the connected blob of top cells holding the maximum
    # (cells up to one cell apart belong to one blob: a plateau one cell wide along a
    # corridor dips below the threshold here and there without being two hypotheses)
    labels, _ = ndimage.label(ndimage.binary_dilation(top, np.ones((3, 3), bool)),
                              structure=np.ones((3, 3), bool))
    r_max, c_max = np.unravel_index(int(np.argmax(h)), h.shape)
    rr, cc = np.nonzero(top & (labels == labels[r_max, c_max]))
    px, py = _mass_positions(grid, rr, cc)
    level = config.peak_threshold * max(hmax, 1e-12)  # a second hypothesis this high counts
    x, y, theta = _centre(grid, rr, cc, px, py, float(grid.heading[r_max, c_max]), level)
    # a rival: the highest cell farther than rival_distance from the blob
    reach = int(math.ceil(config.rival_distance / cs))
    rows, cols = h.shape
    rest = h.copy()
    rest[max(0, rr.min() - reach):min(rows, rr.max() + reach + 1),
         max(0, cc.min() - reach):min(cols, cc.max() + reach + 1)] = 0.0
    rival = float(rest.max())
    area = len(rr) * cs * cs
    reliability = max(0.0, hmax - max(bmax, rival)) * min(1.0, config.peak_area_ref
                                                           / max(area, 1e-12))
    compact = (px.max() - px.min() + cs <= config.blob_size + 1e-9
               and py.max() - py.min() + cs <= config.blob_size + 1e-9)
    converged = bool(reliability >= config.reliability_threshold and compact
                     and rival < config.rival_ratio * hmax)
    # box
    thr = config.box_threshold
    inbox = (h >= thr) | (grid.bias >= thr)
    br, bc = np.nonzero(inbox)
    box_x = np.array([xs[bc].min() - 1.5 * cs, xs[bc].max() + 1.5 * cs])  # one cell of slack
    box_y = np.array([ys[br].min() - 1.5 * cs, ys[br].max() + 1.5 * cs])
    if bmax >= thr:
        box_t = (-math.pi, math.pi)
    else:
        hr, hc = np.nonzero(h >= thr)
        hr2, hc2 = np.nonzero(grid.height2 >= thr)
        hh = np.concatenate([h[hr, hc], grid.height2[hr2, hc2]]).astype(float)
        k = np.concatenate([grid.core[hr, hc], grid.core2[hr2, hc2]]).astype(float)
        s = np.concatenate([grid.support[hr, hc], grid.support2[hr2, hc2]]).astype(float)
        alpha = np.clip(thr / hh, 0.0, 1.0)
        half = np.where(k >= FULL, FULL, s - alpha * (s - k))
        box_t = heading_interval(np.concatenate([grid.heading[hr, hc], grid.heading2[hr2, hc2]]
                                                ).astype(float), half)
    # tracking is not a whole-grid stage: the reference takes the package's own rule
    # (issue #13 changed it after this copy was made), so the test compares the rest
    if prior is not None and config.track_radius > 0:
        x, y, theta, converged = _follow(grid, config, np.asarray(prior, float), (x, y, theta),
                                         converged, hmax)
    return Estimate(np.array([x, y, theta]), float(min(reliability, 1.0)), converged, box_x,
                    box_y, np.array(box_t, float))

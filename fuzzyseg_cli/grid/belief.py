"""The 2½-D fuzzy possibility grid (docs/method.md §5 "Belief").

Each cell ``(row, col)`` covers ``[x0 + col·s, x0 + (col+1)·s) × [y0 + row·s, ...)`` in
``map`` (``origin = (x0, y0)``, ``s = cell_size``) and holds:

* ``height`` h ∈ [0, 1]: the possibility of the robot being in the cell with a heading
  inside the cell's heading trapezoid;
* one **symmetric** heading trapezoid on the circle: centre ``heading`` [rad] and core /
  support half-widths ``core`` ≤ ``support`` [rad]. ``core ≥ π`` means every heading is
  fully possible (total ignorance about the heading);
* ``bias`` b ∈ [0, 1]: the possibility of every other heading at that cell;
* ``offset_x``, ``offset_y``: where in the cell the mass sits [cells], carried by predict.

The possibility of a full pose is read as ``π(x, y, θ) = max(b, h·μ_T(θ))`` where μ_T is
the cell's heading trapezoid.

**Two hypotheses per cell** (``grid.belief = "hypotheses"``, the default; docs/method.md):
a second, disjoint heading trapezoid ``height2``, ``heading2``, ``core2``, ``support2`` with
``height2 ≤ height``, so that π = max(b, h·μ_T(θ), h2·μ_T2(θ)). In a corridor the two
opposite directions along it are both possible at one cell; with one trapezoid the lower
one becomes the bias, which does not move with the robot, and the true pose is lost.
``grid.belief = "paper"`` keeps the paper's one trapezoid (the second slot stays empty).

Asymmetric envelopes (from intersections) are stored as the smallest symmetric trapezoid
containing them, so a stored set never rules a heading out that the exact set allows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .. import geometry
from ..config import GridConfig
from ..errors import FuzzysegError
from ..linemap import LineMap

FULL = math.pi  # half-width that means "every heading"


@dataclass
class PossibilityGrid:
    """The belief: float32 arrays of shape (rows, cols); see the module docstring."""

    cell_size: float
    origin: tuple[float, float]
    height: np.ndarray
    heading: np.ndarray
    core: np.ndarray
    support: np.ndarray
    bias: np.ndarray
    offset_x: np.ndarray | None = None
    offset_y: np.ndarray | None = None
    blur_debt: float = 0.0
    height2: np.ndarray | None = None
    heading2: np.ndarray | None = None
    core2: np.ndarray | None = None
    support2: np.ndarray | None = None
    # (r0, r1, c0, c1): every cell outside holds a full heading set (core ≥ π) and an empty
    # second slot, which the heading widening leaves alone; None: not known (the whole
    # grid). Kept by predict and update; code that writes the arrays otherwise sets None.
    unfull: tuple[int, int, int, int] | None = None
    # (threshold, (r0, r1, c0, c1)): every cell outside the rectangle has height and bias
    # at most threshold (float32), so active_window need only look inside; None: not known.
    # Kept by predict and update (they widen it by what they write) and active_window.
    live: tuple[float, tuple[int, int, int, int]] | None = None

    def __post_init__(self) -> None:
        # Sub-cell position of each cell's mass [cells, in -0.5..0.5] relative to the cell
        # centre, so that motion moves mass by the exact increment rather than by whole
        # cells (rounding every increment to the grid would lose a systematic share of it).
        if self.offset_x is None:
            self.offset_x = np.zeros(self.height.shape, np.float32)
        if self.offset_y is None:
            self.offset_y = np.zeros(self.height.shape, np.float32)
        if self.height2 is None:  # the second hypothesis: empty (height 0)
            self.height2 = np.zeros(self.height.shape, np.float32)
            self.heading2 = np.zeros(self.height.shape, np.float32)
            self.core2 = np.zeros(self.height.shape, np.float32)
            self.support2 = np.zeros(self.height.shape, np.float32)

    @property
    def shape(self) -> tuple[int, int]:
        return self.height.shape

    @staticmethod
    def ignorance(line_map: LineMap, config: GridConfig) -> PossibilityGrid:
        """Total ignorance over the map bounds plus ``config.margin``: h = 1, any heading."""
        if config.cell_size <= 0:
            raise FuzzysegError("grid.cell_size must be positive")
        if config.belief not in ("hypotheses", "paper"):
            raise FuzzysegError(f"grid.belief = {config.belief!r}: use \"hypotheses\" or "
                                "\"paper\"")
        x0, y0, x1, y1 = line_map.bounds(config.margin)
        s = float(config.cell_size)
        cols, rows = max(1, math.ceil((x1 - x0) / s)), max(1, math.ceil((y1 - y0) / s))
        if rows * cols > 20_000_000:
            raise FuzzysegError(f"grid of {rows} x {cols} cells is too large; raise grid.cell_size")
        shape = (rows, cols)
        return PossibilityGrid(s, (x0, y0), np.ones(shape, np.float32), np.zeros(shape, np.float32),
                               np.full(shape, FULL, np.float32), np.full(shape, FULL, np.float32),
                               np.zeros(shape, np.float32))

    @staticmethod
    def around(line_map: LineMap, config: GridConfig, pose: tuple[float, float, float],
               sigma_xy: float, sigma_theta: float) -> PossibilityGrid:
        """A belief around a known pose ``(x [m], y [m], θ [rad])`` in ``map`` (like AMCL's
        initial pose), on the grid :meth:`ignorance` would build: the height is 1 within
        ``sigma_xy`` [m] of ``(x, y)``, falls linearly to 0 at ``3 sigma_xy``, and is 0
        beyond; every cell's heading trapezoid is centred on θ with core ``sigma_theta`` and
        support ``3 sigma_theta`` [rad] (capped at any heading); no bias."""
        if not (sigma_xy > 0 and sigma_theta > 0):
            raise FuzzysegError("the initial pose's sigmas must be positive")
        g = PossibilityGrid.ignorance(line_map, config)
        rows, cols = g.shape
        cx = g.origin[0] + (np.arange(cols) + 0.5) * g.cell_size
        cy = g.origin[1] + (np.arange(rows) + 0.5) * g.cell_size
        d = np.hypot(cx[None, :] - pose[0], cy[:, None] - pose[1])
        g.height[:] = np.clip((3.0 * sigma_xy - d) / (2.0 * sigma_xy), 0.0, 1.0)
        g.heading[:] = geometry.wrap(float(pose[2]))
        g.core[:] = min(float(sigma_theta), FULL)
        g.support[:] = min(3.0 * float(sigma_theta), FULL)
        return g

    def copy(self) -> PossibilityGrid:
        return replace(self, height=self.height.copy(), heading=self.heading.copy(),
                       core=self.core.copy(), support=self.support.copy(), bias=self.bias.copy(),
                       offset_x=self.offset_x.copy(), offset_y=self.offset_y.copy(),
                       height2=self.height2.copy(), heading2=self.heading2.copy(),
                       core2=self.core2.copy(), support2=self.support2.copy())

    def cell_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """x (cols,) and y (rows,) of the cell centres in ``map`` [m]."""
        rows, cols = self.shape
        xs = self.origin[0] + (np.arange(cols) + 0.5) * self.cell_size
        ys = self.origin[1] + (np.arange(rows) + 0.5) * self.cell_size
        return xs, ys

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """(row, col) of the cell holding the point (x, y) [m] (may be outside the grid)."""
        return (int(math.floor((y - self.origin[1]) / self.cell_size)),
                int(math.floor((x - self.origin[0]) / self.cell_size)))

    def possibility(self, x: float, y: float, theta: float) -> float:
        """π(x, y, θ) = max(b, h·μ_T(θ)) of one pose; 0 outside the grid."""
        r, c = self.cell_of(x, y)
        rows, cols = self.shape
        if not (0 <= r < rows and 0 <= c < cols):
            return 0.0
        return float(max(self.bias[r, c], self.height[r, c] * trap_mu(
            float(self.heading[r, c]), float(self.core[r, c]), float(self.support[r, c]), theta),
            self.height2[r, c] * trap_mu(float(self.heading2[r, c]), float(self.core2[r, c]),
                                         float(self.support2[r, c]), theta)))


def active_window(grid: PossibilityGrid, threshold: float, margin: int
                  ) -> tuple[int, int, int, int]:
    """The rectangle ``(r0, r1, c0, c1)`` (half-open) of rows and columns holding every cell
    whose height or bias exceeds ``threshold``, grown by ``margin`` cells; the whole grid
    when any bias exceeds it. Outside it the belief is negligible, so observation and
    update may skip it (the tracking phase then costs a window, not the map)."""
    rows, cols = grid.shape
    if threshold <= 0.0:
        return 0, rows, 0, cols
    # only the rectangle known to hold every cell above the threshold need be read
    known = grid.live is not None and grid.live[0] == threshold
    a0, a1, a2, a3 = grid.live[1] if known else (0, rows, 0, cols)
    # heights compare in float32 (as numpy compares a float32 array with a float)
    live = _live_extent(grid.height, grid.bias, float(threshold), np.float32(threshold),
                        a0, a1, a2, a3)
    if live[0] == -2:  # some bias exceeds the threshold
        grid.live = None
        return 0, rows, 0, cols
    if live[0] < 0:  # no height does
        grid.live = (threshold, (0, 0, 0, 0))
        return 0, rows, 0, cols
    grid.live = (threshold, (live[0], live[1] + 1, live[2], live[3] + 1))
    return (max(0, live[0] - margin), min(rows, live[1] + margin + 1),
            max(0, live[2] - margin), min(cols, live[3] + margin + 1))


def widen_live(grid: PossibilityGrid, rect: tuple[int, int, int, int]) -> None:
    """Note that the cells of ``rect`` (half-open) were written (``grid.live``)."""
    if grid.live is None or rect[0] >= rect[1] or rect[2] >= rect[3]:
        return
    a = grid.live[1]
    if a[0] >= a[1] or a[2] >= a[3]:
        grid.live = (grid.live[0], rect)
        return
    grid.live = (grid.live[0], (min(a[0], rect[0]), max(a[1], rect[1]), min(a[2], rect[2]),
                                max(a[3], rect[3])))


def _kernel(fn):  # noqa: ANN001, ANN202
    from numba import njit
    return njit(cache=True)(fn)


@_kernel
def _live_extent(h, b, threshold, thr32, r0, r1, c0, c1):  # noqa: ANN001, ANN202
    """One pass over rows r0..r1-1, cols c0..c1-1: the first and last row and col
    (inclusive) holding a height above ``thr32``; (-1, …) when none does, (-2, …) when a
    bias exceeds ``threshold``."""
    e0, e1, e2, e3 = r1, -1, c1, -1
    for r in range(r0, r1):
        over = False
        for q in range(c0, c1):
            over |= b[r, q] > threshold
        if over:
            return -2, -2, -2, -2
        lo = -1
        for q in range(c0, c1):
            if h[r, q] > thr32:
                lo = q
                break
        if lo < 0:
            continue
        hi = lo
        for q in range(c1 - 1, lo, -1):
            if h[r, q] > thr32:
                hi = q
                break
        e0, e1, e2, e3 = min(e0, r), r, min(e2, lo), max(e3, hi)
    if e1 < 0:
        return -1, -1, -1, -1
    return e0, e1, e2, e3


# ------------------------------------------------------------------ scalar kernels (numba)
# Shared by predict, observe and update. Trapezoids are symmetric (centre, core, support).

def _jit(fn):  # noqa: ANN001, ANN202
    from numba import njit
    return njit(cache=True, inline="always")(fn)


_TWO_PI = geometry.TWO_PI


@_jit
def wrap(a: float) -> float:
    """:func:`~fuzzyseg_cli.geometry.wrap` compiled, to the last bit: ``(a + π) % 2π − π``,
    with the remainder (a library call) taken only when ``a + π`` lies outside [0, 2π),
    where it is ``a + π`` itself."""
    x = a + math.pi
    if 0.0 <= x < _TWO_PI:
        return x - math.pi
    return x % _TWO_PI - math.pi


@_jit
def trap_mu(centre: float, core: float, support: float, theta: float) -> float:
    """μ of ``theta`` in the symmetric circular trapezoid (centre, core, support)."""
    if core >= FULL:
        return 1.0
    d = abs(wrap(theta - centre))
    if d <= core:
        return 1.0
    if d >= support:
        return 0.0
    return (support - d) / max(support - core, 1e-12)


@_jit
def trap_union(h1: float, c1: float, k1: float, s1: float,
               h2: float, c2: float, k2: float, s2: float
               ) -> tuple[float, float, float, float, float]:
    """One trapezoid for the union of two hypotheses ``h·T``: returns ``(h, c, k, s, dropped)``.

    Overlapping heading sets → their symmetric envelope at the higher height, nothing
    dropped. Disjoint sets → the higher one, and ``dropped`` = the lower height, which the
    caller must keep as a floor for every heading of the cell (its bias) so that the
    union never rules out a heading the lower hypothesis allowed.
    """
    if h2 <= 0.0:
        return h1, c1, k1, s1, 0.0
    if h1 <= 0.0:
        return h2, c2, k2, s2, 0.0
    h = max(h1, h2)
    if k1 >= FULL or k2 >= FULL:
        return h, c1, FULL, FULL, 0.0
    d = wrap(c2 - c1)
    if abs(d) >= s1 + s2:
        if h1 >= h2:
            return h1, c1, k1, s1, h2
        return h2, c2, k2, s2, h1
    lo_s, hi_s = min(-s1, d - s2), max(s1, d + s2)
    lo_k, hi_k = min(-k1, d - k2), max(k1, d + k2)
    m = 0.5 * (lo_k + hi_k)
    k = 0.5 * (hi_k - lo_k)
    s = max(m - lo_s, hi_s - m)
    if k >= FULL:
        return h, c1, FULL, FULL, 0.0
    return h, wrap(c1 + m), k, min(max(s, k), FULL), 0.0


@_jit
def trap_intersect(c1: float, k1: float, s1: float,
                   c2: float, k2: float, s2: float) -> tuple[float, float, float, float]:
    """Outer envelope of min(μ1, μ2) (see ``fuzzy.intersect_envelope``), symmetrised.

    Returns ``(H, centre, core, support)``: H the height of the intersection (0 if disjoint).
    """
    if k1 >= FULL:
        return 1.0, c2, k2, s2
    if k2 >= FULL:
        return 1.0, c1, k1, s1
    d = wrap(c2 - c1)
    # x = (-s1, -k1, k1, s1), y = (d - s2, d - k2, d + k2, d + s2)
    ya, yb, yc, yd = d - s2, d - k2, d + k2, d + s2
    if -s1 > ya or (-s1 == ya and -k1 >= yb):
        a, b = -s1, -k1
    else:
        a, b = ya, yb
    if s1 < yd or (s1 == yd and k1 <= yc):
        c, e = k1, s1
    else:
        c, e = yc, yd
    if max(-k1, yb) <= min(k1, yc):
        h = 1.0
    elif k1 < yb:  # core of x left of core of y: x falls (k1, s1), y rises (ya, yb)
        gap = s1 - ya
        h = gap / max((s1 - k1) + (yb - ya), 1e-12) if gap > 0 else 0.0
    else:  # y falls (yc, yd), x rises (-s1, -k1)
        gap = yd + s1
        h = gap / max((yd - yc) + (s1 - k1), 1e-12) if gap > 0 else 0.0
    h = min(h, 1.0)
    if h <= 0.0:
        return 0.0, c1, 0.0, 0.0
    b = a + h * (b - a)
    c = e - h * (e - c)
    m = 0.5 * (b + c)
    core = max(0.5 * (c - b), 0.0)
    sup = max(m - a, e - m, core)
    return h, wrap(c1 + m), core, min(sup, FULL)


@_jit
def overlaps(c1: float, k1: float, s1: float, c2: float, k2: float, s2: float) -> bool:
    """Whether two symmetric heading trapezoids share any heading."""
    return k1 >= FULL or k2 >= FULL or abs(wrap(c2 - c1)) < s1 + s2


@_jit
def insert2(h1: float, c1: float, k1: float, s1: float, h2: float, c2: float, k2: float,
            s2: float, h: float, c: float, k: float, s: float, absorb: float
            ) -> tuple[float, float, float, float, float, float, float, float, float]:
    """Add the hypothesis ``h·T(c, k, s)`` to a cell's two slots (``h1 ≥ h2``, disjoint).

    A hypothesis overlapping a slot widens it to the envelope when it reaches ``absorb`` times
    that slot's height (else it is dropped); a disjoint one
    takes the second slot when it beats it. Returns the two slots and the height dropped
    (the caller keeps it as a floor for every heading: the bias)."""
    if h <= 0.0:
        return h1, c1, k1, s1, h2, c2, k2, s2, 0.0
    if h1 <= 0.0:
        return h, c, k, s, 0.0, 0.0, 0.0, 0.0, 0.0
    if overlaps(c1, k1, s1, c, k, s):
        if h < absorb * h1:
            return h1, c1, k1, s1, h2, c2, k2, s2, h
        a, b, d, e, _ = trap_union(h1, c1, k1, s1, h, c, k, s)
        if h2 > 0.0 and overlaps(b, d, e, c2, k2, s2):  # the widened slot reaches slot 2
            a, b, d, e, _ = trap_union(a, b, d, e, h2, c2, k2, s2)
            return a, b, d, e, 0.0, 0.0, 0.0, 0.0, 0.0
        return a, b, d, e, h2, c2, k2, s2, 0.0
    if h2 > 0.0 and overlaps(c2, k2, s2, c, k, s):
        if h < absorb * h2:
            return h1, c1, k1, s1, h2, c2, k2, s2, h
        a, b, d, e, _ = trap_union(h2, c2, k2, s2, h, c, k, s)
        if overlaps(c1, k1, s1, b, d, e):
            a, b, d, e, _ = trap_union(h1, c1, k1, s1, a, b, d, e)
            return a, b, d, e, 0.0, 0.0, 0.0, 0.0, 0.0
        if a > h1:
            return a, b, d, e, h1, c1, k1, s1, 0.0
        return h1, c1, k1, s1, a, b, d, e, 0.0
    if h > h1:
        return h, c, k, s, h1, c1, k1, s1, h2
    if h > h2:
        return h1, c1, k1, s1, h, c, k, s, h2
    return h1, c1, k1, s1, h2, c2, k2, s2, h

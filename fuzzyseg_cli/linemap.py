"""The line map: the project's map type (docs/formats.md "Line map").

Coordinates in metres in frame ``map``. ``material`` is ``wall`` (laser and sonar see it),
``glass`` (the laser passes through, sonar echoes) or ``dark`` (no laser return, sonar
echoes). A fused fuzzy segment map also carries per segment ``rho``, ``theta`` (the line
``x cos θ + y sin θ = ρ``, ρ ≥ 0), ``t_rho``, ``t_theta`` (trapezoids of deviations) and ``k``.
Reading and writing the JSON file is :mod:`fuzzyseg_cli.io.linemap`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np

from .errors import FuzzysegError

FORMAT = "fuzzyseg.line_map/1"
MATERIALS = ("wall", "glass", "dark")
MAX_COORD = 1e6  # m, coordinates beyond this are refused (no building is 1000 km across)


@dataclass
class LineMap:
    """Map segments as arrays: ``starts``, ``ends`` (S, 2) [m], ``materials`` (S,) str.

    The fuzzy fields are ``None`` for a plain map, else ``rho``, ``theta``, ``k`` (S,) and
    ``t_rho``, ``t_theta`` (S, 4).
    """

    starts: np.ndarray
    ends: np.ndarray
    materials: np.ndarray
    frame_id: str = "map"
    rho: np.ndarray | None = None
    theta: np.ndarray | None = None
    t_rho: np.ndarray | None = None
    t_theta: np.ndarray | None = None
    k: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.starts = np.asarray(self.starts, dtype=float).reshape(-1, 2)
        self.ends = np.asarray(self.ends, dtype=float).reshape(-1, 2)
        self.materials = np.asarray(self.materials, dtype="<U5").reshape(-1)
        if not (len(self.starts) == len(self.ends) == len(self.materials)):
            raise FuzzysegError("line map: starts, ends and materials differ in length")

    def __len__(self) -> int:
        return len(self.starts)

    @property
    def is_fuzzy(self) -> bool:
        return self.t_rho is not None

    @property
    def lengths(self) -> np.ndarray:
        return np.linalg.norm(self.ends - self.starts, axis=1)

    def bounds(self, margin: float = 0.0) -> tuple[float, float, float, float]:
        """Bounding box ``(xmin, ymin, xmax, ymax)`` of all segments, grown by ``margin``."""
        if len(self) == 0:
            raise FuzzysegError("line map has no segments")
        pts = np.vstack([self.starts, self.ends])
        lo, hi = pts.min(axis=0) - margin, pts.max(axis=0) + margin
        return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])

    def rasterise(self, resolution: float = 0.05, margin: float = 0.5
                  ) -> tuple[np.ndarray, tuple[float, float]]:
        """The segments drawn into an occupancy grid: ``(occupied, origin)``.

        ``occupied`` bool (rows, cols), row 0 at the bottom (``origin`` y), one cell per
        ``resolution`` [m]; ``origin`` (x, y) [m] is the lower-left corner of cell (0, 0), the
        map's bounds grown by ``margin``. Each segment marks every cell it passes through
        (sampled at a quarter cell).
        """
        cells, origin = self.rasterise_materials(resolution, margin)
        return cells >= 0, origin

    def rasterise_materials(self, resolution: float = 0.05, margin: float = 0.5
                            ) -> tuple[np.ndarray, tuple[float, float]]:
        """As :meth:`rasterise`, but each cell holds the index in :data:`MATERIALS` of the
        segment through it (int8; -1: no segment). Where segments of several materials
        share a cell, ``wall`` wins, then ``dark``, then ``glass``."""
        if resolution <= 0:
            raise FuzzysegError(f"resolution must be positive, got {resolution}")
        x0, y0, x1, y1 = self.bounds(margin)
        cols = max(1, int(np.ceil((x1 - x0) / resolution)))
        rows = max(1, int(np.ceil((y1 - y0) / resolution)))
        grid = np.full((rows, cols), -1, dtype=np.int8)
        for material in ("glass", "dark", "wall"):  # the later ones win a shared cell
            code = MATERIALS.index(material)
            pick = self.materials == material
            for a, b in zip(self.starts[pick], self.ends[pick], strict=True):
                n = int(np.ceil(np.linalg.norm(b - a) / (0.25 * resolution))) + 1
                t = np.linspace(0.0, 1.0, n)[:, None]
                pts = a + t * (b - a)
                c = np.clip(((pts[:, 0] - x0) / resolution).astype(int), 0, cols - 1)
                r = np.clip(((pts[:, 1] - y0) / resolution).astype(int), 0, rows - 1)
                grid[r, c] = code
        return grid, (x0, y0)

    def select(self, mask: np.ndarray) -> LineMap:
        """The map restricted to the segments where ``mask`` is true."""
        pick = lambda a: None if a is None else a[mask]  # noqa: E731
        return LineMap(self.starts[mask], self.ends[mask], self.materials[mask], self.frame_id,
                       pick(self.rho), pick(self.theta), pick(self.t_rho), pick(self.t_theta),
                       pick(self.k))

    def merged(self, angle_tol: float = 1e-4, offset_tol: float = 1e-3,
               gap_tol: float = 1e-3) -> LineMap:
        """The map with collinear, touching or overlapping pieces of the same material
        joined into one segment (a wall split into many pieces is one wall again); a fuzzy
        map is returned unchanged. Tolerances: ``angle_tol`` [rad], ``offset_tol`` and
        ``gap_tol`` [m]. The geometry is the same; the localizer's visibility index costs
        per segment, so 100 000 pieces of 69 walls cost what 69 walls do."""
        if self.is_fuzzy or len(self) < 2:
            return self
        d = self.ends - self.starts
        length = np.hypot(d[:, 0], d[:, 1])
        ok = length > 0
        theta = np.mod(np.arctan2(d[:, 1], d[:, 0]), np.pi)  # direction, modulo π
        normal = np.column_stack([-np.sin(theta), np.cos(theta)])
        rho = (self.starts * normal).sum(axis=1)
        mats = np.unique(self.materials, return_inverse=True)[1].reshape(-1)
        key_t = np.round(theta / angle_tol).astype(np.int64)
        key_r = np.round(rho / offset_tol).astype(np.int64)
        along = np.column_stack([np.cos(theta), np.sin(theta)])
        a = (self.starts * along).sum(axis=1)
        b = (self.ends * along).sum(axis=1)
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        order = np.lexsort((lo, key_r, key_t, mats, ~ok))
        keep_start, keep_end, keep_mat = [], [], []
        i, n = 0, len(order)
        while i < n:
            k = order[i]
            if not ok[k]:
                keep_start.append(self.starts[k])
                keep_end.append(self.ends[k])
                keep_mat.append(self.materials[k])
                i += 1
                continue
            j, top = i + 1, hi[k]
            while (j < n and ok[order[j]] and mats[order[j]] == mats[k]
                   and key_t[order[j]] == key_t[k] and key_r[order[j]] == key_r[k]
                   and lo[order[j]] <= top + gap_tol):
                top = max(top, hi[order[j]])
                j += 1
            if j == i + 1:
                keep_start.append(self.starts[k])
                keep_end.append(self.ends[k])
            else:
                base = self.starts[k] - a[k] * along[k]  # the line's point at 0 along it
                keep_start.append(base + lo[k] * along[k])
                keep_end.append(base + top * along[k])
            keep_mat.append(self.materials[k])
            i = j
        if len(keep_start) == len(self):
            return self
        return LineMap(np.array(keep_start), np.array(keep_end), np.array(keep_mat),
                       self.frame_id)

    def to_dict(self) -> dict:
        segs = []
        for i in range(len(self)):
            seg = {"start": [float(v) for v in self.starts[i]],
                   "end": [float(v) for v in self.ends[i]],
                   "material": str(self.materials[i])}
            if self.is_fuzzy:
                seg.update(rho=float(self.rho[i]), theta=float(self.theta[i]),
                           t_rho=[float(v) for v in self.t_rho[i]],
                           t_theta=[float(v) for v in self.t_theta[i]], k=int(self.k[i]))
            segs.append(seg)
        return {"format": FORMAT, "frame_id": self.frame_id, "segments": segs}

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=1)


def line_map_from_dict(data: object, source: str = "line map") -> LineMap:
    """Build a :class:`LineMap` from parsed JSON, with one-line errors for bad content."""
    if not isinstance(data, dict) or "segments" not in data:
        raise FuzzysegError(f"{source}: not a line map (no 'segments' list)")
    fmt = data.get("format", FORMAT)
    if fmt != FORMAT:
        raise FuzzysegError(f"{source}: unsupported format {fmt!r} (expected {FORMAT!r})")
    segs = data["segments"]
    if not isinstance(segs, list) or not segs:
        raise FuzzysegError(f"{source}: 'segments' must be a non-empty list")
    starts, ends, mats = [], [], []
    fuzzy = all(isinstance(s, dict) and "t_rho" in s for s in segs)
    rho, theta, t_rho, t_theta, k = [], [], [], [], []
    for i, s in enumerate(segs):
        try:
            a = [float(v) for v in s["start"]]
            b = [float(v) for v in s["end"]]
            if len(a) != 2 or len(b) != 2:
                raise ValueError
            if not all(math.isfinite(v) and abs(v) < MAX_COORD for v in a + b):
                raise FuzzysegError(f"{source}: segment {i} has a coordinate that is NaN, "
                                    f"infinite or beyond {MAX_COORD:g} m")
        except (KeyError, TypeError, ValueError, OverflowError):
            raise FuzzysegError(
                f"{source}: segment {i} needs 'start' and 'end' as [x, y]") from None
        mat = s.get("material", "wall")
        if mat not in MATERIALS:
            raise FuzzysegError(f"{source}: segment {i} has unknown material {mat!r}")
        starts.append(a)
        ends.append(b)
        mats.append(mat)
        if fuzzy:
            try:
                rho.append(float(s["rho"]))
                theta.append(float(s["theta"]))
                t_rho.append([float(v) for v in s["t_rho"]][:4])
                t_theta.append([float(v) for v in s["t_theta"]][:4])
                k.append(int(s.get("k", 1)))
                if not all(math.isfinite(v) for v in [rho[-1], theta[-1], *t_rho[-1],
                                                      *t_theta[-1]]) \
                        or len(t_rho[-1]) != 4 or len(t_theta[-1]) != 4:
                    raise ValueError
            except (KeyError, TypeError, ValueError, OverflowError):
                raise FuzzysegError(f"{source}: segment {i} has malformed fuzzy fields") from None
    m = LineMap(np.array(starts), np.array(ends), np.array(mats), str(data.get("frame_id", "map")))
    if fuzzy:
        m.rho, m.theta = np.array(rho), np.array(theta)
        m.t_rho, m.t_theta, m.k = np.array(t_rho), np.array(t_theta), np.array(k)
    return m

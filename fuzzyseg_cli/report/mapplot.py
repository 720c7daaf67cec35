"""Plot a fuzzy segment map like the paper's Fig. 4 (``fuzzyseg map --plot``).

Each segment is drawn with its fuzzy band: the ρ support (0-cut of ``tρ``) as a translucent
band around the line, the core (1-cut) darker, and the line itself. Laser-backed segments
(material ``wall``) and sonar-only ones (``glass``/``dark``) get different colours; the
reference (true) map is drawn thin and grey underneath. Coordinates in metres, frame ``map``.
"""

from __future__ import annotations

import os

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from ..io.atomic import atomic_path
from ..linemap import LineMap

LASER_COLOUR = "#1f5fbf"
SONAR_COLOUR = "#d9730d"


def band_polygons(starts: np.ndarray, ends: np.ndarray, lo: np.ndarray, hi: np.ndarray
                  ) -> np.ndarray:
    """Quadrilaterals (S, 4, 2) around segments, from offset ``lo`` to ``hi`` [m] along the
    left normal of ``start → end``."""
    d = ends - starts
    length = np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    nrm = np.stack([-d[:, 1], d[:, 0]], axis=1) / length
    lo, hi = lo[:, None], hi[:, None]
    return np.stack([starts + lo * nrm, ends + lo * nrm, ends + hi * nrm, starts + hi * nrm],
                    axis=1)


def _offsets(m: LineMap) -> tuple[np.ndarray, np.ndarray]:
    """``tρ`` expressed along the left normal of each segment (sign follows θ's normal)."""
    d = m.ends - m.starts
    left = np.arctan2(d[:, 0], -d[:, 1])
    sign = np.where(np.cos(left - np.asarray(m.theta, float)) >= 0, 1.0, -1.0)
    t = np.asarray(m.t_rho, float) * sign[:, None]
    return t, sign


def plot_segment_map(m: LineMap, path: str | os.PathLike[str],
                     reference: LineMap | None = None, title: str = "") -> None:
    """Draw ``m`` (fuzzy or plain) over an optional ``reference`` map; write PNG ``path``.

    The reference is drawn only when both maps are in the same frame (a map built with
    odometry poses is in ``odom``, where the true map would mislead).
    """
    if reference is not None and reference.frame_id != m.frame_id:
        reference = None
    fig = Figure(figsize=(9, 7), dpi=130)
    FigureCanvasAgg(fig)  # drawn off-screen: no pyplot, no global backend switch
    ax = fig.add_subplot()
    handles = []
    if reference is not None and len(reference):
        ax.add_collection(LineCollection(np.stack([reference.starts, reference.ends], axis=1),
                                         colors="0.6", linewidths=0.8, zorder=1))
        handles.append(Line2D([], [], color="0.6", lw=0.8, label="reference map"))
    laser = m.materials == "wall"
    for mask, colour, label in ((laser, LASER_COLOUR, "laser-backed (wall)"),
                                (~laser, SONAR_COLOUR, "sonar only (glass or dark)")):
        if not np.any(mask):
            continue
        sub = m.select(mask)
        if sub.is_fuzzy:
            t, _ = _offsets(sub)
            lo0, hi0 = np.minimum(t[:, 0], t[:, 3]), np.maximum(t[:, 0], t[:, 3])
            lo1, hi1 = np.minimum(t[:, 1], t[:, 2]), np.maximum(t[:, 1], t[:, 2])
            ax.add_collection(PolyCollection(band_polygons(sub.starts, sub.ends, lo0, hi0),
                                             facecolors=colour, alpha=0.18, edgecolors="none",
                                             zorder=2))
            ax.add_collection(PolyCollection(band_polygons(sub.starts, sub.ends, lo1, hi1),
                                             facecolors=colour, alpha=0.45, edgecolors="none",
                                             zorder=3))
        ax.add_collection(LineCollection(np.stack([sub.starts, sub.ends], axis=1), colors=colour,
                                         linewidths=1.2, zorder=4))
        handles.append(Line2D([], [], color=colour, lw=1.2,
                              label=f"{label}: {len(sub)} segments"))
    if m.is_fuzzy and len(m):
        handles.append(Patch(facecolor="0.3", alpha=0.45, label="ρ core (1-cut)"))
        handles.append(Patch(facecolor="0.3", alpha=0.18, label="ρ support (0-cut)"))
    pts = [m.starts, m.ends] + ([reference.starts, reference.ends] if reference is not None
                                and len(reference) else [])
    pts = np.vstack(pts) if sum(len(p) for p in pts) else np.zeros((1, 2))
    lo, hi = pts.min(axis=0) - 0.5, pts.max(axis=0) + 0.5
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, color="0.92", lw=0.5, zorder=0)
    ax.set_title(title or "fuzzy segment map")
    if handles:
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8,
                  frameon=False)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", bbox_inches="tight")

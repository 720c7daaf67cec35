"""The report's figures, after the paper's Figs. 8 and 9: trajectory and errors over time.

Figures are drawn with matplotlib's object API on an Agg canvas (no pyplot state, no
display needed) and saved as PNG at 150 dpi, atomically. Coordinates in metres in ``map``;
time in seconds from each run's log start (see :func:`metrics.log_start_ns`).
"""

from __future__ import annotations

import math
import os

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Rectangle

from ..io.atomic import atomic_path
from ..linemap import LineMap
from ..records import LocalizationRun, PoseTrack
from .metrics import SCAN_FIT_NEAR_M, interpolate_poses, log_start_ns, run_errors

DPI = 150
MATERIAL_STYLE = {  # colour, line width [pt], legend label
    "wall": ("black", 1.6, "wall"),
    "glass": ("#7ec8f0", 2.6, "glass (laser passes)"),
    "dark": ("#555555", 2.6, "dark (no laser return)"),
}
TRUTH_COLOR = "#2ca02c"
BOX_COLOR = "#ff7f0e"
RUN_COLORS = ("#1f77b4", "#ff7f0e", "#9467bd", "#8c564b", "#17becf", "#e377c2", "#bcbd22")
COMPARE_COLORS = ("#e41a1c", "#984ea3", "#a65628", "#f781bf", "#999999", "#ff7f00")
RELIABILITY_CMAP = "viridis"
N_BOXES = 25  # uncertainty boxes drawn along a run's converged part


def _save(fig: Figure, path: str | os.PathLike[str]) -> None:
    FigureCanvasAgg(fig)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI)


def _draw_map(ax, line_map: LineMap | None) -> list[Line2D]:
    """Map segments by material; returns legend handles for the materials present."""
    handles: list[Line2D] = []
    if line_map is None or len(line_map) == 0:
        return handles
    for mat, (color, lw, label) in MATERIAL_STYLE.items():
        sel = line_map.materials == mat
        if not sel.any():
            continue
        xs = np.column_stack([line_map.starts[sel, 0], line_map.ends[sel, 0],
                              np.full(sel.sum(), np.nan)]).ravel()
        ys = np.column_stack([line_map.starts[sel, 1], line_map.ends[sel, 1],
                              np.full(sel.sum(), np.nan)]).ravel()
        ax.plot(xs, ys, color=color, lw=lw, solid_capstyle="butt", zorder=2)
        handles.append(Line2D([], [], color=color, lw=lw, label=label))
    return handles


def _box_indices(first: int, n: int) -> np.ndarray:
    if n - first <= 0:
        return np.zeros(0, dtype=int)
    step = max(1, (n - first) // N_BOXES)
    return np.arange(first, n, step)


def _limits(run: LocalizationRun, compare: dict[str, PoseTrack] | None
            ) -> tuple[float, float, float, float] | None:
    """Axis limits (xmin, xmax, ymin, ymax) [m] of one panel: zoomed to the run's path (its
    ground truth, its converged estimates, the compared trajectories) with a margin of
    15 % of the path's extent (at least 1.5 m) and kept inside the map's bounds; the whole
    map when there is no path."""
    pts = []
    if run.ground_truth is not None and len(run.ground_truth):
        pts.append(np.asarray(run.ground_truth.poses, dtype=float)[:, :2])
    conv = np.asarray(run.estimates.converged, dtype=bool)
    if conv.any():
        pts.append(np.asarray(run.estimates.poses, dtype=float)[conv, :2])
    for track in (compare or {}).values():
        pts.append(np.asarray(track.poses, dtype=float)[:, :2])
    pts = [p[np.isfinite(p).all(axis=1)] for p in pts]
    pts = [p for p in pts if len(p)]
    has_map = run.line_map is not None and len(run.line_map) > 0
    if not pts:
        if not has_map:
            return None
        x0, y0, x1, y1 = run.line_map.bounds()
        m = 0.04 * max(x1 - x0, y1 - y0, 1.0)
        return x0 - m, x1 + m, y0 - m, y1 + m
    allp = np.vstack(pts)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    margin = max(0.15 * float((hi - lo).max()), 1.5)
    lo, hi = lo - margin, hi + margin
    if has_map:
        x0, y0, x1, y1 = run.line_map.bounds(0.5)
        lo = np.maximum(lo, [x0, y0])
        hi = np.minimum(hi, [x1, y1])
    return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])


def _draw_run(ax, run: LocalizationRun, compare: dict[str, PoseTrack] | None,
              limits: tuple[float, float, float, float] | None) -> tuple[list, object | None]:
    """One trajectory panel; returns its legend handles and the reliability scatter (or None)."""
    est = run.estimates
    poses = np.asarray(est.poses, dtype=float).reshape(-1, 3)
    n = len(poses)
    err = run_errors(run)
    first = err["first_converged"]
    handles = _draw_map(ax, run.line_map)
    gt = run.ground_truth
    sc = None
    if gt is not None and len(gt):
        g = np.asarray(gt.poses, dtype=float)
        ax.plot(g[:, 0], g[:, 1], color=TRUTH_COLOR, lw=1.4, zorder=3)
        ax.plot(g[0, 0], g[0, 1], marker="o", ms=10, color=TRUTH_COLOR, mec="black", zorder=6)
        ax.plot(g[-1, 0], g[-1, 1], marker="s", ms=6, color="white", mec="black", zorder=7)
        handles += [Line2D([], [], color=TRUTH_COLOR, lw=1.4, label="ground truth"),
                    Line2D([], [], ls="", marker="o", ms=8, color=TRUTH_COLOR, mec="black",
                           label="start"),
                    Line2D([], [], ls="", marker="s", ms=6, color="white", mec="black",
                           label="end")]
    for k, (name, track) in enumerate((compare or {}).items()):
        c = COMPARE_COLORS[k % len(COMPARE_COLORS)]
        p = np.asarray(track.poses, dtype=float)
        ax.plot(p[:, 0], p[:, 1], color=c, lw=1.1, ls="--", zorder=4)
        handles.append(Line2D([], [], color=c, lw=1.1, ls="--", label=name))
    cut = n if first is None else first
    if cut > 0:
        ax.scatter(poses[:cut, 0], poses[:cut, 1], s=6, color="0.55", alpha=0.35, lw=0,
                   zorder=4)
        handles.append(Line2D([], [], ls="", marker="o", ms=4, color="0.55", alpha=0.5,
                              label="estimate before convergence"))
    if first is not None:
        for i in _box_indices(first, n):
            bx, by = est.box_x[i], est.box_y[i]
            if est.converged[i] and np.isfinite(bx).all() and np.isfinite(by).all():
                ax.add_patch(Rectangle((bx[0], by[0]), bx[1] - bx[0], by[1] - by[0], fill=False,
                                       ec=BOX_COLOR, lw=0.8, alpha=0.9, zorder=3.5))
        sc = ax.scatter(poses[first:, 0], poses[first:, 1], c=est.reliability[first:], s=9,
                        cmap=RELIABILITY_CMAP, norm=Normalize(0.0, 1.0), lw=0, zorder=5)
        ax.plot(poses[first, 0], poses[first, 1], marker="*", ms=14, color="gold", mec="black",
                zorder=8, ls="")
        swatch = sc.cmap(sc.norm(float(np.median(est.reliability[first:]))))
        handles += [Line2D([], [], ls="", marker="o", ms=4, color=swatch,
                           label="estimate (colour = reliability)"),
                    Rectangle((0, 0), 1, 1, fill=False, ec=BOX_COLOR, lw=0.8,
                              label="uncertainty box (x, y), converged cycles"),
                    Line2D([], [], ls="", marker="*", ms=11, color="gold", mec="black",
                           label="first converged estimate")]
        ax.set_title(f"{run.name}: converged at {err['convergence_time_s']:.1f} s")
    else:
        ax.set_title(f"{run.name}: never converged")
    if limits is not None:
        ax.set_xlim(limits[0], limits[1])
        ax.set_ylim(limits[2], limits[3])
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, lw=0.3, alpha=0.5)
    return handles, sc


def plot_trajectory(runs: list[LocalizationRun], path: str | os.PathLike[str],
                    compare: dict[str, PoseTrack] | None = None) -> None:
    """Map, true and estimated trajectory, uncertainty boxes: one panel per run (PNG).

    Walls black, glass light blue, dark surfaces dark grey; ground truth green with start
    (circle) and end (square); estimates before convergence faint grey, after it coloured by
    reliability (one colourbar); the x/y uncertainty box every ~1/25 of the converged part;
    ``compare`` trajectories dashed, overlaid on every panel; one legend for all panels.
    """
    runs = list(runs)
    if not runs:
        raise ValueError("plot_trajectory: no runs")
    n = len(runs)
    cols = 1 if n == 1 else 2
    rows = math.ceil(n / cols)
    panel_limits = [_limits(run, compare) for run in runs]
    aspects = [min(3.0, max(0.3, (lim[3] - lim[2]) / max(lim[1] - lim[0], 1e-6)))
               for lim in panel_limits if lim is not None]
    aspect = max(aspects) if aspects else 0.75
    panel_w = 7.0 if aspect <= 1.2 else max(3.0, 8.5 / aspect)  # in; tall maps stay ≤ 8.5 in
    fig = Figure(figsize=(panel_w * cols + 3.0, panel_w * aspect * rows + 1.4),
                 layout="constrained")
    axes = [fig.add_subplot(rows, cols, k + 1) for k in range(n)]
    by_label: dict[str, object] = {}
    scatter = None
    for ax, run, limits in zip(axes, runs, panel_limits, strict=True):
        handles, sc = _draw_run(ax, run, compare, limits)
        scatter = scatter or sc
        for h in handles:
            by_label.setdefault(h.get_label(), h)
    if scatter is not None:
        cb = fig.colorbar(scatter, ax=axes, location="bottom", shrink=0.5, aspect=40, pad=0.02)
        cb.set_label("reliability of the estimate")
    fig.legend(handles=list(by_label.values()), loc="outside right upper", fontsize=9,
               framealpha=0.9)
    _save(fig, path)


def _plot_reliability(ax, runs: list[LocalizationRun]) -> None:
    """Reliability (0–1) of each run's estimate over time, its convergence dashed."""
    for k, run in enumerate(runs):
        c = RUN_COLORS[k % len(RUN_COLORS)]
        err = run_errors(run)
        ax.plot(err["t_s"], run.estimates.reliability, color=c, lw=1.1, label=run.name)
        if err["convergence_time_s"] is not None:
            ax.axvline(err["convergence_time_s"], color=c, ls="--", lw=1.0)
    ax.set_ylim(0.0, 1.05)
    ax.set_ylabel("reliability")
    ax.grid(True, lw=0.3, alpha=0.5)
    if len(runs) > 1:
        ax.legend(loc="lower right", fontsize=8, framealpha=0.9)


def _compare_errors(runs: list[LocalizationRun], compare: dict[str, PoseTrack] | None
                    ) -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]:
    """(name, t [s], position error [m], heading error [°]) of each compared trajectory
    against the first run's ground truth, inside the first run's evaluated window."""
    truth = runs[0].ground_truth
    err0 = run_errors(runs[0])
    if not compare or truth is None or not len(truth) or err0["first_converged"] is None:
        return []
    est = runs[0].estimates
    lo, hi = int(est.stamps_ns[err0["first_converged"]]), int(est.stamps_ns[-1])
    t0 = log_start_ns(runs[0])
    out = []
    for name, track in compare.items():
        st = np.asarray(track.stamps_ns, dtype=np.int64)
        keep = (st >= lo) & (st <= hi)
        st, poses = st[keep], np.asarray(track.poses, dtype=float).reshape(-1, 3)[keep]
        ref = interpolate_poses(truth, st)
        pos = np.hypot(*(poses[:, :2] - ref[:, :2]).T)
        head = np.degrees(np.abs((poses[:, 2] - ref[:, 2] + math.pi) % (2 * math.pi) - math.pi))
        out.append((name, (st - t0) / 1e9, pos, head))
    return out


def plot_errors(runs: list[LocalizationRun], path: str | os.PathLike[str],
                compare: dict[str, PoseTrack] | None = None) -> None:
    """Position error [m], heading error [°] and reliability over time [s from log start].

    Like the paper's Figs. 8b–c. Each run has its colour; the part before its convergence
    is drawn faint over a light band, convergence is a dashed vertical line with its time,
    and cycles whose uncertainty box misses the true pose are marked with red crosses.
    ``compare`` trajectories are drawn dashed, over the first run's evaluated window. Without
    ground truth the figure is the reliability panel alone.
    """
    runs = list(runs)
    if not runs:
        raise ValueError("plot_errors: no runs")
    if not any(r.ground_truth is not None and len(r.ground_truth) for r in runs):
        fig = Figure(figsize=(10.0, 3.6), layout="constrained")
        ax = fig.subplots(1, 1)
        _plot_reliability(ax, runs)
        ax.set_xlabel("time [s from log start]")
        ax.set_xlim(left=0.0)
        fig.suptitle("Reliability of the estimate (no ground truth: no errors to plot)"
                     if len(runs) > 1 else f"Reliability of the estimate: {runs[0].name} "
                     "(no ground truth: no errors to plot)")
        _save(fig, path)
        return
    fig = Figure(figsize=(10.0, 8.5), layout="constrained")
    ax_p, ax_h, ax_r = fig.subplots(3, 1, sharex=True, height_ratios=(1.0, 1.0, 0.6))
    _plot_reliability(ax_r, runs)
    any_truth = False
    any_miss = False
    t_end = 0.0
    top = {"p": 0.0, "h": 0.0}  # largest error after convergence, to scale the y axes
    for k, run in enumerate(runs):
        c = RUN_COLORS[k % len(RUN_COLORS)]
        err = run_errors(run)
        t = err["t_s"]
        if len(t):
            t_end = max(t_end, float(np.nanmax(t)))
        has = err["has_truth"]
        first = err["first_converged"]
        if not has.any():
            continue
        any_truth = True
        pos = np.where(has, err["position_error_m"], np.nan)
        head = np.where(has, err["heading_error_deg"], np.nan)
        cut = len(t) if first is None else first
        label = run.name if first is not None else f"{run.name} (never converged)"
        for ax, e in ((ax_p, pos), (ax_h, head)):
            if cut > 0:
                ax.plot(t[:cut + 1], e[:cut + 1], color=c, lw=0.9, alpha=0.3)
            if first is not None:
                ax.plot(t[first:], e[first:], color=c, lw=1.3, label=label)
            else:
                ax.plot([], [], color=c, lw=1.3, alpha=0.3, label=label)
                if len(t):
                    ax.axvspan(float(t[0]), float(t[-1]), color=c, alpha=0.05, lw=0)
        if first is not None:
            top["p"] = max(top["p"], float(np.nanmax(np.r_[pos[first:], 0.0])))
            top["h"] = max(top["h"], float(np.nanmax(np.r_[head[first:], 0.0])))
            tc = err["convergence_time_s"]
            for ax in (ax_p, ax_h):
                ax.axvspan(float(t[0]) if len(t) else 0.0, tc, color=c, alpha=0.07, lw=0)
                ax.axvline(tc, color=c, ls="--", lw=1.0)
            ax_p.annotate(f"converged {tc:.1f} s", xy=(tc, 1.0), xycoords=("data", "axes fraction"),
                          xytext=(3, -3 - 11 * k), textcoords="offset points", ha="left",
                          va="top", fontsize=8, color=c)
            miss = np.zeros(len(t), dtype=bool)
            miss[first:] = ~err["contained"][first:] & has[first:]
            if miss.any():
                any_miss = True
                for ax, e in ((ax_p, pos), (ax_h, head)):
                    ax.plot(t[miss], e[miss], ls="", marker="x", ms=5, mew=1.0, color="red",
                            zorder=5)
    for k, (name, t, pos, head) in enumerate(_compare_errors(runs, compare)):
        c = COMPARE_COLORS[k % len(COMPARE_COLORS)]
        for ax, e in ((ax_p, pos), (ax_h, head)):
            ax.plot(t, e, color=c, lw=1.1, ls="--", label=f"{name} (compared)")
        if len(t):
            t_end = max(t_end, float(t[-1]))
            top["p"] = max(top["p"], float(np.nanmax(np.r_[pos, 0.0])))
            top["h"] = max(top["h"], float(np.nanmax(np.r_[head, 0.0])))
    if any_truth and not any(top[k] > 0.0 for k in top):
        ax_p.text(0.5, 0.5, "never converged: these errors are not counted",
                  transform=ax_p.transAxes, ha="center", va="center", fontsize=12, color="0.25",
                  bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "0.6"})
    if not any_truth:
        for ax in (ax_p, ax_h):
            ax.text(0.5, 0.5, "no ground truth: errors cannot be computed",
                    transform=ax.transAxes, ha="center", va="center", fontsize=11, color="0.3")
    ax_p.set_ylabel("position error [m]")
    ax_h.set_ylabel("heading error [°]")
    ax_r.set_xlabel("time [s from log start]")
    # Scale to the errors that count (after convergence); the faint earlier part may clip.
    for ax, key in ((ax_p, "p"), (ax_h, "h")):
        if top[key] > 0.0:
            ax.set_ylim(0.0, top[key] * 1.3)
        else:
            ax.set_ylim(bottom=0.0)
    for ax in (ax_p, ax_h, ax_r):
        ax.set_xlim(0.0, max(t_end, 1e-3))
        ax.grid(True, lw=0.3, alpha=0.5)
    if any_truth:
        handles, labels = ax_p.get_legend_handles_labels()
        handles.append(Patch(facecolor="0.5", alpha=0.15))
        labels.append("before convergence (shaded; error faint)")
        if any_miss:
            handles.append(Line2D([], [], ls="", marker="x", color="red"))
            labels.append("box misses true pose")
        ax_p.legend(handles, labels, loc="upper right", fontsize=8, framealpha=0.9)
    title = "Localization error" if len(runs) > 1 else f"Localization error: {runs[0].name}"
    fig.suptitle(title)
    _save(fig, path)


def plot_scan_fit(runs: list[LocalizationRun], fits: list[dict | None],
                  path: str | os.PathLike[str]) -> None:
    """The scan fit (:func:`metrics.scan_fit_points`), one row per run that has one: the
    scan points after convergence on the map, coloured by their distance to the nearest
    segment (clipped at 0.5 m), with the estimated path; and each scan's median distance
    over time, with the 10 cm line."""
    rows = [(run, fit) for run, fit in zip(runs, fits, strict=True) if fit is not None]
    if not rows:
        raise ValueError("plot_scan_fit: no run has a scan fit")
    fig = Figure(figsize=(13.0, 5.2 * len(rows)), layout="constrained")
    axes = fig.subplots(len(rows), 2, squeeze=False, width_ratios=(1.25, 1.0))
    for (ax_m, ax_t), (run, fit) in zip(axes, rows, strict=True):
        _draw_map(ax_m, run.line_map)
        pts, d = fit["points"], fit["distances"]
        step = max(1, len(pts) // 60_000)  # at most ~60k points drawn
        sc = ax_m.scatter(pts[::step, 0], pts[::step, 1], c=np.minimum(d[::step], 0.5), s=1.2,
                          cmap="plasma", norm=Normalize(0.0, 0.5), lw=0, zorder=3)
        est = run.estimates
        first = int(np.argmax(est.converged))
        ax_m.plot(est.poses[first:, 0], est.poses[first:, 1], color="#1f77b4", lw=1.2,
                  zorder=4, label="estimate after convergence")
        lo = np.minimum(pts.min(axis=0), est.poses[first:, :2].min(axis=0))
        hi = np.maximum(pts.max(axis=0), est.poses[first:, :2].max(axis=0))
        pad = 0.05 * max(float((hi - lo).max()), 1.0)
        ax_m.set_xlim(lo[0] - pad, hi[0] + pad)
        ax_m.set_ylim(lo[1] - pad, hi[1] + pad)
        ax_m.set_aspect("equal", adjustable="box")
        ax_m.set_xlabel("x [m]")
        ax_m.set_ylabel("y [m]")
        ax_m.grid(True, lw=0.3, alpha=0.5)
        ax_m.legend(loc="upper right", fontsize=8, framealpha=0.9)
        ax_m.set_title(f"{run.name}: scan points after convergence")
        fig.colorbar(sc, ax=ax_m, shrink=0.8, label="distance to nearest map segment [m] "
                     "(≥ 0.5 shown as 0.5)")
        t = (fit["scan_t_ns"] - log_start_ns(run)) / 1e9
        ax_t.plot(t, fit["scan_median_m"], color="#1f77b4", lw=1.1, marker=".", ms=3,
                  label="median distance of each scan")
        ax_t.axhline(SCAN_FIT_NEAR_M, color="0.4", ls=":", lw=1.0,
                     label=f"{100 * SCAN_FIT_NEAR_M:.0f} cm")
        ax_t.set_ylim(0.0, max(0.2, float(np.max(fit["scan_median_m"])) * 1.15))
        ax_t.set_xlabel("time [s from log start]")
        ax_t.set_ylabel("per-scan median distance [m]")
        ax_t.grid(True, lw=0.3, alpha=0.5)
        ax_t.legend(loc="upper right", fontsize=8, framealpha=0.9)
        ax_t.set_title(f"median {np.median(d):.3f} m, {100 * np.mean(d <= SCAN_FIT_NEAR_M):.1f} % "
                       "within 10 cm")
    _save(fig, path)

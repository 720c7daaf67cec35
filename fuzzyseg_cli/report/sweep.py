"""A parameter sweep's outputs: ``sweep.csv``, ``sweep.md`` and one figure per swept parameter.

One row per log and setting. The metrics are the report's (:func:`metrics.run_metrics`:
errors over every cycle from the first converged one, against ``/ground_truth``) plus the
scan fit (:func:`metrics.scan_fit`), which scores a run without ground truth. Every file
is written atomically.
"""

from __future__ import annotations

import csv
import io
import math
import os
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..io.atomic import atomic_path, write_text_atomic
from ..io.files import file_stem

# column, label with unit, format
METRICS = (
    ("converged", "converged [share of logs]", "bool"),
    ("converged_at_s", "converged at [s]", "{:.2f}"),
    ("position_mean_m", "position error mean [m]", "{:.3f}"),
    ("position_max_m", "position error max [m]", "{:.3f}"),
    ("position_p95_m", "position error p95 [m]", "{:.3f}"),
    ("heading_mean_deg", "heading error mean [°]", "{:.2f}"),
    ("heading_max_deg", "heading error max [°]", "{:.2f}"),
    ("box_containment", "box containment [share]", "{:.3f}"),
    ("cpu_s", "CPU time [s]", "{:.2f}"),
    ("scan_fit.within_10cm", "scan points within 10 cm of a wall [share]", "{:.3f}"),
    ("scan_fit.median_m", "scan point to wall, median [m]", "{:.3f}"),
)
TAIL = ("status", "error", "result")


def sweep_rows(params: Sequence[str], outcomes: Sequence) -> list[dict]:
    """The CSV rows (dicts of text) of batch outcomes; empty cells where a value is missing."""
    rows = []
    for o in outcomes:
        setting = dict(o.setting)
        m = o.metrics or {}
        row = {"log": file_stem(o.log), **{p: setting.get(p, "") for p in params}}
        for key, _, fmt in METRICS:
            v = m.get(key)
            row[key] = ("" if v is None else str(bool(v)).lower() if fmt == "bool"
                        else f"{v:.6g}" if isinstance(v, float) else str(v))
        row.update({"status": o.status, "error": o.message, "result": o.output})
        rows.append(row)
    return rows


def _number(text: str) -> float:
    if text in ("true", "false"):
        return 1.0 if text == "true" else 0.0
    try:
        return float(text)
    except ValueError:
        return math.nan


def _fmt(v: float, fmt: str) -> str:
    if not math.isfinite(v):
        return "—"
    return f"{100 * v:.0f} %" if fmt == "bool" else fmt.format(v)


def render_sweep_md(params: Sequence[str], rows: Sequence[dict], figures: Sequence[str]) -> str:
    """``sweep.md``: the mean over logs of each setting, then every row."""
    settings: dict[tuple, list[dict]] = {}
    for r in rows:
        settings.setdefault(tuple(r[p] for p in params), []).append(r)
    keys = [k for k, _, _ in METRICS]
    lines = ["# Parameter sweep", "",
             f"{len({r['log'] for r in rows})} logs × {len(settings)} settings = {len(rows)} "
             "runs. Errors are against the ground truth over every cycle from the first "
             "converged one (empty without ground truth or convergence); the scan fit is the "
             "share of laser returns after convergence, placed by the estimate, that lie within "
             "10 cm of a map segment, and their median distance: it needs no ground truth.", "",
             "## Mean over logs, per setting", "",
             "| " + " | ".join([*params, "runs ok", *(lbl for _, lbl, _ in METRICS)]) + " |",
             "|" + "---|" * len(params) + "---:|" * (len(METRICS) + 1)]
    for setting, group in settings.items():
        ok = sum(r["status"] in ("done", "up to date") for r in group)
        cells = []
        for key, _, fmt in METRICS:
            vals = np.array([_number(r[key]) for r in group])
            vals = vals[np.isfinite(vals)]
            cells.append(_fmt(float(vals.mean()) if len(vals) else math.nan, fmt))
        lines.append("| " + " | ".join([*setting, f"{ok}/{len(group)}", *cells]) + " |")
    lines += ["", "## Every run", "",
              "| log | " + " | ".join([*params, *keys, "status"]) + " |",
              "|---|" + "---|" * len(params) + "---:|" * len(keys) + "---|"]
    for r in rows:
        status = r["status"] + (f": {r['error']}" if r["error"] else "")
        lines.append("| " + " | ".join([r["log"], *(r[p] for p in params),
                                         *(r[k] or "—" for k in keys),
                                         status.replace("|", "\\|")]) + " |")
    lines += ["", "## Figures", ""]
    lines += [f"![{f}]({f})" for f in figures]
    return "\n".join(lines) + "\n"


def plot_sweep(param: str, params: Sequence[str], rows: Sequence[dict],
               path: str | os.PathLike[str]) -> None:
    """Each metric against the values of ``param`` (in the order swept): a thin line per
    log (and per value of the other swept parameters), the mean over them bold (PNG)."""
    values = list(dict.fromkeys(r[param] for r in rows))
    x = {v: i for i, v in enumerate(values)}
    others = [p for p in params if p != param]
    fig = Figure(figsize=(16.0, 10.0), layout="constrained")
    axes = fig.subplots(3, 4).ravel()
    for ax, (key, label, _) in zip(axes, METRICS, strict=False):
        lines: dict[tuple, dict[int, float]] = {}
        for r in rows:
            lines.setdefault((r["log"], *(r[p] for p in others)), {})[x[r[param]]] = \
                _number(r[key])
        for pts in lines.values():
            xs = sorted(pts)
            ax.plot(xs, [pts[i] for i in xs], color="0.6", lw=0.8, marker="o", ms=3)
        mean = [np.nanmean([pts.get(i, math.nan) for pts in lines.values()])
                if any(math.isfinite(pts.get(i, math.nan)) for pts in lines.values())
                else math.nan for i in range(len(values))]
        ax.plot(range(len(values)), mean, color="#1f77b4", lw=2.2, marker="o", ms=5)
        ax.set_xticks(range(len(values)), values, fontsize=8)
        ax.set_title(label, fontsize=9)
        ax.grid(True, lw=0.3, alpha=0.5)
    for ax in axes[len(METRICS):]:
        ax.set_axis_off()
    grey = "one log" + (" and value of " + ", ".join(others) if others else "")
    axes[-1].text(0.0, 0.5, f"x: {param}\ngrey: {grey}\nblue: mean", fontsize=10,
                  va="center")
    fig.suptitle(f"Sweep of {param}")
    FigureCanvasAgg(fig)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)


def figure_name(param: str) -> str:
    return "sweep-" + re.sub(r"[^A-Za-z0-9_.-]", "_", param) + ".png"


def write_sweep(out_dir: str | os.PathLike[str], params: Sequence[str],
                outcomes: Sequence) -> list[Path]:
    """Write ``sweep.csv``, ``sweep.md`` and ``sweep-<param>.png`` into ``out_dir``; return
    their paths. Rows of failed or interrupted runs are kept, with empty metrics."""
    out = Path(out_dir)
    rows = sweep_rows(params, outcomes)
    buf = io.StringIO()
    fields = ["log", *params, *(k for k, _, _ in METRICS), *TAIL]
    writer = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    write_text_atomic(out / "sweep.csv", buf.getvalue())
    figures = []
    if rows:
        for p in params:
            plot_sweep(p, params, rows, out / figure_name(p))
            figures.append(figure_name(p))
    write_text_atomic(out / "sweep.md", render_sweep_md(params, rows, figures))
    return [out / "sweep.csv", out / "sweep.md", *(out / f for f in figures)]

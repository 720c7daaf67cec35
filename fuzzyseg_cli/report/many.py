"""The report on many runs: a table with one row per run, summary statistics over the runs,
and one figure of their distributions (``runs.png``) instead of per-run panels.

The records are the run records of :func:`metrics.run_metrics` (docs/formats.md,
"Reports"); a metric missing from a run (no ground truth, never converged) is left out of
that metric's statistics, and the statistics say over how many runs each is taken.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..io.atomic import atomic_path

MAX_PANELS = 6  # runs; beyond this the report has no per-run panels

# label with unit, key, sub-key, format
COLUMNS = (
    ("converged at [s]", "convergence_time_s", None, "{:.2f}"),
    ("position mean [m]", "position_error_m", "mean", "{:.3f}"),
    ("position max [m]", "position_error_m", "max", "{:.3f}"),
    ("position p95 [m]", "position_error_m", "p95", "{:.3f}"),
    ("heading mean [°]", "heading_error_deg", "mean", "{:.2f}"),
    ("heading max [°]", "heading_error_deg", "max", "{:.2f}"),
    ("box containment [%]", "box_containment", None, "pct"),
    ("CPU [s]", "cpu_s", None, "{:.2f}"),
    ("real-time factor [×]", "realtime_factor", None, "{:.1f}"),
)


def _value(record: dict, key: str, sub: str | None) -> float | None:
    v = record.get(key)
    if sub is not None:
        v = None if v is None else v.get(sub)
    return None if v is None or not math.isfinite(float(v)) else float(v)


def _fmt(v: float | None, fmt: str) -> str:
    if v is None:
        return "—"
    return f"{100.0 * v:.1f}" if fmt == "pct" else fmt.format(v)


def _esc(text: str) -> str:
    return text.replace("|", "\\|")


def runs_table(records: Sequence[dict]) -> list[str]:
    """Markdown lines: one row per run, one column per metric."""
    lines = ["| run | converged | " + " | ".join(c[0] for c in COLUMNS) + " |",
             "|---|---|" + "---:|" * len(COLUMNS)]
    for r in records:
        cells = [_fmt(_value(r, key, sub), fmt) for _, key, sub, fmt in COLUMNS]
        lines.append(f"| {_esc(r['name'])} | {'yes' if r['converged'] else '**no**'} | "
                     + " | ".join(cells) + " |")
    return lines


def summary_stats(records: Sequence[dict]) -> dict[str, dict[str, float | int | None]]:
    """Per metric label: ``runs`` (with a value), ``mean``, ``median``, ``min``, ``max``."""
    out = {}
    for label, key, sub, _ in COLUMNS:
        vals = np.array([v for r in records if (v := _value(r, key, sub)) is not None])
        out[label] = {"runs": int(len(vals)),
                      **({k: float(f(vals)) for k, f in (("mean", np.mean), ("median", np.median),
                                                         ("min", np.min), ("max", np.max))}
                         if len(vals) else dict.fromkeys(("mean", "median", "min", "max")))}
    return out


def summary_table(records: Sequence[dict]) -> list[str]:
    """Markdown lines: converged count, then mean, median, min and max of each metric."""
    n = len(records)
    conv = sum(bool(r["converged"]) for r in records)
    stats = summary_stats(records)
    lines = [f"{conv} of {n} runs converged.", "",
             "| metric | runs | mean | median | min | max |", "|---|---:|---:|---:|---:|---:|"]
    for label, _, _, fmt in COLUMNS:
        s = stats[label]
        lines.append(f"| {label} | {s['runs']} | " + " | ".join(
            _fmt(s[k], fmt) for k in ("mean", "median", "min", "max")) + " |")
    return lines


def plot_runs(records: Sequence[dict], path: str | os.PathLike[str]) -> None:
    """``runs.png``: a histogram over the runs of each metric (PNG, 110 dpi)."""
    fig = Figure(figsize=(14.0, 8.0), layout="constrained")
    axes = fig.subplots(3, 3).ravel()
    for ax, (label, key, sub, fmt) in zip(axes, COLUMNS, strict=True):
        vals = np.array([v for r in records if (v := _value(r, key, sub)) is not None])
        if fmt == "pct":
            vals = 100.0 * vals
        if len(vals):
            ax.hist(vals, bins=min(30, max(5, len(vals) // 3)), color="#1f77b4", alpha=0.85)
            ax.axvline(float(np.median(vals)), color="black", ls="--", lw=1.0)
        else:
            ax.text(0.5, 0.5, "no run has this value", transform=ax.transAxes, ha="center",
                    va="center", color="0.4")
        ax.set_title(f"{label} ({len(vals)} runs)", fontsize=10)
        ax.set_ylabel("runs")
        ax.grid(True, lw=0.3, alpha=0.5)
    conv = sum(bool(r["converged"]) for r in records)
    fig.suptitle(f"{len(records)} runs, {conv} converged (dashed: median)")
    FigureCanvasAgg(fig)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)


def render_many(records: Sequence[dict], notes: Sequence[str]) -> str:
    """``report.md`` for more than :data:`MAX_PANELS` runs: table, statistics, figure."""
    lines = ["# Localization report", "",
             f"{len(records)} runs. Errors are against the ground truth over every cycle from "
             "the first converged one to the end of the log; times count from the log's start; "
             "box containment is the share of those cycles whose uncertainty box holds the true "
             "pose. With more than "
             f"{MAX_PANELS} runs there are no per-run figures: report a few of them for those.",
             "", "## Summary over the runs", "", *summary_table(records), "",
             "![distributions over the runs](runs.png)", "", "## Runs", "",
             *runs_table(records), ""]
    if notes:
        lines += ["## Notes", "", *(f"- {n}" for n in notes), ""]
    return "\n".join(lines)

"""The report folder: ``metrics.json``, ``trajectory.png``, ``errors.png`` and ``report.md``
(more than :data:`many.MAX_PANELS` runs: ``runs.png`` instead of the two per-run figures).

``metrics.json`` is ``{"runs": [...], "compare": [...]}``: one docs/formats.md run record per
localization run (:func:`metrics.run_metrics`) and, for each ``--compare NAME=FILE.tum``
trajectory, the same keys computed against the *first* run's ground truth
(:func:`metrics.track_metrics`); ``compare`` is empty when that run has no ground truth.
Every file is written atomically.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from pathlib import Path

from ..errors import FuzzysegError
from ..io.atomic import write_text_atomic
from ..records import LocalizationRun, PoseTrack
from .many import MAX_PANELS, plot_runs, render_many, summary_table
from .metrics import RPE_DELTA_S, run_metrics, track_metrics
from .plots import plot_errors, plot_trajectory

# (label with unit, key, sub-key, format); None formats as "—".
ROWS = (
    ("converged", "converged", None, "bool"),
    ("convergence time [s]", "convergence_time_s", None, "{:.2f}"),
    ("position error max [m]", "position_error_m", "max", "{:.3f}"),
    ("position error mean [m]", "position_error_m", "mean", "{:.3f}"),
    ("position error RMSE [m]", "position_error_m", "rmse", "{:.3f}"),
    ("position error p95 [m]", "position_error_m", "p95", "{:.3f}"),
    ("heading error max [°]", "heading_error_deg", "max", "{:.2f}"),
    ("heading error mean [°]", "heading_error_deg", "mean", "{:.2f}"),
    ("heading error RMSE [°]", "heading_error_deg", "rmse", "{:.2f}"),
    ("heading error p95 [°]", "heading_error_deg", "p95", "{:.2f}"),
    ("box containment [%]", "box_containment", None, "pct"),
    ("ATE RMSE, unaligned [m]", "ate_rmse_m", None, "{:.3f}"),
    (f"RPE translation RMSE, Δt = {RPE_DELTA_S:g} s [m]", "rpe_trans_rmse_m", None, "{:.3f}"),
    (f"RPE rotation RMSE, Δt = {RPE_DELTA_S:g} s [°]", "rpe_rot_rmse_deg", None, "{:.2f}"),
    ("cycles", "cycles", None, "{:d}"),
    ("CPU time [s]", "cpu_s", None, "{:.2f}"),
    ("log duration [s]", "log_duration_s", None, "{:.1f}"),
    ("real-time factor [× real time]", "realtime_factor", None, "{:.1f}"),
)


def _cell(record: dict, key: str, sub: str | None, fmt: str) -> str:
    value = record.get(key)
    if sub is not None:
        value = None if value is None else value.get(sub)
    if value is None:
        return "—"
    if fmt == "bool":
        return "yes" if value else "**no**"
    if fmt == "pct":
        return f"{100.0 * value:.1f}"
    return fmt.format(value)


def _md_escape(text: str) -> str:
    return text.replace("|", "\\|")


def _notes(runs: list[LocalizationRun], records: list[dict], compare_records: list[dict],
           compare: dict[str, PoseTrack] | None) -> list[str]:
    notes = []
    for run, rec in zip(runs, records, strict=True):
        name = _md_escape(rec["name"])
        if run.ground_truth is None or len(run.ground_truth) == 0:
            notes.append(f"**{name}** has no ground truth: errors, box containment, ATE and "
                         "RPE cannot be computed.")
        if not rec["converged"]:
            notes.append(f"**{name}** never converged: no estimate was reliable, so no errors "
                         "are reported for it (the error figure shows its errors faint).")
        elif rec["box_containment"] is not None and rec["box_containment"] < 1.0:
            pct = 100.0 * (1.0 - rec["box_containment"])
            notes.append(f"**{name}**: the uncertainty box missed the true pose in {pct:.1f} % "
                         "of the evaluated cycles (red crosses in the error figure).")
    if compare and not compare_records:
        notes.append("The compared trajectories (" + ", ".join(_md_escape(n) for n in compare)
                     + ") are drawn but not evaluated: the first run has no ground truth.")
    return notes


def render_markdown(records: list[dict], compare_records: list[dict], notes: list[str]) -> str:
    """``report.md``: one column per run (and per compared trajectory), one row per metric."""
    cols = [_md_escape(r["name"]) for r in records]
    cols += [f"{_md_escape(r['name'])} (compared)" for r in compare_records]
    allrec = list(records) + list(compare_records)
    lines = ["# Localization report", "",
             "Errors are against the ground truth, interpolated to each estimate's time, over "
             "every cycle from the first converged one to the end of the log (a later loss of "
             "convergence does not hide errors). Times count from the log's start. "
             "*Box containment* is the share of those cycles whose uncertainty box (x, y and "
             "heading interval) holds the true pose. ATE is not aligned: the estimates are "
             "already in the `map` frame. Real-time factor = log duration / CPU time.", "",
             "| metric | " + " | ".join(cols) + " |",
             "|---|" + "---:|" * len(cols)]
    for label, key, sub, fmt in ROWS:
        lines.append(f"| {label} | " + " | ".join(_cell(r, key, sub, fmt) for r in allrec) + " |")
    lines.append("")
    if compare_records:
        lines += ["Compared trajectories are evaluated against the first run's ground truth over "
                  "every pose inside its time span; they have no convergence flag, box or CPU "
                  "time.", ""]
    if notes:
        lines += ["## Notes", ""] + [f"- {n}" for n in notes] + [""]
    lines += ["## Trajectory", "",
              "Map (walls black, glass light blue, dark surfaces grey), ground truth (green), "
              "estimates coloured by reliability after convergence and faint before it, "
              "uncertainty boxes (orange) at regular intervals.", "",
              "![trajectory](trajectory.png)", "",
              "## Errors over time", "",
              "Position and heading error; the dashed line marks convergence, the shaded part "
              "before it is not counted, red crosses are cycles whose box missed the true pose.",
              "", "![errors](errors.png)", ""]
    return "\n".join(lines)


def make_report(runs: list[LocalizationRun], out_dir: str | os.PathLike[str],
                compare: dict[str, PoseTrack] | None = None) -> dict:
    """Write ``metrics.json``, ``trajectory.png``, ``errors.png`` and ``report.md`` into
    ``out_dir`` (created if needed); return the metrics dict ``{"runs": [...], "compare": [...]}``.
    """
    runs = list(runs)
    if not runs:
        raise FuzzysegError("report: no localization runs given")
    if len(runs) > MAX_PANELS:  # a table and statistics, no per-run panels
        return make_many_report(runs, out_dir, compare)
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise FuzzysegError(f"{out}: cannot create report folder ({exc})") from None
    records = [run_metrics(run) for run in runs]
    truth = runs[0].ground_truth
    compare_records = []
    if compare and truth is not None and len(truth):
        compare_records = [track_metrics(name, track, truth) for name, track in compare.items()]
    metrics = {"runs": records, "compare": compare_records}
    write_text_atomic(out / "metrics.json", json.dumps(metrics, indent=2, allow_nan=False) + "\n")
    notes = _notes(runs, records, compare_records, compare)
    plot_trajectory(runs, out / "trajectory.png", compare)
    plot_errors(runs, out / "errors.png")
    text = render_markdown(records, compare_records, notes)
    if len(runs) > 1:
        text += "\n".join(["## Summary over the runs", "", *summary_table(records), ""])
    write_text_atomic(out / "report.md", text)
    return metrics


def make_many_report(runs: Iterable[LocalizationRun], out_dir: str | os.PathLike[str],
                     compare: dict[str, PoseTrack] | None = None) -> dict:
    """:func:`make_report` for many runs, holding one run at a time: ``runs`` may be a
    generator reading them (``metrics.json``, ``runs.png``, ``report.md``; no per-run
    panels). Compared trajectories are scored against the first run's ground truth."""
    out = Path(out_dir)
    records: list[dict] = []
    notes: list[str] = []
    compare_records: list[dict] = []
    for k, run in enumerate(runs):
        rec = run_metrics(run)
        if k == 0 and compare and run.ground_truth is not None and len(run.ground_truth):
            compare_records = [track_metrics(name, track, run.ground_truth)
                               for name, track in compare.items()]
        notes += _notes([run], [rec], [], None)
        records.append(rec)
    if not records:
        raise FuzzysegError("report: no localization runs given")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise FuzzysegError(f"{out}: cannot create report folder ({exc})") from None
    metrics = {"runs": records, "compare": compare_records}
    write_text_atomic(out / "metrics.json", json.dumps(metrics, indent=2, allow_nan=False) + "\n")
    plot_runs(records, out / "runs.png")
    write_text_atomic(out / "report.md", render_many(records, notes))
    return metrics


def report_files(n_runs: int) -> tuple[str, ...]:
    """The files :func:`make_report` writes for ``n_runs`` runs."""
    if n_runs > MAX_PANELS:
        return ("metrics.json", "runs.png", "report.md")
    return ("metrics.json", "trajectory.png", "errors.png", "report.md")

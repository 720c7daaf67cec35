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
from .metrics import RPE_DELTA_S, run_errors, run_metrics, scan_fit_points, track_metrics
from .plots import plot_errors, plot_scan_fit, plot_trajectory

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
    ("RPE pairs", "rpe_pairs", None, "{:d}"),
    ("scan fit: median distance to the map [m]", "scan_fit", "median_m", "{:.3f}"),
    ("scan fit: p90 distance to the map [m]", "scan_fit", "p90_m", "{:.3f}"),
    ("scan fit: points within 10 cm [%]", "scan_fit", "within_10cm", "pct"),
    ("scan fit: scans scored", "scan_fit", "scans", "{:d}"),
    ("cycles", "cycles", None, "{:d}"),
    ("CPU time [s]", "cpu_s", None, "{:.2f}"),
    ("log duration [s]", "log_duration_s", None, "{:.1f}"),
    ("real-time factor [× real time]", "realtime_factor", None, "{:.1f}"),
)


#: Rows that need ground truth (left out of report.md when no run has any).
TRUTH_KEYS = ("position_error_m", "heading_error_deg", "box_containment", "ate_rmse_m",
              "rpe_trans_rmse_m", "rpe_rot_rmse_deg", "rpe_pairs")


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


def _file_safe(text: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in text) or "run"


def _md_escape(text: str) -> str:
    return text.replace("|", "\\|")


def _notes(runs: list[LocalizationRun], records: list[dict], compare_records: list[dict],
           compare: dict[str, PoseTrack] | None) -> list[str]:
    notes = []
    for run, rec in zip(runs, records, strict=True):
        name = _md_escape(rec["name"])
        truth = run.ground_truth is not None and len(run.ground_truth) > 0
        if not truth:
            fit = rec["scan_fit"]
            how = ("its accuracy is judged by the scan fit alone" if fit is not None else
                   "and its results carry no scans (run `fuzzyseg localize` without "
                   "`--no-inputs`), so nothing measures its accuracy but its reliability")
            notes.append(f"**{name}** has no ground truth: {how}.")
        if not rec["converged"]:
            what = "no errors are reported for it (the error figure shows them faint)" if truth \
                else "there is no scan fit for it"
            notes.append(f"**{name}** never converged: no estimate was reliable, so {what}.")
        elif rec["box_containment"] is not None and rec["box_containment"] < 1.0:
            pct = 100.0 * (1.0 - rec["box_containment"])
            notes.append(f"**{name}**: the uncertainty box missed the true pose in {pct:.1f} % "
                         "of the evaluated cycles (red crosses in the error figure).")
    if compare and not compare_records:
        notes.append("The compared trajectories (" + ", ".join(_md_escape(n) for n in compare)
                     + ") are drawn but not evaluated: the first run has no ground truth.")
    return notes


SCAN_FIT_TEXT = ("The *scan fit* needs no ground truth: every laser return (not max range) "
                 "of every scan from the first converged cycle on, projected through the "
                 "estimate and the laser mount, and its distance to the nearest segment of the "
                 "map used for localization. Furniture, people and anything else not in the "
                 "map lengthen its tail (p90) without any localization error; the median "
                 "and the share within 10 cm measure the fit.")


def render_markdown(records: list[dict], compare_records: list[dict], notes: list[str],
                    starts: list[str] | None = None,
                    trajectories: list[str] | None = None) -> str:
    """``report.md``: one column per run (and per compared trajectory), one row per metric;
    rows that need ground truth only when some run has it, scan-fit rows only when some run
    has a scan fit. ``starts``: how each run's belief started."""
    cols = [_md_escape(r["name"]) for r in records]
    cols += [f"{_md_escape(r['name'])} (compared)" for r in compare_records]
    allrec = list(records) + list(compare_records)
    truth = any(r["position_error_m"]["mean"] is not None for r in allrec) or bool(
        compare_records)
    fit = any(r.get("scan_fit") is not None for r in records)
    intro = []
    if truth:
        intro.append("Errors are against the ground truth, interpolated to each estimate's "
                     "time, over every cycle from the first converged one to the end of the "
                     "log (a later loss of convergence does not hide errors). *Box "
                     "containment* is the share of those cycles whose uncertainty box (x, y "
                     "and heading interval) holds the true pose. ATE is not aligned: the "
                     "estimates are already in the `map` frame.")
    else:
        intro.append("No run has ground truth, so there are no errors to report"
                     + (": the scan fit below measures how well the estimates fit the map."
                        if fit else "."))
    if fit:
        intro.append(SCAN_FIT_TEXT)
    intro.append("Times count from the log's start. Real-time factor = log duration / CPU "
                 "time.")
    lines = ["# Localization report", "", " ".join(intro), ""]
    if starts:
        lines += ["Start of the belief: " + "; ".join(
            f"**{_md_escape(r['name'])}**: {s}" for r, s in zip(records, starts, strict=True))
            + ".", ""]
    lines += ["| metric | " + " | ".join(cols) + " |", "|---|" + "---:|" * len(cols)]
    for label, key, sub, fmt in ROWS:
        if (key in TRUTH_KEYS and not truth) or (key == "scan_fit" and not fit):
            continue
        lines.append(f"| {label} | " + " | ".join(_cell(r, key, sub, fmt) for r in allrec) + " |")
    lines.append("")
    if compare_records:
        lines += ["Compared trajectories are evaluated against the first run's ground truth over "
                  "every pose inside its time span; they have no convergence flag, box or CPU "
                  "time.", ""]
    if notes:
        lines += ["## Notes", ""] + [f"- {n}" for n in notes] + [""]
    gt = " ground truth (green)," if truth else ""
    lines += ["## Trajectory", "",
              f"Map (walls black, glass light blue, dark surfaces grey),{gt} estimates "
              "coloured by reliability after convergence and faint before it, uncertainty "
              "boxes (orange) at regular intervals after convergence."
              + (" One figure per world." if trajectories and len(trajectories) > 1 else ""),
              ""]
    for name in trajectories or ["trajectory.png"]:
        lines += [f"![trajectory]({name})", ""]
    if truth:
        lines += ["## Errors over time", "",
                  "Position and heading error, and the reliability of the estimate; the dashed "
                  "line marks convergence, the shaded part before it is not counted, red "
                  "crosses are cycles whose box missed the true pose"
                  + (", compared trajectories dashed." if compare_records else "."),
                  "", "![errors](errors.png)", ""]
    else:
        lines += ["## Reliability over time", "",
                  "The reliability of the estimate; the dashed line marks convergence.", "",
                  "![reliability](errors.png)", ""]
    if fit:
        lines += ["## Scan fit", "",
                  "Left: the scan points after convergence on the map, coloured by their "
                  "distance to the nearest map segment. Right: each scan's median distance "
                  "over time.", "", "![scan fit](scan_fit.png)", ""]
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
    first = run_errors(runs[0])["first_converged"]
    if compare and truth is not None and len(truth) and first is not None:
        st = runs[0].estimates.stamps_ns
        window = (int(st[first]), int(st[-1]))  # the first run's evaluated cycles
        compare_records = [track_metrics(name, track, truth, window)
                           for name, track in compare.items()]
    metrics = {"runs": records, "compare": compare_records}
    write_text_atomic(out / "metrics.json", json.dumps(metrics, indent=2, allow_nan=False) + "\n")
    worlds: dict[str, list[LocalizationRun]] = {}  # runs in different maps: one figure each
    for run in runs:
        key = run.line_map.to_json() if run.line_map is not None else ""
        worlds.setdefault(key, []).append(run)
    trajectories = ["trajectory.png"]
    plot_trajectory(runs, out / "trajectory.png", compare)
    if len(worlds) > 1:
        trajectories = []
        for group in worlds.values():
            name = f"trajectory-{_file_safe(group[0].name)}.png"
            plot_trajectory(group, out / name, compare if group[0] is runs[0] else None)
            trajectories.append(name)
    plot_errors(runs, out / "errors.png", compare)
    fits = [scan_fit_points(r.scans, r.estimates.stamps_ns, r.estimates.poses,
                            r.estimates.converged, r.line_map) for r in runs]
    if any(f is not None for f in fits):
        plot_scan_fit(runs, fits, out / "scan_fit.png")
    notes = _notes(runs, records, compare_records, compare)
    starts = [run.run_info.extra.get("start", "total ignorance (uniform belief)") for run in runs]
    text = render_markdown(records, compare_records, notes, starts, trajectories)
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
        first = run_errors(run)["first_converged"] if k == 0 else None
        if first is not None and compare and run.ground_truth is not None \
                and len(run.ground_truth):
            st = run.estimates.stamps_ns
            window = (int(st[first]), int(st[-1]))  # the first run's evaluated cycles
            compare_records = [track_metrics(name, track, run.ground_truth, window)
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

"""The report on many runs: a runs table and statistics; beyond 6 runs no per-run panels."""

from __future__ import annotations

import json

from test_report_outputs import synthetic_run

from fuzzyseg_cli.report.many import MAX_PANELS, summary_stats
from fuzzyseg_cli.report.report import make_report, report_files


def test_beyond_six_runs_a_table_and_statistics_without_per_run_panels(tmp_path):
    runs = [synthetic_run(f"run-{k}", seed=k, duration_s=20.0) for k in range(MAX_PANELS + 1)]
    runs.append(synthetic_run("lost", seed=99, duration_s=20.0, converge_at=None))
    make_report(runs, tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(report_files(len(runs)))
    assert not (tmp_path / "trajectory.png").exists()
    assert (tmp_path / "runs.png").stat().st_size > 10_000
    md = (tmp_path / "report.md").read_text()
    assert "7 of 8 runs converged." in md
    assert md.count("| run-") == MAX_PANELS + 1 and "| lost | **no** |" in md
    assert len(json.loads((tmp_path / "metrics.json").read_text())["runs"]) == 8


def test_a_few_runs_keep_their_panels_and_gain_the_statistics(tmp_path):
    make_report([synthetic_run("a", seed=1), synthetic_run("b", seed=2)], tmp_path)
    assert (tmp_path / "trajectory.png").exists() and (tmp_path / "errors.png").exists()
    assert "## Summary over the runs" in (tmp_path / "report.md").read_text()


def test_statistics_leave_out_runs_without_a_value():
    records = [{"name": "a", "converged": True, "convergence_time_s": 2.0, "cpu_s": 1.0},
               {"name": "b", "converged": False, "convergence_time_s": None, "cpu_s": 3.0}]
    s = summary_stats(records)
    assert s["converged at [s]"] == {"runs": 1, "mean": 2.0, "median": 2.0, "min": 2.0,
                                     "max": 2.0}
    assert s["CPU [s]"]["runs"] == 2 and s["CPU [s]"]["mean"] == 2.0
    assert s["position mean [m]"]["runs"] == 0 and s["position mean [m]"]["mean"] is None

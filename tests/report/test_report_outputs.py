"""The report's PNGs, metrics.json and report.md on synthetic localization runs."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from matplotlib import image as mpimg

from fuzzyseg_cli.errors import FuzzysegError
from fuzzyseg_cli.geometry import wrap_angle as wrap
from fuzzyseg_cli.linemap import LineMap
from fuzzyseg_cli.records import Estimates, LocalizationRun, PoseTrack, RunInfo
from fuzzyseg_cli.report.metrics import RUN_KEYS, STAT_KEYS, read_tum, write_tum
from fuzzyseg_cli.report.plots import plot_errors, plot_trajectory
from fuzzyseg_cli.report.report import make_report

S = 1_000_000_000
T0 = 1_700_000_000 * S


def office_map() -> LineMap:
    """A 12.5 m × 9.1 m office with a partition, a glass pane and a dark cabinet."""
    segs = [((0, 0), (12.5, 0), "wall"), ((12.5, 0), (12.5, 9.1), "wall"),
            ((12.5, 9.1), (0, 9.1), "wall"), ((0, 9.1), (0, 0), "wall"),
            ((6.0, 0), (6.0, 3.5), "wall"), ((6.0, 5.5), (6.0, 9.1), "glass"),
            ((9.0, 6.0), (11.0, 6.0), "dark")]
    return LineMap(np.array([s[0] for s in segs], float), np.array([s[1] for s in segs], float),
                   np.array([s[2] for s in segs]))


def synthetic_run(name: str = "office-seed0", seed: int = 0, duration_s: float = 60.0,
                  converge_at: float | None = 5.0, truth: bool = True) -> LocalizationRun:
    """A loop around the office at 10 Hz: scattered guesses before ``converge_at`` [s], then
    the truth plus ~5 cm / ~2° noise, a box of about ±0.15 m / ±6° that misses now and then."""
    rng = np.random.default_rng(seed)
    n = int(duration_s * 10) + 1
    t = np.arange(n) / 10.0
    a = 2 * math.pi * t / duration_s
    true = np.column_stack([6.25 + 4.5 * np.cos(a), 4.55 + 3.2 * np.sin(a), wrap(a + math.pi / 2)])
    est = true + np.column_stack([rng.normal(0, 0.05, n), rng.normal(0, 0.05, n),
                                  rng.normal(0, math.radians(2), n)])
    est[:, 2] = wrap(est[:, 2])
    conv = np.zeros(n, bool) if converge_at is None else t >= converge_at
    pre = ~conv
    est[pre, :2] = rng.uniform([0.5, 0.5], [12.0, 8.6], (pre.sum(), 2))
    est[pre, 2] = rng.uniform(-math.pi, math.pi, pre.sum())
    half = np.where(conv, 0.15, 3.0) * (1 + 0.3 * np.sin(a * 3)) ** 2
    ht = np.where(conv, math.radians(6), math.pi)
    rel = np.where(conv, 0.6 + 0.35 * np.abs(np.sin(a * 2)), 0.1 * t / max(converge_at or 1, 1))
    estimates = Estimates(stamps_ns=T0 + (t * S).astype(np.int64), poses=est,
                          reliability=np.clip(rel, 0, 1), converged=conv,
                          box_x=np.column_stack([est[:, 0] - half, est[:, 0] + half]),
                          box_y=np.column_stack([est[:, 1] - half, est[:, 1] + half]),
                          box_theta=np.column_stack([est[:, 2] - ht, est[:, 2] + ht]))
    tt = np.arange(0, duration_s + 1e-9, 0.02)
    ta = 2 * math.pi * tt / duration_s
    gt_poses = np.column_stack([6.25 + 4.5 * np.cos(ta), 4.55 + 3.2 * np.sin(ta),
                                wrap(ta + math.pi / 2)])
    gt = PoseTrack(T0 + np.round(tt * S).astype(np.int64), gt_poses, frame_id="map")
    info = RunInfo(cycles=n, cpu_s=1.5, wall_s=1.9)
    return LocalizationRun(name, estimates, gt if truth else None, office_map(), run_info=info)


def distinct_colours(path: Path) -> int:
    img = mpimg.imread(path)
    rgb = (img[..., :3] * 255).astype(np.uint8).reshape(-1, 3)
    return len(np.unique(rgb, axis=0))


def test_trajectory_png_has_map_truth_estimate_and_colourbar(tmp_path):
    out = tmp_path / "trajectory.png"
    plot_trajectory([synthetic_run()], out)
    img = mpimg.imread(out)
    assert img.shape[0] > 600 and img.shape[1] > 900
    # Map and truth alone give ~600 colours; the reliability-coloured estimates give thousands.
    assert distinct_colours(out) > 2000
    rgb = img[..., :3]
    green = (np.abs(rgb - np.array([0x2c, 0xa0, 0x2c]) / 255).max(axis=2) < 0.05).sum()
    assert green > 500  # the ground-truth line is drawn
    assert not list(tmp_path.glob(".*.part"))


def test_errors_png_several_runs_and_never_converged(tmp_path):
    out = tmp_path / "errors.png"
    runs = [synthetic_run(), synthetic_run("late", seed=1, converge_at=20.0),
            synthetic_run("lost", seed=2, converge_at=None)]
    plot_errors(runs, out)
    assert out.stat().st_size > 30_000
    assert distinct_colours(out) > 2000
    rgb = mpimg.imread(out)[..., :3]
    red = ((rgb[..., 0] > 0.9) & (rgb[..., 1] < 0.15) & (rgb[..., 2] < 0.15)).sum()
    assert red > 200  # crosses where the box missed the true pose


def test_plots_without_ground_truth_or_map(tmp_path):
    run = synthetic_run(truth=False)
    run.line_map = None
    plot_trajectory([run], tmp_path / "t.png")
    plot_errors([run], tmp_path / "e.png")
    assert (tmp_path / "t.png").stat().st_size > 10_000
    assert (tmp_path / "e.png").stat().st_size > 10_000


def test_make_report_writes_contract_metrics_markdown_and_images(tmp_path):
    runs = [synthetic_run(), synthetic_run("never", seed=3, converge_at=None)]
    # An external trajectory: the truth shifted by 0.2 m in x, written and read back as TUM.
    gt = runs[0].ground_truth
    tum = tmp_path / "amcl.tum"
    write_tum(tum, gt.stamps_ns[::5], gt.poses[::5] + [0.2, 0.0, 0.0])
    out = tmp_path / "report"
    metrics = make_report(runs, out, compare={"amcl": read_tum(tum)})

    on_disk = json.loads((out / "metrics.json").read_text())
    assert on_disk == metrics
    assert set(on_disk) == {"runs", "compare"}
    for rec in on_disk["runs"] + on_disk["compare"]:
        assert tuple(rec) == RUN_KEYS
        assert tuple(rec["position_error_m"]) == STAT_KEYS
        assert tuple(rec["heading_error_deg"]) == STAT_KEYS
    good, never = on_disk["runs"]
    assert good["converged"] and good["convergence_time_s"] == pytest.approx(5.0)
    assert 0.02 < good["position_error_m"]["rmse"] < 0.12
    assert 0.5 < good["box_containment"] < 1.0  # the fixture's box misses now and then
    assert good["cycles"] == 601 and good["realtime_factor"] == pytest.approx(40.0)
    assert never["converged"] is False and never["position_error_m"]["max"] is None
    amcl = on_disk["compare"][0]
    assert amcl["name"] == "amcl"
    assert amcl["position_error_m"]["max"] == pytest.approx(0.2, abs=1e-4)

    md = (out / "report.md").read_text()
    assert "| metric | office-seed0 | never | amcl (compared) |" in md
    assert "position error RMSE [m]" in md and "heading error max [°]" in md
    assert "never converged" in md
    assert "![trajectory](trajectory.png)" in md and "![errors](errors.png)" in md
    for png in ("trajectory.png", "errors.png"):
        assert (out / png).stat().st_size > 30_000
        assert distinct_colours(out / png) > 100
    assert sorted(p.name for p in out.iterdir()) == ["errors.png", "metrics.json", "report.md",
                                                     "trajectory.png"]


def test_make_report_without_runs_is_a_user_error(tmp_path):
    with pytest.raises(FuzzysegError):
        make_report([], tmp_path)

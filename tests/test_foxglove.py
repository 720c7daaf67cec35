"""Results that Foxglove and RViz show whole (docs/formats.md "Localization results"):
the TF tree of REP 105, the map, the box markers, the log's own topics copied in, and
files that Foxglove's own decoders and an MCAP validator accept."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fuzzyseg_cli.cli import main
from fuzzyseg_cli.geometry import compose, interpolate_track, wrap_angle
from fuzzyseg_cli.io.cdr import frame_name, pack_tf, stamp_of, yaw_of
from fuzzyseg_cli.io.container import McapOut, open_bag, write_mcap
from fuzzyseg_cli.io.logs import read_log, write_log
from fuzzyseg_cli.io.messages import TF_MESSAGE, new, typestore
from fuzzyseg_cli.io.results import read_results
from fuzzyseg_cli.io.tf import transform_msg

pytestmark = pytest.mark.slow

T0 = 1_700_000_000_000_000_000
FOXGLOVE = Path(__file__).resolve().parents[2] / "shared" / "tools" / "foxglove-decode"
DOCTOR = shutil.which("pymcap-cli", path=str(Path(sys.executable).parent)) or shutil.which(
    "pymcap-cli")


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("foxglove")
    log, res = d / "office-seed1.mcap", d / "office-seed1.localized.mcap"
    assert main(["simulate", "--duration", "25", "--seed", "1", "--out", str(log), "-q"]) == 0
    assert main(["localize", str(log), "--out", str(res), "-q"]) == 0
    return log, res


def transforms(path, parent, child):
    """(stamps, poses (N, 3)) of every ``parent`` -> ``child`` on /tf of ``path``."""
    stamps, poses = [], []
    with open_bag(path) as bag:
        for _, _, msg in bag.read({"/tf"}):
            for t in msg.transforms:
                if (frame_name(t.header.frame_id), frame_name(t.child_frame_id)) == (parent,
                                                                                     child):
                    stamps.append(stamp_of(t.header))
                    tr = t.transform.translation
                    poses.append((tr.x, tr.y, yaw_of(t.transform.rotation)))
    order = np.argsort(stamps, kind="stable")
    return np.asarray(stamps, np.int64)[order], np.asarray(poses, float).reshape(-1, 3)[order]


def test_pack_tf_is_what_the_typestore_writes():
    stamps = T0 + np.array([0, 123_456_789], dtype=np.int64)
    poses = np.array([[1.0, -2.0, 0.3], [0.5, 0.25, -3.0]])
    raws = pack_tf(stamps, poses, "odom", "base_link")
    store = typestore()
    for stamp, pose, raw in zip(stamps, poses, raws, strict=True):
        msg = new(TF_MESSAGE, transforms=[transform_msg(int(stamp), "odom", "base_link", pose)])
        assert raw == bytes(store.serialize_cdr(msg, TF_MESSAGE))


def test_simulated_log_publishes_odom_to_base_link(files):
    log_path, _ = files
    log = read_log(log_path)
    stamps, poses = transforms(log_path, "odom", "base_link")
    assert np.array_equal(stamps, log.odom.stamps_ns)
    np.testing.assert_allclose(poses, log.odom.poses, atol=1e-9)


def test_map_odom_base_link_equals_the_estimate(files):
    """map -> odom (results) ⊕ odom -> base_link (the log's /tf, copied into the results,
    interpolated as a TF buffer does) = /estimate within 1 cm and 0.2°."""
    _, res = files
    run = read_results(res)
    est = run.estimates
    t_mo, map_odom = transforms(res, "map", "odom")
    assert np.array_equal(t_mo, est.stamps_ns)
    t_ob, odom_base = transforms(res, "odom", "base_link")
    assert len(t_ob) > len(est)
    at, _, _ = interpolate_track(t_ob, odom_base, est.stamps_ns)
    chained = compose(map_odom, at)
    assert np.max(np.hypot(*(chained[:, :2] - est.poses[:, :2]).T)) < 0.01
    assert np.degrees(np.max(np.abs(wrap_angle(chained[:, 2] - est.poses[:, 2])))) < 0.2


def test_results_carry_map_markers_and_the_inputs(files, tmp_path, capsys):
    log_path, res = files
    with open_bag(log_path) as log, open_bag(res) as out:
        for topic in ("/scan", "/sonar", "/odom", "/tf_static"):
            assert out.counts[topic] == log.counts[topic], topic
        assert out.counts["/tf"] == log.counts["/tf"] + out.counts["/estimate"]
        assert out.counts["/map"] == out.counts["/map/segments"] == 1
        assert out.counts["/localization/markers"] == out.counts["/estimate"]
        grid = next(m for _, _, m in out.read({"/map"}))
        cells = np.asarray(grid.data).reshape(grid.info.height, grid.info.width)
        assert set(np.unique(cells)) == {0, 100} and grid.info.resolution == pytest.approx(0.05)
        seg = next(m for _, _, m in out.read({"/map/segments"}))
        assert {m.ns for m in seg.markers} >= {"map/wall"}
    lean = tmp_path / "lean.mcap"
    assert main(["localize", str(log_path), "--out", str(lean), "--no-inputs", "-q"]) == 0
    with open_bag(lean) as bag:
        assert not {"/scan", "/sonar", "/odom", "/tf_static"} & set(bag.topics)
        # the odometry still comes along on /tf, so the tree map -> odom -> base_link holds
        assert bag.counts["/tf"] == bag.counts["/estimate"] + len(read_log(log_path).odom)


def test_an_input_map_to_odom_is_left_out(tmp_path):
    """A bag recorded with AMCL running has map -> odom on /tf: results keep only ours."""
    from fuzzyseg_cli.io.results import _input_stream

    bag = tmp_path / "amcl.mcap"
    zero = np.zeros(3)

    def fill(out: McapOut) -> None:
        for k in range(3):
            stamp = T0 + k * 100_000_000
            tfs = [transform_msg(stamp, "odom", "base_link", np.array([k, 0.0, 0.0]))]
            if k != 1:
                tfs.append(transform_msg(stamp, "/map", "odom", zero))
            out.add("/tf", TF_MESSAGE, new(TF_MESSAGE, transforms=tfs), stamp)
        out.add("/tf", TF_MESSAGE, new(TF_MESSAGE, transforms=[
            transform_msg(T0 + 5, "map", "odom", zero)]), T0 + 5)

    write_mcap(bag, fill, {}, {}, T0)
    copied = list(_input_stream(bag, {"/tf": "/tf"}))
    assert len(copied) == 3  # the message with only map -> odom is dropped
    store = typestore()
    for _, topic, typename, _, raw in copied:
        msg = store.deserialize_cdr(raw, typename)
        assert topic == "/tf"
        assert [frame_name(t.child_frame_id) for t in msg.transforms] == ["base_link"]


def test_imported_and_written_logs_get_tf(tmp_path):
    from fuzzyseg_cli.records import Log, PoseTrack

    odom = PoseTrack(T0 + np.arange(4, dtype=np.int64) * 10**8, np.zeros((4, 3)), "odom",
                     "base_link")
    write_log(tmp_path / "l.mcap", Log(odom=odom))
    stamps, _ = transforms(tmp_path / "l.mcap", "odom", "base_link")
    assert np.array_equal(stamps, odom.stamps_ns)


@pytest.mark.skipif(DOCTOR is None, reason="pymcap-cli not installed")
def test_files_pass_mcap_doctor(files):
    for path in files:
        proc = subprocess.run([DOCTOR, "doctor", "--format", "jsonl", str(path)],
                              capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        summary = [json.loads(x) for x in proc.stdout.splitlines() if '"summary"' in x][0]
        assert (summary["errors"], summary["warnings"]) == (0, 0), proc.stdout


@pytest.fixture(scope="module")
def foxglove(tmp_path_factory):
    """Foxglove's decoders (a copy of ../shared/tools/foxglove-decode), installed offline, or
    from the registry when the npm cache is empty."""
    node, npm = shutil.which("node"), shutil.which("npm")
    if not (node and npm and (FOXGLOVE / "decode.js").is_file()):
        pytest.skip("node, npm or ../shared/tools/foxglove-decode not available")
    d = tmp_path_factory.mktemp("fg") / "decode"
    shutil.copytree(FOXGLOVE, d, ignore=shutil.ignore_patterns("node_modules"))
    proc = subprocess.run([npm, "ci", "--silent", "--offline"], cwd=d, capture_output=True,
                          text=True, timeout=300)
    if proc.returncode != 0:  # an empty npm cache (a fresh machine): fetch the locked versions
        proc = subprocess.run([npm, "ci", "--silent"], cwd=d, capture_output=True, text=True,
                              timeout=300)
    if proc.returncode != 0:
        pytest.skip(f"npm ci failed (offline, then from the registry): {proc.stderr[-200:]}")
    return [node, str(d / "decode.js")]


def test_foxglove_decodes_every_message(files, foxglove):
    log_path, res = files
    proc = subprocess.run([*foxglove, str(log_path), str(res)], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "ERR" not in proc.stdout, proc.stdout
    decoded = {}
    for line in proc.stdout.splitlines():
        if line.startswith("  "):
            parts = line.split()
            decoded.setdefault(parts[0], []).append(int(parts[-1]))
    with open_bag(res) as bag:
        for topic, count in bag.counts.items():
            assert count in decoded[topic], (topic, count, decoded[topic])


# ---------------------------------------------------------------- fuzzyseg export


EVO_APE = shutil.which("evo_ape", path=str(Path(sys.executable).parent))


def test_export_tum_round_trips(files, tmp_path):
    from fuzzyseg_cli.report.metrics import read_tum

    _, res = files
    out = tmp_path / "est.tum"
    assert main(["export", "tum", str(res), "--out", str(out), "-q"]) == 0
    track, est = read_tum(out), read_results(res).estimates
    assert np.array_equal(track.stamps_ns, est.stamps_ns)
    np.testing.assert_allclose(track.poses[:, :2], est.poses[:, :2], atol=1e-6)
    assert main(["export", "tum", str(res), "--topic", "/nope", "--out", str(out), "-q"]) == 1


@pytest.mark.skipif(EVO_APE is None, reason="evo not installed")
def test_evo_ape_on_the_exports_equals_our_error(files, tmp_path):
    from fuzzyseg_cli.report.metrics import interpolate_poses

    log_path, res = files
    est_tum, gt_tum = tmp_path / "est.tum", tmp_path / "gt.tum"
    assert main(["export", "tum", str(res), "--out", str(est_tum), "-q"]) == 0
    assert main(["export", "tum", str(log_path), "--topic", "/ground_truth", "--out",
                 str(gt_tum), "-q"]) == 0
    zips = tmp_path / "ape.zip"
    proc = subprocess.run([EVO_APE, "tum", str(gt_tum), str(est_tum), "--save_results",
                           str(zips), "--no_warnings"], capture_output=True, text=True,
                          timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    import zipfile
    with zipfile.ZipFile(zips) as z:
        stats = json.loads(z.read("stats.json"))
    run = read_results(res)
    truth = interpolate_poses(read_log(log_path).ground_truth, run.estimates.stamps_ns)
    errors = np.hypot(*(run.estimates.poses[:, :2] - truth[:, :2]).T)
    assert stats["rmse"] == pytest.approx(float(np.sqrt(np.mean(errors ** 2))), abs=1e-5)
    assert stats["max"] == pytest.approx(float(errors.max()), abs=1e-5)


def test_exported_map_is_read_back_and_localizes_the_log(files, tmp_path):
    from fuzzyseg_cli.io.rosmap import read_ros_map
    from fuzzyseg_cli.report.metrics import run_metrics

    log_path, res = files
    floor = tmp_path / "floor.yaml"
    world = Path(__file__).resolve().parents[1] / "fuzzyseg_cli" / "worlds" / "office.json"
    assert main(["export", "map", str(world), "--out", str(floor), "-q"]) == 0
    grid = read_ros_map(floor)  # what map_server reads: YAML + PGM, trinary
    assert grid.resolution == pytest.approx(0.05) and grid.occupied.sum() > 1000
    assert grid.free.sum() > 10 * grid.occupied.sum()
    out = tmp_path / "floor.localized.mcap"
    assert main(["localize", str(log_path), "--map", str(floor), "--out", str(out), "-q"]) == 0
    ours, theirs = run_metrics(read_results(res)), run_metrics(read_results(out))
    assert theirs["converged"]
    assert theirs["position_error_m"]["mean"] < 0.1
    assert theirs["position_error_m"]["max"] < 0.5
    assert theirs["heading_error_deg"]["mean"] < 2.0
    assert abs(theirs["convergence_time_s"] - ours["convergence_time_s"]) < 5.0


# ---------------------------------------------------------------- reports without ground truth


def test_scan_fit_and_a_report_without_ground_truth(files, tmp_path):
    import dataclasses

    from fuzzyseg_cli.report.metrics import run_metrics
    from fuzzyseg_cli.report.report import make_report

    log_path, res = files
    run = read_results(res)
    assert run.scans is not None and len(run.scans) == len(read_log(log_path).scans)
    rec = run_metrics(run)
    fit = rec["scan_fit"]
    first = int(np.argmax(run.estimates.converged))
    assert fit["scans"] == int(np.sum(run.scans.stamps_ns >= run.estimates.stamps_ns[first]))
    assert fit["within_10cm"] > 0.8 and fit["median_m"] < 0.05 and fit["p90_m"] > 0
    assert rec["rpe_pairs"] > 0
    blind = dataclasses.replace(run, ground_truth=None)
    metrics = make_report([blind], tmp_path / "r")
    text = (tmp_path / "r" / "report.md").read_text()
    assert "No run has ground truth" in text and "scan fit" in text
    assert "Errors are against" not in text and "ground truth (green)" not in text
    assert "position error" not in text
    assert metrics["runs"][0]["scan_fit"] == fit and metrics["runs"][0]["rpe_pairs"] == 0
    for name in ("trajectory.png", "errors.png", "scan_fit.png"):
        assert (tmp_path / "r" / name).stat().st_size > 10_000
    lean = tmp_path / "lean.localized.mcap"
    assert main(["localize", str(log_path), "--out", str(lean), "--no-inputs", "-q"]) == 0
    assert run_metrics(read_results(lean))["scan_fit"] is None


def test_compared_trajectories_are_scored_over_the_same_window(files, tmp_path):
    from fuzzyseg_cli.report.metrics import write_tum
    from fuzzyseg_cli.report.report import make_report

    _, res = files
    run = read_results(res)
    est = run.estimates
    tum = tmp_path / "same.tum"
    write_tum(tum, est.stamps_ns, est.poses)  # our own estimates, every cycle
    from fuzzyseg_cli.report.metrics import read_tum
    metrics = make_report([run], tmp_path / "r", compare={"same": read_tum(tum)})
    ours, theirs = metrics["runs"][0], metrics["compare"][0]
    assert theirs["cycles"] == len(est) - int(np.argmax(est.converged))
    assert theirs["position_error_m"]["mean"] == pytest.approx(
        ours["position_error_m"]["mean"], abs=1e-5)
    assert theirs["rpe_pairs"] == ours["rpe_pairs"]


# ---------------------------------------------------------------- defaults and messages


def test_defaults_fit_the_log(files, tmp_path, capsys):
    """A laser-only log needs no --sensors; a known start is reported; sim settings stay
    out of a real log's run metadata; unknown parameters get a suggestion."""
    from fuzzyseg_cli.grid.belief import PossibilityGrid
    from fuzzyseg_cli.io.results import RUN_METADATA

    log_path, _ = files
    log = read_log(log_path)
    log.sonar = None
    log.metadata = {}  # as a real robot's log: no fuzzyseg.sim
    laser_only = tmp_path / "laser.mcap"
    write_log(laser_only, log)
    assert main(["map", str(laser_only), "--out", str(tmp_path / "m.json"), "-q"]) == 0
    res = tmp_path / "laser.localized.mcap"
    gt = log.ground_truth.poses[0]
    assert main(["localize", str(laser_only), "--out", str(res), "-q", "--initial-pose",
                 f"{gt[0]},{gt[1]},{gt[2]}"]) == 0
    run = read_results(res)
    assert run.run_info.sensors == ("laser",)
    assert run.run_info.extra["start"].startswith("initial pose")
    assert not any(k.startswith("sim.") for k in run.run_info.config)
    with open_bag(res) as bag:
        assert "config.grid.cell_size" in bag.metadata()[RUN_METADATA]
    from fuzzyseg_cli.report.report import make_report
    make_report([run], tmp_path / "r")
    assert "initial pose (" in (tmp_path / "r" / "report.md").read_text()
    capsys.readouterr()
    assert main(["localize", str(laser_only), "--initial-pose", "1,2"]) == 1
    assert main(["params", "--set", "grid.cell_sise=0.1"]) == 1
    assert "did you mean grid.cell_size?" in capsys.readouterr().err
    from fuzzyseg_cli.config import Config
    g = PossibilityGrid.around(run.line_map, Config().grid, (3.0, 4.0, 0.5), 0.5, 0.2)
    x0, y0 = g.origin
    col, row = int((3.0 - x0) / g.cell_size), int((4.0 - y0) / g.cell_size)
    assert g.height[row, col] == 1.0 and g.height.min() == 0.0
    assert float(g.heading[row, col]) == pytest.approx(0.5)
    assert float(g.support[0, 0]) == pytest.approx(0.6)


def test_progress_prints_lines_when_stderr_is_not_a_terminal(files, tmp_path):
    log_path, _ = files
    proc = subprocess.run([sys.executable, "-m", "fuzzyseg_cli.cli", "localize", str(log_path),
                           "--out", str(tmp_path / "p.mcap"), "--no-inputs"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    lines = [x for x in proc.stderr.splitlines() if x.startswith("localize: ")]
    assert lines and lines[-1].startswith("localize: ") and "(100 %)" in lines[-1]
    assert "s CPU" in proc.stdout and "s wall" in proc.stdout


def test_belief_is_one_2d_grid_per_file(files):
    """/belief: OccupancyGrids of one origin, resolution and size in a file, frame map."""
    _, res = files
    with open_bag(res) as bag:
        shapes = {(m.header.frame_id, m.info.resolution, m.info.width, m.info.height,
                   m.info.origin.position.x, m.info.origin.position.y, len(m.data))
                  for _, _, m in bag.read({"/belief"})}
    assert len(shapes) == 1
    frame, _, w, h, _, _, n = shapes.pop()
    assert frame == "map" and n == w * h


def test_runs_in_different_worlds_get_one_figure_each(files, tmp_path):
    import dataclasses

    from fuzzyseg_cli.report.report import make_report

    _, res = files
    run = read_results(res)
    other = dataclasses.replace(run, name="moved", line_map=run.line_map.select(
        np.arange(len(run.line_map)) % 2 == 0))
    make_report([run, other], tmp_path / "r")
    text = (tmp_path / "r" / "report.md").read_text()
    for name in (f"trajectory-{run.name}.png", "trajectory-moved.png"):
        assert (tmp_path / "r" / name).stat().st_size > 10_000 and f"({name})" in text
    make_report([run, run], tmp_path / "same")
    assert not list((tmp_path / "same").glob("trajectory-*.png"))

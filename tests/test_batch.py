"""Many logs in one command (fuzzyseg_cli/batch.py through the CLI): serial, --jobs 2 and a
Dask cluster give the same results; failures stay with their log; reruns skip; sweeps."""

from __future__ import annotations

import csv
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader

from fuzzyseg_cli.batch import TIMING_KEYS, split_values, sweep_settings
from fuzzyseg_cli.cli import main
from fuzzyseg_cli.errors import FuzzysegError

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    """Three 8 s simulated logs (seeds 1-3) and a corrupt one."""
    d = tmp_path_factory.mktemp("fleet")
    paths = [d / f"office-{s}.mcap" for s in (1, 2, 3)]
    for s, p in zip((1, 2, 3), paths, strict=True):
        assert main(["simulate", "--duration", "8", "--seed", str(s), "--out", str(p), "-q"]) == 0
    bad = d / "broken.mcap"
    bad.write_bytes(paths[0].read_bytes()[:5000])  # a log cut short
    return paths, bad


@pytest.fixture(scope="module")
def serial(logs, tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    assert main(["localize", *map(str, logs[0]), "--out-dir", str(out), "-q"]) == 0
    return out


def content(path: Path) -> tuple:
    """Every message (topic, times, bytes), the attachments and the non-timing metadata."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        msgs = [(c.topic, m.log_time, m.publish_time, m.data)
                for _, c, m in reader.iter_messages(log_time_order=True)]
    with open(path, "rb") as f:
        meta = {m.name: {k: v for k, v in m.metadata.items() if k not in TIMING_KEYS}
                for m in make_reader(f).iter_metadata()}
    with open(path, "rb") as f:
        att = {a.name: a.data for a in make_reader(f).iter_attachments()}
    return msgs, att, meta


def assert_same_results(a: Path, b: Path, stems) -> None:
    for stem in stems:
        ca, cb = content(a / f"{stem}.localized.mcap"), content(b / f"{stem}.localized.mcap")
        assert len(ca[0]) > 200
        assert ca[0] == cb[0], f"{stem}: messages differ"
        assert ca[1] == cb[1], f"{stem}: attachments differ"
        assert ca[2] == cb[2], f"{stem}: metadata differ"


def test_serial_batch_records_provenance(logs, serial):
    meta = content(serial / "office-1.localized.mcap")[2]["fuzzyseg.run"]
    assert len(meta["input_sha256"]) == 64 and len(meta["params_sha256"]) == 64
    assert meta["fuzzyseg_version"] and meta["source"] == str(logs[0][0].absolute())


def test_batch_takes_an_initial_pose_as_a_single_run_does(logs, serial, tmp_path, run):
    pose = ["--initial-pose", "7.5,6.9,-1.15", "--no-inputs"]
    rc, _, err = run(["localize", *logs[0][:2], "--out-dir", tmp_path / "b", "-q", *pose])
    assert rc == 0, err
    single = tmp_path / "single.mcap"
    rc, _, err = run(["localize", logs[0][0], "--out", single, "-q", *pose])
    assert rc == 0, err
    batch_run, single_run = content(tmp_path / "b" / "office-1.localized.mcap"), content(single)
    assert batch_run[0] == single_run[0]  # the same estimates, cycle by cycle
    bm, sm = batch_run[2]["fuzzyseg.run"], single_run[2]["fuzzyseg.run"]
    assert bm["start"] == sm["start"] and bm["start"].startswith("initial pose (7.5 m")
    # the single run records its input's content like the batch does
    assert sm["input_sha256"] == bm["input_sha256"]
    # a start changes the result: not taken for the results made from ignorance
    old = content(serial / "office-1.localized.mcap")[2]["fuzzyseg.run"]
    assert bm["params_sha256"] != old["params_sha256"] and "start" not in old


def test_two_jobs_give_the_serial_results(logs, serial, tmp_path, run):
    rc, out, _ = run(["localize", *logs[0], "--out-dir", tmp_path, "--jobs", "2"])
    assert rc == 0
    assert "3 logs: 3 done, 0 up to date, 0 failed, 0 interrupted" in out
    assert_same_results(serial, tmp_path, ["office-1", "office-2", "office-3"])


def test_dask_cluster_gives_the_serial_results(logs, serial, tmp_path, run):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None,
                                  scheduler_kwargs={"dashboard": False}) as cluster:
        rc, out, _ = run(["localize", *logs[0], "--out-dir", tmp_path, "--scheduler",
                          cluster.scheduler_address])
    assert rc == 0, out
    assert "3 logs: 3 done" in out and "on 2 workers" in out
    assert_same_results(serial, tmp_path, ["office-1", "office-2", "office-3"])


def test_one_corrupt_log_fails_alone(logs, tmp_path, run):
    good, bad = logs
    rc, out, err = run(["localize", good[0], bad, good[1], "--out-dir", tmp_path, "-j", "2"])
    assert rc == 1
    lines = [x for x in err.strip().splitlines() if not x.startswith("localize: ")]  # progress
    assert len(lines) == 2 and str(bad) in lines[0]
    assert lines[1] == "fuzzyseg: error: 1 of 3 logs failed"
    assert "3 logs: 2 done, 0 up to date, 1 failed" in out
    assert (tmp_path / "office-1.localized.mcap").exists()
    assert (tmp_path / "office-2.localized.mcap").exists()
    assert not (tmp_path / "broken.localized.mcap").exists()
    assert not list(tmp_path.glob(".*.part"))


def test_rerun_skips_up_to_date_results_and_force_redoes(logs, tmp_path, run):
    args = ["localize", logs[0][0], logs[0][1], "--out-dir", tmp_path]
    assert run(args)[0] == 0
    first = (tmp_path / "office-1.localized.mcap").stat().st_mtime_ns
    rc, out, _ = run(args)
    assert rc == 0 and "0 done, 2 up to date" in out
    assert (tmp_path / "office-1.localized.mcap").stat().st_mtime_ns == first
    rc, out, _ = run([*args, "--set", "grid.update_min_d=0.2"])  # other parameters
    assert rc == 0 and "2 done, 0 up to date" in out
    rc, out, _ = run([*args, "--set", "grid.update_min_d=0.2", "--force"])
    assert rc == 0 and "2 done, 0 up to date" in out


def test_same_stem_twice_is_refused_before_any_work(logs, tmp_path, run):
    other = tmp_path / "elsewhere" / "office-1.mcap"
    other.parent.mkdir()
    other.write_bytes(logs[0][0].read_bytes())
    out = tmp_path / "out"
    rc, _, err = run(["localize", logs[0][0], other, "--out-dir", out])
    assert rc == 1 and "same name 'office-1'" in err and err.count("\n") == 1
    assert not out.exists()


def test_out_with_several_logs_is_refused(logs, run):
    rc, _, err = run(["localize", *logs[0][:2], "--out", "x.mcap"])
    assert rc == 1 and "--out-dir" in err


def test_sweep_of_two_logs_and_two_settings_writes_four_rows(logs, tmp_path, run):
    out = tmp_path / "sweep"
    rc, text, _ = run(["sweep", *logs[0][:2], "--set", "grid.cell_size=0.1,0.15",
                       "--set", "grid.outlier_gate=0.5", "--out", out, "--jobs", "2"])
    assert rc == 0, text
    with open(out / "sweep.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 4
    assert {(r["log"], r["grid.cell_size"]) for r in rows} == {
        (s, v) for s in ("office-1", "office-2") for v in ("0.1", "0.15")}
    for key in ("converged", "converged_at_s", "position_mean_m", "position_max_m",
                "position_p95_m", "heading_mean_deg", "heading_max_deg", "box_containment",
                "cpu_s", "scan_fit.within_10cm", "scan_fit.median_m"):
        assert key in rows[0]
    assert all(r["status"] == "done" and r["converged"] == "true" for r in rows)
    assert all(float(r["scan_fit.within_10cm"]) > 0.8 for r in rows)
    assert (out / "sweep-grid.cell_size.png").stat().st_size > 10_000
    assert "| 0.15 | 2/2 |" in (out / "sweep.md").read_text()


def test_sweep_values_and_tuples():
    assert split_values("0.1,0.2") == ["0.1", "0.2"]
    assert split_values("[0.2,0,0],[0.1,0,0]") == ["[0.2,0,0]", "[0.1,0,0]"]
    fixed, settings = sweep_settings(None, ["sim.laser_mount=[0.2,0,0],[0.1,0,0]",
                                            "grid.cell_size=0.1,0.2", "grid.margin=0.4"])
    assert fixed == ["grid.margin=0.4"]
    assert len(settings) == 4
    assert settings[0] == (("sim.laser_mount", "[0.2,0,0]"), ("grid.cell_size", "0.1"))
    # a tuple without brackets is one value, as with --set
    assert sweep_settings(None, ["sim.laser_mount=0.2,0,0", "grid.cell_size=0.1,0.2"])[0] == \
        ["sim.laser_mount=0.2,0,0"]
    with pytest.raises(FuzzysegError, match="grid.cell_size"):
        sweep_settings(None, ["grid.cell_size=0.1,abc"])
    with pytest.raises(FuzzysegError, match="no --set with several values"):
        sweep_settings(None, ["grid.cell_size=0.1"])


@pytest.fixture(scope="module")
def long_logs(tmp_path_factory):
    """Three 40 s logs: long enough to signal a batch while it runs."""
    d = tmp_path_factory.mktemp("long")
    paths = [d / f"long-{s}.mcap" for s in (4, 5, 6)]
    for s, p in zip((4, 5, 6), paths, strict=True):
        assert main(["simulate", "--duration", "40", "--seed", str(s), "--out", str(p), "-q"]) == 0
    return paths


def start_batch(logs, out):
    """``fuzzyseg localize LOGS --jobs 2`` in a subprocess, after its first result."""
    exe = Path(sys.executable).with_name("fuzzyseg")
    proc = subprocess.Popen([str(exe), "localize", *map(str, logs), "--out-dir", str(out),
                             "--jobs", "2"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env={**os.environ})
    # the third log starts only once one of the first two is written: act then
    first = proc.stdout.readline()
    assert first.startswith("wrote "), first
    return proc, first


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
def test_sigterm_stops_the_workers_and_prints_the_summary(long_logs, tmp_path):
    out = tmp_path / "out"
    proc, _ = start_batch(long_logs, out)
    proc.send_signal(signal.SIGTERM)
    rest, err = proc.communicate(timeout=300)  # it stops; generous for a loaded machine
    assert proc.returncode == 143  # 128 + SIGTERM, as docs/formats.md says
    assert re.search(r"[12] interrupted in", rest.splitlines()[-1]), rest
    lines = err.strip().splitlines()
    assert lines[-1] == "fuzzyseg: interrupted"
    assert all(x.startswith("localize: localizing logs ") for x in lines[:-1])  # progress
    assert not any("3/3" in x for x in lines)  # the interrupted logs are not counted done
    assert not list(out.glob(".*.part"))
    assert len(list(out.glob("*.localized.mcap"))) <= 2


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
def test_a_killed_worker_does_not_fail_the_other_logs(long_logs, tmp_path):
    psutil = pytest.importorskip("psutil")
    out = tmp_path / "out"
    proc, first = start_batch(long_logs, out)
    workers = [c for c in psutil.Process(proc.pid).children()
               if "spawn_main" in " ".join(c.cmdline())]
    assert len(workers) == 2
    workers[0].kill()  # as the kernel's OOM killer would
    rest, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    # a result written just before the kill may come back "up to date" on its rerun
    m = re.search(r"3 logs: (\d) done, (\d) up to date, 0 failed, 0 interrupted",
                  rest.splitlines()[-1])
    assert m and int(m[1]) + int(m[2]) == 3, first + rest
    assert len(list(out.glob("*.localized.mcap"))) == 3
    assert not list(out.glob(".*.part"))


def test_report_on_many_results_has_a_table_and_no_per_run_panels(serial, tmp_path, run):
    results = []
    for k in range(7):
        p = tmp_path / f"run-{k}.localized.mcap"
        p.write_bytes((serial / f"office-{k % 3 + 1}.localized.mcap").read_bytes())
        results.append(p)
    rc, out, _ = run(["report", *results, "--out", tmp_path / "report"])
    assert rc == 0
    assert out.splitlines()[0].endswith("metrics.json, runs.png, report.md")
    assert not (tmp_path / "report" / "trajectory.png").exists()
    md = (tmp_path / "report" / "report.md").read_text()
    assert "7 of 7 runs converged." in md and md.count("| run-") == 7

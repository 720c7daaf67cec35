"""End to end through the CLI on a short simulated log: simulate → info → segments → map →
localize → report, and the one-line errors a user meets with bad input."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from fuzzyseg_cli.cli import main

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def short_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("e2e") / "office-seed3.mcap"
    assert main(["simulate", "--duration", "40", "--seed", "3", "--out", str(path), "-q"]) == 0
    return path


def test_simulate_is_deterministic(short_log, tmp_path):
    again = tmp_path / "again.mcap"
    assert main(["simulate", "--duration", "40", "--seed", "3", "--out", str(again), "-q"]) == 0
    assert again.read_bytes() == short_log.read_bytes()


def test_info_lists_the_contract_topics(short_log, run):
    rc, out, _ = run(["info", short_log, "--json"])
    assert rc == 0
    data = json.loads(out)
    topics = {t["topic"]: t["type"] for t in data["topics"]}
    assert topics["/scan"] == "sensor_msgs/msg/LaserScan"
    assert topics["/sonar"] == "sensor_msgs/msg/Range"
    assert topics["/odom"] == topics["/ground_truth"] == "nav_msgs/msg/Odometry"
    assert topics["/tf_static"] == "tf2_msgs/msg/TFMessage"
    assert any(a["name"] == "map.json" for a in data["attachments"])
    assert data["duration_s"] == pytest.approx(40, abs=0.5)


def test_segments_command(short_log, tmp_path, run):
    out = tmp_path / "seg.mcap"
    rc, text, _ = run(["segments", short_log, "--out", out, "--json"])
    assert rc == 0 and out.exists()
    summary = json.loads(text)
    assert summary["laser"]["segments"] > 0 and summary["sonar"]["segments"] > 0
    rc, text, _ = run(["info", out, "--json"])
    topics = {t["topic"] for t in json.loads(text)["topics"]}
    assert {"/fuzzy_segments/laser", "/fuzzy_segments/sonar", "/fuzzy_segments/markers"} <= topics


def test_map_command(short_log, tmp_path, run):
    out, png = tmp_path / "m.json", tmp_path / "m.png"
    rc, _, _ = run(["map", short_log, "--out", out, "--plot", png, "-q"])
    assert rc == 0 and png.stat().st_size > 10_000
    data = json.loads(out.read_text())
    assert data["format"] == "fuzzyseg.line_map/1" and len(data["segments"]) > 5
    assert {"rho", "theta", "t_rho", "t_theta", "k"} <= set(data["segments"][0])


def test_localize_then_report(short_log, tmp_path, run):
    res = tmp_path / "office-seed3.localized.mcap"
    rc, text, _ = run(["localize", short_log, "--out", res, "--json"])
    assert rc == 0 and res.exists()
    assert json.loads(text)["cycles"] > 300
    rc, text, _ = run(["info", res, "--json"])
    topics = {t["topic"]: t["count"] for t in json.loads(text)["topics"]}
    assert topics["/estimate"] == topics["/localization"] > 300 and topics["/belief"] >= 30
    report = tmp_path / "report"
    rc, text, _ = run(["report", res, "--out", report, "--json"])
    assert rc == 0
    metrics = json.loads(text)
    assert json.loads((report / "metrics.json").read_text()) == metrics
    r = metrics["runs"][0]
    assert r["name"] == "office-seed3" and r["cycles"] > 300
    for name in ("trajectory.png", "errors.png", "report.md"):
        assert (report / name).stat().st_size > 1000


DOCTOR = shutil.which("pymcap-cli", path=str(Path(sys.executable).parent)) or shutil.which(
    "pymcap-cli")


@pytest.mark.skipif(DOCTOR is None, reason="pymcap-cli not installed")
def test_log_passes_an_independent_mcap_validator(short_log, run):
    proc = subprocess.run([DOCTOR, "doctor", str(short_log)], capture_output=True,
                          text=True, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_bad_inputs_give_one_line_errors(short_log, tmp_path, run):
    not_mcap = tmp_path / "notes.txt"
    not_mcap.write_text("hello\n")
    truncated = tmp_path / "cut.mcap"
    truncated.write_bytes(short_log.read_bytes()[: short_log.stat().st_size // 2])
    for args in (["info", tmp_path / "missing.mcap"], ["info", not_mcap], ["info", truncated],
                 ["localize", not_mcap], ["segments", tmp_path / "missing.mcap"]):
        rc, _, err = run(args)
        assert rc == 1, args
        assert err.startswith("fuzzyseg: error:") and err.count("\n") == 1, err


def test_failed_command_leaves_no_output(tmp_path, run):
    bad_map = tmp_path / "bad.json"
    bad_map.write_text('{"segments": []}')
    out = tmp_path / "never.mcap"
    rc, _, err = run(["simulate", "--world", bad_map, "--out", out])
    assert rc == 1 and "segments" in err
    assert not out.exists() and not list(tmp_path.glob(".never*"))

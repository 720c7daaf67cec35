"""Progress on stderr: nothing during the first moment (a refused input stays one line),
then the phase, counts with an ETA, and lines off a terminal; silent with --quiet."""

import io
import subprocess
import sys
import time

import pytest

from fuzzyseg_cli.cli import main
from fuzzyseg_cli.cli.progress import Progress

FUZZYSEG = [sys.executable, "-m", "fuzzyseg_cli.cli"]


@pytest.fixture(scope="module")
def log_60s(tmp_path_factory):
    path = tmp_path_factory.mktemp("progress") / "office-seed4.mcap"
    assert main(["simulate", "--duration", "60", "--seed", "4", "--out", str(path), "-q"]) == 0
    return path


def test_piped_localize_names_its_phases_and_gives_an_eta(log_60s, tmp_path):
    proc = subprocess.run([*FUZZYSEG, "localize", str(log_60s), "--out",
                           str(tmp_path / "r.mcap"), "--no-inputs"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    lines = [x for x in proc.stderr.splitlines() if x.startswith("localize: ")]
    assert any(x.startswith("localize: localizing cycle ") and ", ETA " in x for x in lines), \
        proc.stderr
    assert lines[-1] == "localize: localizing cycle 601/601 (100 %)"


def test_quiet_prints_no_progress(log_60s, tmp_path):
    proc = subprocess.run([*FUZZYSEG, "localize", str(log_60s), "--out",
                           str(tmp_path / "r.mcap"), "--no-inputs", "-q"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0 and proc.stderr == "" and proc.stdout == ""


@pytest.mark.parametrize("command", ["localize", "segments", "map"])
def test_a_bad_input_is_still_one_line(command, tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file at all\n" * 100)
    proc = subprocess.run([*FUZZYSEG, command, str(bad), "--out", str(tmp_path / "o.x")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1
    assert proc.stderr.count("\n") == 1 and proc.stderr.startswith("fuzzyseg: error: ")


def reporter(monkeypatch, **kwargs):
    err = io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    return Progress("work", False, **kwargs), err


def test_nothing_is_shown_before_the_first_delay(monkeypatch):
    progress, err = reporter(monkeypatch, first=5.0, counting="step")
    progress.phase("reading")
    progress(1, 2)
    progress(2, 2)
    progress.close()
    assert err.getvalue() == ""


def test_lines_name_the_phase_then_count_with_an_eta(monkeypatch):
    progress, err = reporter(monkeypatch, first=0.05, counting="step", phase="reading",
                             period=60.0)
    time.sleep(0.4)  # the first line: the phase
    progress(1, 10)
    progress(2, 10)
    time.sleep(0.8)  # the counted phase's own line
    for i in range(3, 11):
        progress(i, 10)
    progress.close()
    lines = err.getvalue().splitlines()
    assert lines[0].startswith("work: reading (")
    assert lines[1].startswith("work: step 2/10 (20 %), ETA ")
    assert lines[-1] == "work: step 10/10 (100 %)"
    assert len(lines) == 3  # nothing more within the period


def test_quiet_reporter_starts_no_thread(monkeypatch):
    err = io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    progress = Progress("work", True, first=0.0)
    progress(1, 2)
    time.sleep(0.2)
    progress.close()
    assert err.getvalue() == "" and progress._thread is None


def test_the_first_delay_counts_from_the_process_start_only_in_a_fresh_process():
    from fuzzyseg_cli.cli import progress

    age = progress.process_age()
    assert age is None or age > 2.0  # this test process has been running a while
    assert progress.first_delay() == progress.FIRST
    code = ("from fuzzyseg_cli.cli.progress import first_delay, FIRST_MIN, FIRST_SINCE_START;"
            "d = first_delay(); print(FIRST_MIN <= d <= FIRST_SINCE_START)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.stdout.strip() == "True", out.stderr

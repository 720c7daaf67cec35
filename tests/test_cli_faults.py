"""Hostile command lines: every failure one line, exit 1 or 2 (143 on SIGTERM), outputs safe."""

import signal
import subprocess
import sys
import time

import pytest

from fuzzyseg_cli.cli import main
from fuzzyseg_cli.config import Config
from fuzzyseg_cli.io.logs import write_log
from fuzzyseg_cli.sim.simulate import simulate
from fuzzyseg_cli.sim.worlds import load_world


@pytest.fixture(scope="module")
def log_file(tmp_path_factory):
    cfg = Config().sim
    cfg.duration = 8.0
    path = tmp_path_factory.mktemp("faults") / "log.mcap"
    write_log(path, simulate(load_world("office"), cfg, world_name="office"))
    return path


def run(args, capsys):
    rc = main(args)
    err = capsys.readouterr().err.strip()
    return rc, err


@pytest.mark.parametrize("command", ["localize", "segments", "map"])
def test_out_equal_to_the_input_is_refused(command, log_file, tmp_path, capsys):
    before = log_file.read_bytes()
    rc, err = run([command, str(log_file), "-o", str(log_file.parent / "." / log_file.name)],
                  capsys)
    assert rc == 1 and "the output is the input" in err and len(err.splitlines()) == 1
    assert log_file.read_bytes() == before


def test_out_onto_a_folder_or_device_is_refused(log_file, tmp_path, capsys):
    rc, err = run(["localize", str(log_file), "-o", str(tmp_path)], capsys)
    assert rc == 1 and "is a folder" in err
    rc, err = run(["localize", str(log_file), "-o", "/dev/null"], capsys)
    assert rc == 1 and "not a regular file" in err


def test_os_error_on_writing_names_the_path(log_file, tmp_path, capsys, monkeypatch):
    import os

    def full(*args, **kwargs):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(os, "replace", full)
    out = tmp_path / "seg.mcap"
    out.write_bytes(b"old")
    rc, err = run(["segments", str(log_file), "-o", str(out), "-q"], capsys)
    assert rc == 1 and err == f"fuzzyseg: error: {out}: cannot write (No space left on device)"
    assert out.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["seg.mcap"]


@pytest.mark.parametrize("value, words", [
    ("inf", "cannot use 'inf'"), ("\uff11\uff10", "plain digits"), ("1_0", "plain digits"),
    ("0", "out of range (must be > 0)"), ("-0.1", "out of range (must be > 0)")])
def test_bad_cell_sizes_are_refused_with_the_range(value, words, capsys):
    rc, err = run(["params", "--set", f"grid.cell_size={value}"], capsys)
    assert rc == 1 and words in err and len(err.splitlines()) == 1


@pytest.mark.parametrize("value", ["0", "-8"])
def test_zero_or_negative_bins_are_refused(value, capsys):
    rc, err = run(["params", "--set", f"grid.visibility_bins={value}"], capsys)
    assert rc == 1 and "must be >= 1" in err


def test_toml_inf_is_refused(tmp_path, capsys):
    (tmp_path / "c.toml").write_text("[grid]\ncell_size = inf\n")
    rc, err = run(["params", "--config", str(tmp_path / "c.toml")], capsys)
    assert rc == 1 and "not a finite number" in err


def test_memory_guard_refuses_a_tiny_cell_size_before_allocating(log_file, tmp_path, capsys):
    rc, err = run(["localize", str(log_file), "--set", "grid.cell_size=0.003", "-o",
                   str(tmp_path / "o.mcap")], capsys)
    assert rc == 1 and "use --set grid.cell_size=" in err and "budget" in err
    rc, err = run(["localize", str(log_file), "--max-memory", "1M", "-o",
                   str(tmp_path / "o.mcap")], capsys)
    assert rc == 1 and "raise --max-memory" in err
    assert not (tmp_path / "o.mcap").exists()


def test_default_budget_takes_the_largest_real_map():
    """The Infinite Corridor's map box (237 x 202 m) at the default cell size fits."""
    from fuzzyseg_cli.budget import check_grid
    from fuzzyseg_cli.linemap import LineMap
    box = LineMap([[0, 0], [0, 202]], [[237, 0], [237, 202]], ["wall", "wall"])
    check_grid(box, Config().grid)


@pytest.mark.slow
def test_sigterm_while_writing_leaves_no_part_file(log_file, tmp_path):
    out = tmp_path / "out" / "seg.mcap"
    out.parent.mkdir()
    out.write_bytes(b"old")
    p = subprocess.Popen([sys.executable, "-m", "fuzzyseg_cli.cli", "localize", str(log_file),
                          "-o", str(out), "-q"], stderr=subprocess.PIPE)
    deadline = time.time() + 120
    while time.time() < deadline and p.poll() is None:
        if any(x.name.endswith(".part") for x in out.parent.iterdir()):
            p.send_signal(signal.SIGTERM)
            break
        time.sleep(0.001)
    rc = p.wait()
    err = p.stderr.read().decode().strip()
    assert rc in (0, 143), err  # 0 only when the write finished before the signal landed
    assert [x.name for x in out.parent.iterdir()] == ["seg.mcap"]
    if rc == 143:
        assert err == "fuzzyseg: terminated" and out.read_bytes() == b"old"

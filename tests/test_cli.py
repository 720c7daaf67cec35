"""The command line: help with examples, one-line errors, exit codes."""

import subprocess
import sys

import pytest

COMMANDS = ["simulate", "segments", "map", "localize", "sweep", "report", "info", "import",
            "params"]


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_has_help(command, run):
    rc, out, _ = run([command, "--help"])
    assert rc == 0
    assert "Usage:" in out
    if command not in ("import", "params"):
        assert "Examples:" in out and f"fuzzyseg {command}" in out


def test_missing_argument_is_one_line_usage_error(run):
    rc, out, err = run(["localize"])
    assert rc == 2
    assert err.count("\n") == 1 and "Missing argument" in err


def test_bad_parameter_is_one_line_error(run):
    rc, _, err = run(["params", "--set", "grid.nope=3"])
    assert rc == 1
    assert err.strip() == "fuzzyseg: error: unknown parameter grid.nope"


def test_bad_sensor_list(tmp_path, run):
    rc, _, err = run(["segments", str(tmp_path / "x.mcap"), "--sensors", "radar"])
    assert rc == 1 and "--sensors" in err and err.count("\n") == 1


def test_params_prints_toml_that_loads_back(tmp_path, run):
    rc, out, _ = run(["params"])
    assert rc == 0
    path = tmp_path / "p.toml"
    path.write_text(out)
    rc, out2, _ = run(["params", "--config", str(path)])
    assert rc == 0 and out2 == out


def test_console_script_entry_point_runs(run):
    proc = subprocess.run([sys.executable, "-m", "fuzzyseg_cli.cli", "--version"],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 0 and "fuzzyseg" in proc.stdout

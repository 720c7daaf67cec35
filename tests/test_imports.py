"""Start-up: the commands that only list or print import neither numba, scipy nor rosbags."""

import json
import subprocess
import sys

import pytest

HEAVY = ("numba", "scipy", "rosbags", "matplotlib")

PROBE = """
import contextlib, io, json, sys
from fuzzyseg_cli.cli import main
with contextlib.redirect_stdout(io.StringIO()):
    rc = main(sys.argv[2:])
heavy = set(sys.argv[1].split(","))
print(json.dumps([rc, sorted({m.split('.')[0] for m in sys.modules} & heavy)]))
"""


def _loaded(args):
    out = subprocess.run([sys.executable, "-c", PROBE, ",".join(HEAVY), *args],
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def small_log(tmp_path_factory):
    import numpy as np

    from fuzzyseg_cli.io.logs import write_log
    from fuzzyseg_cli.records import Log, PoseTrack

    path = tmp_path_factory.mktemp("imports") / "tiny.mcap"
    odom = PoseTrack(np.array([1_000_000_000, 2_000_000_000]), np.zeros((2, 3)), "odom",
                     "base_link")
    write_log(path, Log(odom=odom))
    return path


@pytest.mark.parametrize("args", [["--help"], ["params"], ["info", "--help"], ["localize",
                                                                              "--help"]])
def test_help_and_params_stay_light(args):
    rc, heavy = _loaded(args)
    assert rc == 0
    assert heavy == []


def test_info_stays_light(small_log):
    rc, heavy = _loaded(["info", str(small_log)])
    assert rc == 0
    assert heavy == []

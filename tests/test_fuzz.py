"""Fuzzing the readers: mutated inputs end in FuzzysegError or a result, never anything else.

A bounded run in the suite (``FUZZ_EXAMPLES`` per reader, default 40); ``make fuzz`` runs
20 000 per reader (120 000 inputs: MCAP, CARMEN, line map, map YAML, map image, TOML).
"""

import gzip
import os
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fuzzyseg_cli.errors import FuzzysegError
from fuzzyseg_cli.io.carmen import read_carmen
from fuzzyseg_cli.io.configfile import load_config
from fuzzyseg_cli.io.linemap import line_map_from_json
from fuzzyseg_cli.io.logs import log_info, read_log, write_log
from fuzzyseg_cli.io.rosmap import read_ros_map
from fuzzyseg_cli.linemap import LineMap
from fuzzyseg_cli.mapping import load_map
from fuzzyseg_cli.records import LaserScans, Log, PoseTrack, SonarReadings

EXAMPLES = int(os.environ.get("FUZZ_EXAMPLES", "40"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, derandomize=EXAMPLES <= 100,
                suppress_health_check=list(HealthCheck))
T0 = 1_700_000_000_000_000_000


def _mcap_bytes(tmp_path_factory) -> bytes:
    rng = np.random.default_rng(0)
    n = 12
    scans = LaserScans(T0 + np.arange(n, dtype=np.int64) * 100_000_000,
                       rng.uniform(0.5, 7, (n, 19)).astype(np.float32), -1.57, 0.17, 0.05, 8.0,
                       np.array([0.2, 0.0, 0.0]))
    sonar = SonarReadings(T0 + np.arange(6, dtype=np.int64) * 50_000_000, np.arange(6) % 2,
                          rng.uniform(0.3, 4, 6), np.array([[0.2, 0, 0], [0, 0.2, 1.5]]),
                          0.4, 0.15, 5.0)
    poses = np.column_stack([np.linspace(0, 1, n), np.zeros(n), np.linspace(0, 1, n)])
    odom = PoseTrack(scans.stamps_ns.copy(), poses, "odom", "base_link")
    line_map = LineMap([[0, 0], [4, 0]], [[4, 0], [4, 3]], ["wall", "wall"])
    path = tmp_path_factory.mktemp("fuzz") / "seed.mcap"
    write_log(path, Log(odom, scans, sonar, PoseTrack(odom.stamps_ns, poses + 1, "map",
                                                      "base_link"), line_map))
    return path.read_bytes()


@pytest.fixture(scope="module")
def seeds(tmp_path_factory):
    lines = []
    for k in range(15):
        t = 100.0 + 0.1 * k
        lines.append(f"ODOM {0.01 * k:.3f} 0 0 0.1 0 0 {t:.3f} host {t:.3f}")
        ranges = " ".join(f"{1 + 0.01 * i:.2f}" for i in range(10))
        lines.append(f"FLASER 10 {ranges} {0.01 * k:.3f} 0 0 {0.01 * k:.3f} 0 0 {t:.3f} h 0")
    carmen = ("\n".join(lines) + "\n").encode()
    return {
        "mcap": _mcap_bytes(tmp_path_factory),
        "carmen": carmen,
        "carmen.gz": gzip.compress(carmen),
        "linemap": LineMap([[0, 0], [4, 0]], [[4, 0], [4, 3]], ["wall", "glass"]
                           ).to_json().encode(),
        "yaml": b"image: m.pgm\nresolution: 0.05\norigin: [-1.0, 2.0, 0.0]\nnegate: 0\n"
                b"occupied_thresh: 0.65\nfree_thresh: 0.196\nmode: trinary\n",
        # a room 12 x 10 cells: free inside, walls around, one unknown corner
        "pgm": b"P5\n# fuzz\n12 10\n255\n" + bytes(
            [0 if r in (0, 9) or c in (0, 11) else (205 if r + c < 4 else 254)
             for r in range(10) for c in range(12)]),
        "pgm2": b"P2\n4 3\n255\n0 254 254 205\n0 254 254 205\n0 0 0 0\n",
        "toml": b"[grid]\ncell_size = 0.2\nmargin = 0.5\n[laser]\nn_min = 8\n"
                b"[sim]\nlaser_mount = [0.2, 0.0, 0.0]\n",
    }


def mutations(data: bytes):
    """Byte flips, inserts, deletions and a truncation of ``data``."""
    n = len(data)
    edit = st.tuples(st.sampled_from("fid"), st.integers(0, n - 1), st.integers(0, 255))
    return st.tuples(st.lists(edit, min_size=1, max_size=6), st.none() | st.integers(0, n))


def mutate(data: bytes, spec) -> bytes:
    edits, cut = spec
    out = bytearray(data)
    for kind, pos, value in edits:
        pos = min(pos, len(out) - 1) if out else 0
        if kind == "f" and out:
            out[pos] = value
        elif kind == "i":
            out[pos:pos] = bytes([value])
        elif out:
            del out[pos:pos + 1 + value % 8]
    return bytes(out[:cut] if cut is not None else out)


COUNT = {"inputs": 0}
PROGRESS = os.environ.get("FUZZ_PROGRESS")  # a file where `make fuzz` keeps its count


def only_ours(call, *args, **kwargs):
    COUNT["inputs"] += 1
    if PROGRESS and COUNT["inputs"] % 500 == 0:
        with open(PROGRESS, "w") as f:
            f.write(f"{COUNT['inputs']} reader calls, no escape\n")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            call(*args, **kwargs)
        except FuzzysegError:
            pass


def _case(tmp_path_factory, name: str, data: bytes):
    path = tmp_path_factory.getbasetemp() / "fuzzcase" / name
    path.parent.mkdir(exist_ok=True)
    path.write_bytes(data)
    return path


@given(spec=st.data())
@FUZZ
def test_fuzz_mcap(seeds, tmp_path_factory, spec):
    data = mutate(seeds["mcap"], spec.draw(mutations(seeds["mcap"])))
    path = _case(tmp_path_factory, "log.mcap", data)
    only_ours(log_info, path, check=True)
    only_ours(read_log, path)
    only_ours(read_log, path, salvage=True)


@given(spec=st.data(), gz=st.booleans())
@FUZZ
def test_fuzz_carmen(seeds, tmp_path_factory, spec, gz):
    seed = seeds["carmen.gz" if gz else "carmen"]
    path = _case(tmp_path_factory, "log.gz" if gz else "log.txt",
                 mutate(seed, spec.draw(mutations(seed))))
    only_ours(read_carmen, path)


@given(spec=st.data())
@FUZZ
def test_fuzz_line_map(seeds, spec):
    data = mutate(seeds["linemap"], spec.draw(mutations(seeds["linemap"])))
    only_ours(line_map_from_json, data.decode("utf-8", "replace"))


@given(spec=st.data())
@FUZZ
def test_fuzz_map_yaml(seeds, tmp_path_factory, spec):
    folder = tmp_path_factory.getbasetemp() / "fuzzcase"
    folder.mkdir(exist_ok=True)
    (folder / "m.pgm").write_bytes(b"P5\n4 3\n255\n" + bytes([0, 254, 254, 205] * 3))
    data = mutate(seeds["yaml"], spec.draw(mutations(seeds["yaml"])))
    (folder / "m.yaml").write_bytes(data)
    only_ours(read_ros_map, folder / "m.yaml")


@given(spec=st.data(), text=st.booleans())
@FUZZ
def test_fuzz_map_image(seeds, tmp_path_factory, spec, text):
    """A mutated PGM image (binary P5 or text P2) behind a valid YAML: read, and traced
    into walls."""
    seed = seeds["pgm2" if text else "pgm"]
    folder = tmp_path_factory.getbasetemp() / "fuzzimage"
    folder.mkdir(exist_ok=True)
    (folder / "m.yaml").write_bytes(seeds["yaml"])
    (folder / "m.pgm").write_bytes(mutate(seed, spec.draw(mutations(seed))))
    only_ours(read_ros_map, folder / "m.yaml")
    only_ours(load_map, folder / "m.yaml")


@given(spec=st.data())
@FUZZ
def test_fuzz_toml(seeds, tmp_path_factory, spec):
    data = mutate(seeds["toml"], spec.draw(mutations(seeds["toml"])))
    only_ours(load_config, _case(tmp_path_factory, "c.toml", data))

"""Corruption is never silent: MCAP CRCs, --salvage, pipes; odd numbers in logs."""

import struct
import subprocess
import sys
import warnings

import numpy as np
import pytest
from mcap.reader import make_reader

from fuzzyseg_cli.config import Config
from fuzzyseg_cli.errors import FuzzysegError
from fuzzyseg_cli.io.logs import log_info, read_log, write_log
from fuzzyseg_cli.records import LaserScans, Log, PoseTrack
from fuzzyseg_cli.sim.simulate import simulate
from fuzzyseg_cli.sim.worlds import load_world


@pytest.fixture(scope="module")
def log_file(tmp_path_factory):
    cfg = Config().sim
    cfg.duration = 12.0
    path = tmp_path_factory.mktemp("integrity") / "log.mcap"
    write_log(path, simulate(load_world("office"), cfg, world_name="office"))
    return path


def _flip(src, dst, offset):
    data = bytearray(src.read_bytes())
    data[offset] ^= 0x5A
    dst.write_bytes(bytes(data))
    return dst


def _chunks(path):
    with open(path, "rb") as f:
        return make_reader(f).get_summary().chunk_indexes


def test_corrupted_chunk_is_refused_naming_its_time_range(log_file, tmp_path):
    ci = _chunks(log_file)[0]
    bad = _flip(log_file, tmp_path / "bad.mcap", ci.chunk_start_offset + ci.chunk_length // 2)
    with pytest.raises(FuzzysegError, match=r"chunk of messages at 0\.00-\d+\.\d\d s"):
        read_log(bad)
    log_info(bad)  # the quick look checks the summary only
    with pytest.raises(FuzzysegError, match="chunk of messages"):
        log_info(bad, check=True)


def test_salvage_skips_the_bad_chunk_and_says_so(log_file, tmp_path):
    chunks = _chunks(log_file)
    assert len(chunks) >= 2
    ci = chunks[-1]
    bad = _flip(log_file, tmp_path / "bad.mcap", ci.chunk_start_offset + ci.chunk_length // 2)
    good = read_log(log_file)
    with pytest.warns(UserWarning, match="skipped 1 damaged chunk"):
        part = read_log(bad, salvage=True)
    assert 0 < len(part.scans) < len(good.scans)


@pytest.mark.parametrize("where", ["summary", "footer"])
def test_corrupted_summary_or_footer_is_refused(log_file, tmp_path, where):
    data = log_file.read_bytes()
    foot = len(data) - 8 - 29
    start = struct.unpack("<Q", data[foot + 9:foot + 17])[0]
    bad = _flip(log_file, tmp_path / "bad.mcap", start + 40 if where == "summary" else foot + 12)
    with pytest.raises(FuzzysegError, match="summary|footer"):
        log_info(bad)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a summary record no scan can read is noted
        salvaged = read_log(bad, salvage=True)
    assert len(salvaged.scans) == len(read_log(log_file).scans)


def test_log_from_a_pipe(log_file):
    out = subprocess.run([sys.executable, "-m", "fuzzyseg_cli.cli", "info", "-", "--json"],
                         input=log_file.read_bytes(), capture_output=True)
    assert out.returncode == 0, out.stderr
    assert b'"/scan"' in out.stdout


def _edited(log_file, tmp_path, edit):
    log = read_log(log_file)
    edit(log)
    path = tmp_path / "edited.mcap"
    write_log(path, log)
    return path


def test_nan_odometry_is_dropped_and_counted(log_file, tmp_path):
    def edit(log):
        log.odom.poses[100:200] = np.nan
    path = _edited(log_file, tmp_path, edit)
    with pytest.warns(UserWarning, match="dropped 100 of"):
        back = read_log(path)
    assert np.isfinite(back.odom.poses).all()

    def everywhere(log):
        log.odom.poses[:] = np.nan
    with pytest.raises(FuzzysegError, match="none of its"):
        read_log(_edited(log_file, tmp_path, everywhere))


def test_unusable_laser_geometry_and_no_beams(log_file, tmp_path):
    def zero_increment(log):
        log.scans.angle_increment = 0.0
    with pytest.raises(FuzzysegError, match="angles are unusable"):
        read_log(_edited(log_file, tmp_path, zero_increment))

    def no_beams(log):
        log.scans.ranges = log.scans.ranges[:, :0]
    with pytest.raises(FuzzysegError, match="no beams"):
        read_log(_edited(log_file, tmp_path, no_beams))


def test_a_log_of_one_scan_and_one_pose_reads(log_file, tmp_path):
    log = read_log(log_file)
    s, o = log.scans, log.odom
    one = Log(PoseTrack(o.stamps_ns[:1], o.poses[:1], "odom", "base_link"),
              LaserScans(s.stamps_ns[:1], s.ranges[:1], s.angle_min, s.angle_increment,
                         s.range_min, s.range_max, s.mount, s.frame_id),
              line_map=log.line_map)
    write_log(tmp_path / "one.mcap", one)
    back = read_log(tmp_path / "one.mcap")
    assert len(back.scans) == 1 and back.scans.ranges.flags.writeable


@pytest.mark.parametrize("mode, negate", [("trinary", False), ("trinary", True),
                                          ("scale", False), ("raw", False)])
def test_8bit_maps_classify_like_the_float_path(mode, negate):
    from fuzzyseg_cli.io.rosmap import occupancy_from_image
    values = np.arange(256, dtype=np.uint8).reshape(16, 16)
    alpha = np.ones((16, 16))
    alpha[0, :4] = 0.5
    a = occupancy_from_image(values, mode=mode, negate=negate, alpha=alpha)
    b = occupancy_from_image(values.astype(float), mode=mode, negate=negate, alpha=alpha)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])


def test_a_damaged_message_definition_is_one_error(log_file, tmp_path):
    """Found by `make fuzz`: a byte of the Transform definition changed ('rotation')."""
    data = log_file.read_bytes()
    i = data.index(b"Quaternion rotation")
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(data[:i + 11] + b"X" + data[i + 12:])
    with pytest.raises(FuzzysegError):
        read_log(bad, salvage=True)


def test_localize_salvage_copies_the_intact_inputs(log_file, tmp_path):
    """--salvage holds for the whole command: the copy of the log's inputs into the results
    skips the damaged chunk too, instead of failing on it after the run."""
    from fuzzyseg_cli.io.container import open_bag

    ci = _chunks(log_file)[-1]
    bad = _flip(log_file, tmp_path / "bad.mcap", ci.chunk_start_offset + ci.chunk_length // 2)
    out = tmp_path / "bad.localized.mcap"
    proc = subprocess.run([sys.executable, "-m", "fuzzyseg_cli.cli", "localize", str(bad),
                           "--salvage", "--out", str(out), "--quiet"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "skipped 1 damaged chunk" in proc.stderr and "error" not in proc.stderr
    with open_bag(out) as res:
        assert 0 < res.counts["/scan"] < len(read_log(log_file).scans)

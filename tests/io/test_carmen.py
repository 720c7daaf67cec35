"""CARMEN logs: synthetic plain and corrected logs, and the Intel Research Lab log."""

from __future__ import annotations

import gzip
import math
import os
from pathlib import Path

import numpy as np
import pytest

from fuzzyseg_cli.errors import FuzzysegError
from fuzzyseg_cli.geometry import compose, relative
from fuzzyseg_cli.io.carmen import read_carmen


def _datasets() -> Path:
    env = os.environ.get("FUZZYSEG_DATASETS")
    return Path(env) if env else Path(__file__).resolve().parents[2] / ".." / "shared" / "datasets"


INTEL = _datasets() / "carmen" / "intel-corrected.log.gz"


def _fmt(v) -> str:
    return " ".join(f"{x:.6f}" for x in v)


def _flaser(ranges, laser, odom, t: float, kind: str = "FLASER") -> str:
    return f"{kind} {len(ranges)} {_fmt(ranges)} {_fmt(laser)} {_fmt(odom)} {t:.6f} host {t:.6f}"


def _odom(pose, t: float) -> str:
    return f"ODOM {_fmt(pose)} 0.3 0.1 0 {t:.6f} host {t:.6f}"


def test_plain_log_reads_odometry_scans_and_no_return(tmp_path):
    ranges = [1.0] * 179 + [81.83]
    lines = ["# a comment", "PARAM robot_frontlaser_offset 0.0 nohost 0",
             _odom((0, 0, 0), 1.0), _odom((0.1, 0, 0.01), 1.1),
             _flaser(ranges, compose(np.array([0.1, 0, 0.02]), np.array([0.2, 0, 0])),
                     (0.1, 0, 0.02), 1.15),
             _odom((0.2, 0, 0.02), 1.2), "NEFF 12", "SOMETHING else entirely"]
    path = tmp_path / "plain.log"
    path.write_text("\n".join(lines) + "\n")
    log = read_carmen(path)
    assert log.ground_truth is None
    assert log.metadata["fuzzyseg.import"]["corrected"] == "false"
    assert log.odom.stamps_ns.tolist() == [1_000_000_000, 1_100_000_000, 1_150_000_000,
                                           1_200_000_000]
    assert log.odom.poses[3] == pytest.approx([0.2, 0, 0.02])
    s = log.scans
    assert s.ranges.shape == (1, 180) and s.angle_min == pytest.approx(-math.pi / 2)
    assert s.angle_increment == pytest.approx(math.radians(1.0))
    assert np.isnan(s.ranges[0, -1]) and s.ranges[0, 0] == pytest.approx(1.0)
    assert s.mount == pytest.approx([0.2, 0.0, 0.0], abs=1e-6)  # laser pose seen from robot


def test_corrected_log_recovers_raw_odometry(tmp_path):
    """Three scans; the raw odometry's increments differ from the reference's."""
    ref = np.array([[1.0, 2.0, 0.3], [1.8, 2.4, 0.5], [2.5, 3.0, 1.2]])
    raw_inc = np.array([[0.85, 0.05, 0.25], [0.95, -0.02, 0.6]])  # what the wheels said
    t = [10.0, 11.0, 12.0]
    lines = [_odom((0, 0, 0), 9.5), _odom((0.9, 2.0, 0.3), t[0]),
             _flaser([2.0] * 180, ref[0], ref[0], t[0])]
    for k in range(2):
        pred = compose(ref[k], raw_inc[k])
        half = compose(ref[k], raw_inc[k] / 2)
        lines += [_odom(ref[k], 0.0), "NEFF 10", _odom(half, t[k] + 0.5),
                  _odom(pred + 5.0, t[k + 1] + 0.2),  # logged late, out of order
                  _odom(pred, t[k + 1]), _flaser([2.0] * 180, ref[k + 1], ref[k + 1], t[k + 1])]
    path = tmp_path / "c.gfs.log"
    path.write_text("\n".join(lines) + "\n")
    log = read_carmen(path)
    assert log.metadata["fuzzyseg.import"]["corrected"] == "true"
    assert log.ground_truth.frame_id == "map" and log.odom.frame_id == "odom"
    assert np.allclose(log.ground_truth.poses, ref, atol=1e-6)
    assert len(log.odom) == 3 and log.odom.stamps_ns.tolist() == log.scans.stamps_ns.tolist()
    assert np.allclose(log.odom.poses[0], 0.0)
    got = relative(log.odom.poses[:-1], log.odom.poses[1:])
    assert np.allclose(got, raw_inc, atol=1e-5)


def test_scans_keep_file_order_when_the_clock_steps_back(tmp_path):
    """A scan stamped behind the one before it (the host clock stepped back) stays in its
    place in the file, 1 µs after that one; it is not resorted before it."""
    stamps = [1.0 + k for k in range(30)]
    stamps[2] = 1.5  # one scan of 30 stamped behind the one before it
    lines = [_flaser([float(k + 1)] * 180, (k, 0, 0), (k, 0, 0), t)
             for k, t in enumerate(stamps)]
    path = tmp_path / "back.log"
    path.write_text("\n".join(lines) + "\n")
    log = read_carmen(path)
    assert log.scans.stamps_ns[:4].tolist() == [1_000_000_000, 2_000_000_000, 2_000_001_000,
                                                4_000_000_000]
    assert log.scans.ranges[:4, 0].tolist() == [1.0, 2.0, 3.0, 4.0]
    assert log.odom.poses[:4, 0].tolist() == [0.0, 1.0, 2.0, 3.0]
    meta = log.metadata["fuzzyseg.import"]
    assert meta["clock_repairs"] == "FLASER 1"
    assert meta["time_base"] == "logged stamps"  # one step back does not spoil the stamps


def _corrected_lines(stamps: list[str], predictions: bool = True) -> list[str]:
    """A corrected log of len(stamps) scans 1 m apart along x, stamps as printed; the raw
    odometry says 0.9 m per step. ``predictions=False``: only the re-anchoring ODOM lines."""
    lines = []
    for k, t in enumerate(stamps):
        if k and predictions:
            lines.append(f"ODOM {_fmt((k - 1 + 0.9, 0, 0))} 0.3 0 0 {t} host {t}")
        pose = _fmt((float(k), 0.0, 0.0))
        lines.append(f"FLASER 180 {_fmt([2.0] * 180)} {pose} {pose} {t} host {t}")
        lines.append(f"ODOM {pose} 0 0 0 0 host 0")
    return lines


@pytest.mark.parametrize("stamps, why", [
    (["1.01893e+09"] * 40, "39 of 39 scan stamps repeat"),  # Belgioioso: all equal
    # a held-out log's %g stamps, not all equal: a step of 1e4 s now and then
    (["1.01893e+09"] * 20 + ["1.01894e+09"] * 20, "38 of 39 scan stamps repeat"),
    (["0"] * 40, "40 of 40 scan stamps are zero"),  # Örebro's scans
    # Infinite Corridor: four negative stamps, then one value printed 1,937 times
    (["-0.445999", "-0.913", "-1.343", "-1.82"] + ["4.29497e+09"] * 96,
     "98 of 99 scan stamps repeat"),
    # increasing, but printed to 1e4 s with scans about that far apart
    ([f"{1.0189e9 + 1e4 * k:.5e}" for k in range(40)], "printed to 10000 s"),
])
def test_unusable_stamps_give_a_file_order_time_base(tmp_path, stamps, why):
    path = tmp_path / "c.gfs.log"
    path.write_text("\n".join(_corrected_lines(stamps)) + "\n")
    log = read_carmen(path)
    meta = log.metadata["fuzzyseg.import"]
    assert meta["time_base"].startswith("file order, one scan every 3 s")
    assert why in meta["time_base"]
    n = len(stamps)
    assert log.scans.stamps_ns.tolist() == [3_000_000_000 * (k + 1) for k in range(n)]
    assert len(log.ground_truth) == n and len(log.odom) == n
    assert log.ground_truth.poses[:, 0].tolist() == pytest.approx(list(range(n)))
    steps = relative(log.odom.poses[:-1], log.odom.poses[1:])
    assert steps[:, 0] == pytest.approx([0.9] * (n - 1), abs=1e-5)  # the raw odometry
    assert meta["odometry"] == "measured"


def test_usable_stamps_keep_their_time(tmp_path):
    """Freiburg-like %g stamps: 1e-3 s resolution against seconds between scans."""
    stamps = [f"{158.415 + 2.5 * k:g}" for k in range(40)]
    log = read_carmen(_write(tmp_path, _corrected_lines(stamps)))
    assert log.metadata["fuzzyseg.import"]["time_base"] == "logged stamps"
    assert log.scans.stamps_ns[1] == 160_915_000_000


def test_missing_odometry_predictions_are_said_and_refused(tmp_path):
    """Örebro: only the re-anchoring ODOM lines, no prediction of the next scan. The log
    maps (its reference poses are there), but localizing it on no motion is refused."""
    from fuzzyseg_cli.io.configfile import load_config
    from fuzzyseg_cli.linemap import LineMap
    from fuzzyseg_cli.localize import localize
    log = read_carmen(_write(tmp_path, _corrected_lines(["0"] * 30, predictions=False)))
    meta = log.metadata["fuzzyseg.import"]
    assert meta["odometry"].startswith("missing (only 0 of 29 scan steps")
    assert len(log.ground_truth) == 30
    line_map = LineMap([[0.0, -3.0]], [[30.0, -3.0]], ["wall"])
    with pytest.raises(FuzzysegError, match="raw odometry is missing"):
        localize(log, line_map, load_config(None, ()), ("laser",))


def _write(tmp_path: Path, lines: list[str]) -> Path:
    path = tmp_path / "c.gfs.log"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_robotlaser1_parameters_and_gzip(tmp_path):
    n = 8
    ranges = [1.5] * (n - 1) + [30.0]
    robot = (2.0, 1.0, 0.5)
    laser = compose(np.array(robot), np.array([0.1, 0.0, 0.0]))  # mounted 10 cm ahead
    line = (f"ROBOTLASER1 0 -0.5 1.0 {1.0 / (n - 1):.6f} 20.0 0.01 0 {n} {_fmt(ranges)} 0 "
            f"{_fmt(laser)} {_fmt(robot)} 0 0 0.1 0.1 0 5.0 host 5.0")
    rear = _flaser([3.0] * 4, robot, robot, 5.0, kind="RLASER")
    path = tmp_path / "r.log.gz"
    with gzip.open(path, "wt") as fh:
        fh.write("\n".join([_odom(robot, 5.0), line, rear]) + "\n")
    s = read_carmen(path).scans
    assert s.ranges.shape == (1, n)  # the rear laser is skipped when a front one exists
    assert s.angle_min == pytest.approx(-0.5) and s.angle_increment == pytest.approx(1.0 / 7)
    assert s.range_max == pytest.approx(20.0)
    assert np.isnan(s.ranges[0, -1])  # beyond the laser's maximum range
    assert s.mount == pytest.approx([0.1, 0.0, 0.0], abs=1e-6)


def test_rear_laser_used_when_alone(tmp_path):
    path = tmp_path / "rear.log"
    path.write_text(_flaser([3.0] * 181, (0, 0, 0), (0, 0, 0), 1.0, kind="RLASER") + "\n")
    log = read_carmen(path)
    assert log.scans.ranges.shape == (1, 181)
    assert log.scans.angle_increment == pytest.approx(math.pi / 180)
    assert log.metadata["fuzzyseg.import"]["laser_record"] == "RLASER"


@pytest.mark.parametrize("text, match", [
    ("hello world\nthis is not a log\n", "not a CARMEN log"),
    ("ODOM 0 0 0 0 0 0 1.0 h 1.0\nFLASER 180 1 2 3\n", "line 2"),
    ("ODOM 0 0 zero 0 0 0 1.0 h 1.0\n", "line 1"),
    ("PARAM a b\nNEFF 3\n", "not a CARMEN log"),
])
def test_malformed_logs_raise_one_line_errors(tmp_path, text, match):
    path = tmp_path / "bad.log"
    path.write_text(text)
    with pytest.raises(FuzzysegError, match=match) as err:
        read_carmen(path)
    assert "\n" not in str(err.value)


def test_missing_and_corrupt_gzip(tmp_path):
    with pytest.raises(FuzzysegError, match="no such file"):
        read_carmen(tmp_path / "none.log")
    bad = tmp_path / "bad.log.gz"
    bad.write_bytes(b"\x1f\x8b\x08\x00garbage")
    with pytest.raises(FuzzysegError, match="cannot read"):
        read_carmen(bad)


@pytest.mark.realdata
def test_intel_log_imports_with_reference_and_raw_odometry():
    if not INTEL.is_file():
        pytest.skip(f"real-robot log not found: {INTEL}")
    log = read_carmen(INTEL)
    meta = log.metadata["fuzzyseg.import"]
    assert meta["corrected"] == "true" and meta["scans"] == "910"
    s = log.scans
    assert s.ranges.shape == (910, 180)
    assert s.angle_min == pytest.approx(-math.pi / 2)
    assert s.angle_increment == pytest.approx(math.pi / 180)
    assert np.isnan(s.ranges).any() and np.nanmax(s.ranges) < 80.0
    assert np.all(np.diff(s.stamps_ns) > 0)
    gt, od = log.ground_truth, log.odom
    assert len(gt) == len(od) == 910 and gt.frame_id == "map"
    assert gt.poses[0] == pytest.approx([0.600266, -0.0320327, -0.354665])
    assert np.array_equal(od.stamps_ns, s.stamps_ns)
    ref_inc, raw_inc = relative(gt.poses[:-1], gt.poses[1:]), relative(od.poses[:-1], od.poses[1:])
    diff = np.hypot(*(ref_inc[:, :2] - raw_inc[:, :2]).T)
    assert np.median(diff) > 0.01  # raw odometry, not the corrected poses again
    assert np.median(diff) < 0.2  # ... but the same motion
    ref_len = np.hypot(*np.diff(gt.poses[:, :2], axis=0).T).sum()
    raw_len = np.hypot(*np.diff(od.poses[:, :2], axis=0).T).sum()
    assert raw_len == pytest.approx(ref_len, rel=0.05)
    aligned = compose(gt.poses[0], od.poses)
    drift = np.hypot(*(aligned[:, :2] - gt.poses[:, :2]).T)
    assert 10.0 < drift.max() < 150.0  # README: up to ~60 m over ~500 m
    # four scans are stamped behind the scan before them; in file order the raw odometry
    # follows the reference everywhere (resorted, it was 30 degrees off at scan 724)
    assert "FLASER 4" in meta["clock_repairs"]
    assert np.degrees(np.abs(np.angle(np.exp(1j * (ref_inc[:, 2] - raw_inc[:, 2]))))).max() < 25

"""MCAP / ROS 2 bag I/O: round trips, damaged files, real bags, and outside readers."""

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.writer import Writer
from rosbags.highlevel import AnyReader

from fuzzyseg_cli.errors import FuzzysegError
from fuzzyseg_cli.geometry import wrap_angle as wrap
from fuzzyseg_cli.io.logs import log_info, read_log, write_log
from fuzzyseg_cli.io.messages import msgdef_text, new, typestore
from fuzzyseg_cli.io.results import read_results, write_results
from fuzzyseg_cli.io.segfile import read_segments, write_segments
from fuzzyseg_cli.linemap import LineMap
from fuzzyseg_cli.records import (
    BeliefSnapshot,
    Estimates,
    FuzzySegments,
    LaserScans,
    LocalizationRun,
    Log,
    PoseTrack,
    RunInfo,
    Sensor,
    SonarReadings,
)

T0 = 1_700_000_000_123_456_789
DATASETS = Path("/work/shared/datasets/ros2")
DOCTOR = Path(sys.executable).with_name("pymcap-cli")
if not DOCTOR.exists() and shutil.which("pymcap-cli"):
    DOCTOR = Path(shutil.which("pymcap-cli"))


def small_map():
    return LineMap([[0, 0], [4, 0]], [[4, 0], [4, 3]], ["wall", "glass"])


def small_log(n_scans=5, n_beams=37, angle_min=-np.pi / 2, inc=np.pi / 36):
    rng = np.random.default_rng(1)
    ranges = rng.uniform(0.5, 7.0, (n_scans, n_beams)).astype(np.float32)
    ranges[0, 0] = np.nan
    ranges[1, 2] = 9.5  # beyond range_max -> NaN
    ranges[2, 3] = 0.01  # below range_min -> NaN
    scans = LaserScans(T0 + np.arange(n_scans, dtype=np.int64) * 100_000_000, ranges,
                       angle_min, inc, 0.05, 8.0, np.array([0.12, -0.02, 0.1]))
    sonar = SonarReadings(T0 + np.arange(8, dtype=np.int64) * 40_000_000 + 5,
                          np.array([0, 3, 1, 2, 3, 0, 1, 2]), rng.uniform(0.2, 5.0, 8),
                          np.array([[0.2, 0, 0], [0.1, 0.2, 1.0], [0.1, -0.2, -1.0],
                                    [-0.2, 0, 3.1]]), 0.26, 0.15, 5.0)
    n = 12
    poses = np.column_stack([np.linspace(0, 1, n), np.linspace(0, 0.5, n), np.linspace(-3, 3, n)])
    odom = PoseTrack(T0 + np.arange(n, dtype=np.int64) * 50_000_000, poses, "odom", "base_link",
                     np.column_stack([np.full(n, 0.3), np.full(n, -0.1)]))
    gt = PoseTrack(odom.stamps_ns.copy(), poses + [1.0, 2.0, 0.0], "map", "base_link")
    meta = {"fuzzyseg.sim": {"seed": "0", "world": "office"}}
    return Log(odom, scans, sonar, gt, small_map(), meta)


def test_log_round_trip_keeps_every_topic(tmp_path):
    log = small_log()
    path = tmp_path / "a.mcap"
    write_log(path, log, metadata={"extra": {"k": "v"}})
    back = read_log(path)
    s, b = log.scans, back.scans
    np.testing.assert_array_equal(b.stamps_ns, s.stamps_ns)
    expected = s.ranges.copy()
    expected[(expected < s.range_min) | (expected > s.range_max)] = np.nan
    np.testing.assert_array_equal(b.ranges, expected)
    assert np.isnan(b.ranges[1, 2]) and np.isnan(b.ranges[2, 3])
    assert b.angle_min == pytest.approx(s.angle_min) and b.angle_increment == pytest.approx(
        s.angle_increment)
    assert (b.range_min, b.range_max) == pytest.approx((s.range_min, s.range_max))
    np.testing.assert_allclose(b.mount, s.mount, atol=1e-9)
    assert b.frame_id == "laser"
    # sonar: one Range per reading, mounts from /tf_static
    order = np.argsort(log.sonar.stamps_ns)
    np.testing.assert_array_equal(back.sonar.stamps_ns, log.sonar.stamps_ns[order])
    np.testing.assert_array_equal(back.sonar.sensor, log.sonar.sensor[order])
    np.testing.assert_allclose(back.sonar.ranges, log.sonar.ranges[order], rtol=1e-6)
    np.testing.assert_allclose(back.sonar.mounts, log.sonar.mounts, atol=1e-9)
    assert back.sonar.field_of_view == pytest.approx(0.26)
    assert back.sonar.max_range == pytest.approx(5.0)
    for got, want in ((back.odom, log.odom), (back.ground_truth, log.ground_truth)):
        np.testing.assert_array_equal(got.stamps_ns, want.stamps_ns)
        np.testing.assert_allclose(got.poses[:, :2], want.poses[:, :2], atol=1e-12)
        np.testing.assert_allclose(wrap(got.poses[:, 2] - want.poses[:, 2]), 0, atol=1e-12)
        assert (got.frame_id, got.child_frame_id) == (want.frame_id, want.child_frame_id)
    np.testing.assert_allclose(back.odom.velocities, log.odom.velocities)
    assert back.ground_truth.velocities is None
    np.testing.assert_array_equal(back.line_map.starts, log.line_map.starts)
    assert list(back.line_map.materials) == ["wall", "glass"]
    assert back.metadata == {"fuzzyseg.sim": {"seed": "0", "world": "office"},
                             "extra": {"k": "v"}}


def test_full_circle_scan_with_any_angle_min(tmp_path):
    log = small_log(n_beams=720, angle_min=-3.1241, inc=2 * np.pi / 720)
    log.sonar = None
    log.ground_truth = None
    write_log(tmp_path / "c.mcap", log)
    back = read_log(tmp_path / "c.mcap")
    assert back.scans.ranges.shape == (5, 720)
    assert back.scans.angle_min == pytest.approx(-3.1241)
    assert back.sonar is None and back.ground_truth is None


def test_log_info_lists_topics_attachments_and_metadata(tmp_path):
    path = tmp_path / "i.mcap"
    write_log(path, small_log())
    info = log_info(path)
    counts = {t["topic"]: (t["type"], t["count"]) for t in info["topics"]}
    assert counts == {"/scan": ("sensor_msgs/msg/LaserScan", 5),
                      "/sonar": ("sensor_msgs/msg/Range", 8),
                      "/odom": ("nav_msgs/msg/Odometry", 12),
                      "/ground_truth": ("nav_msgs/msg/Odometry", 12),
                      "/tf": ("tf2_msgs/msg/TFMessage", 12),
                      "/tf_static": ("tf2_msgs/msg/TFMessage", 1)}
    assert info["start_ns"] == T0 and info["end_ns"] == T0 + 11 * 50_000_000
    assert info["duration_s"] == pytest.approx(0.55)
    assert [a["name"] for a in info["attachments"]] == ["map.json"]
    assert info["attachments"][0]["size"] > 50
    assert info["metadata"] == ["fuzzyseg.sim"]


def test_outside_readers_accept_our_log(tmp_path):
    path = tmp_path / "r.mcap"
    write_log(path, small_log())
    with AnyReader([path]) as reader:
        assert reader.topics["/scan"].msgcount == 5
        conn = next(c for c in reader.connections if c.topic == "/sonar")
        _, _, raw = next(reader.messages(connections=[conn]))
        msg = reader.deserialize(raw, conn.msgtype)
        assert msg.radiation_type == 0 and msg.header.frame_id.startswith("sonar_")


def make_segments(n, source, seed):
    rng = np.random.default_rng(seed)
    a = rng.uniform(-0.2, 0.2, (n, 2))
    t = np.sort(np.abs(a), axis=1)
    trap = np.column_stack([-t[:, 1], -t[:, 0], t[:, 0], t[:, 1]])
    return FuzzySegments(rng.uniform(0, 5, n), rng.uniform(-3, 3, n), trap, trap * 0.1,
                         rng.normal(size=(n, 2)), rng.normal(size=(n, 2)),
                         rng.integers(2, 50, n), np.full(n, source, dtype=np.int8),
                         np.zeros(n, dtype=np.int64))


def test_segments_round_trip_with_empty_extractions(tmp_path):
    stamps = T0 + np.arange(3, dtype=np.int64) * 10**8
    L, S = Sensor.LASER, Sensor.SONAR
    laser = [make_segments(4, L, 0), FuzzySegments.empty(), make_segments(1, L, 1)]
    sonar = [make_segments(2, S, 2), make_segments(3, S, 3), FuzzySegments.empty()]
    path = tmp_path / "s.segments.mcap"
    write_segments(path, stamps, laser, sonar)
    got_stamps, got_laser, got_sonar = read_segments(path)
    np.testing.assert_array_equal(got_stamps, stamps)
    for got, want in zip(got_laser + got_sonar, laser + sonar, strict=True):
        assert len(got) == len(want)
        for f in ("rho", "theta", "t_rho", "t_theta", "start", "end", "k", "source"):
            np.testing.assert_allclose(getattr(got, f), getattr(want, f))
    info = {t["topic"]: t["count"] for t in log_info(path)["topics"]}
    assert info == {"/fuzzy_segments/laser": 3, "/fuzzy_segments/sonar": 3,
                    "/fuzzy_segments/markers": 3}
    # Markers: DELETEALL first, then per sensor one LINE_LIST with 2 points per segment and
    # one with its fuzzy width (2 lines per segment, at the support of t_rho).
    with AnyReader([path]) as reader:
        conn = next(c for c in reader.connections if c.topic == "/fuzzy_segments/markers")
        _, _, raw = next(reader.messages(connections=[conn]))
        markers = reader.deserialize(raw, conn.msgtype).markers
    assert markers[0].action == 3
    assert [(m.ns, m.type, len(m.points)) for m in markers[1:]] == [
        ("fuzzy_segments/laser", 5, 8), ("fuzzy_segments/laser/width", 5, 16),
        ("fuzzy_segments/sonar", 5, 4), ("fuzzy_segments/sonar/width", 5, 8)]
    assert markers[1].color != markers[3].color
    seg, width = laser[0], markers[2]
    normal = np.array([np.cos(seg.theta[0]), np.sin(seg.theta[0])])
    lo = seg.start[0] + seg.t_rho[0, 0] * normal
    assert (width.points[0].x, width.points[0].y) == pytest.approx(tuple(lo))


def small_run():
    n = 4
    est = Estimates(T0 + np.arange(n, dtype=np.int64) * 10**8,
                    np.array([[1, 2, 0.5], [1.1, 2, 0.6], [1.2, 2.1, -3.1], [1.3, 2.2, 3.1]]),
                    np.array([0.1, 0.5, 0.9, 1.0]), np.array([False, False, True, True]),
                    np.array([[0, 2], [0.9, 1.3], [1.1, 1.3], [1.2, 1.4]]),
                    np.array([[1, 3], [1.8, 2.2], [2.0, 2.2], [2.1, 2.3]]),
                    np.array([[-np.pi, np.pi], [0.4, 0.8], [3.0, -3.0], [3.0, -3.0]]))
    heights = np.array([[0.0, 0.5, 1.0], [0.25, 0.333, 0.75]], dtype=np.float32)
    beliefs = [BeliefSnapshot(int(est.stamps_ns[0]), heights, 0.1, (-1.0, -2.0))]
    gt = PoseTrack(est.stamps_ns.copy(), est.poses + 0.01, "map", "base_link")
    return LocalizationRun("x", est, gt, small_map(), beliefs,
                           RunInfo(cycles=4, cpu_s=0.5, wall_s=0.6, config={"grid.cell": "0.1"},
                                   extra={"note": "kept"}))


def test_results_round_trip(tmp_path):
    run = small_run()
    path = tmp_path / "office-seed0.localized.mcap"
    write_results(path, run)
    back = read_results(path)
    assert back.name == "office-seed0"
    e, b = run.estimates, back.estimates
    for f in ("stamps_ns", "poses", "reliability", "converged", "box_x", "box_y", "box_theta"):
        np.testing.assert_array_equal(getattr(b, f), getattr(e, f))
    assert len(back.beliefs) == 1
    np.testing.assert_allclose(back.beliefs[0].heights, run.beliefs[0].heights, atol=0.005)
    assert back.beliefs[0].origin == (-1.0, -2.0)
    assert back.beliefs[0].resolution == pytest.approx(0.1)
    np.testing.assert_allclose(back.ground_truth.poses, run.ground_truth.poses)
    assert len(back.line_map) == 2
    assert back.run_info == run.run_info  # typed, through its strings and back
    # /estimate covariance: (half-width / 2)^2, any heading -> large
    with AnyReader([path]) as reader:
        conn = next(c for c in reader.connections if c.topic == "/estimate")
        msgs = [reader.deserialize(raw, conn.msgtype) for _, _, raw in
                reader.messages(connections=[conn])]
    assert [m.header.frame_id for m in msgs] == ["map"] * 4
    cov0, cov1, cov2 = (m.pose.covariance for m in msgs[:3])
    assert cov0[0] == pytest.approx((1.0 / 2) ** 2) and cov0[35] >= 1e3
    assert cov1[7] == pytest.approx((0.2 / 2) ** 2)
    assert cov1[35] == pytest.approx((0.2 / 2) ** 2)
    assert cov2[35] == pytest.approx(((2 * np.pi - 6.0) / 4) ** 2)  # wraps across ±π


@pytest.mark.skipif(not DOCTOR.exists(), reason="pymcap-cli is not installed")
def test_our_files_pass_mcap_doctor(tmp_path):
    write_log(tmp_path / "log.mcap", small_log())
    stamps = T0 + np.arange(2, dtype=np.int64)
    write_segments(tmp_path / "seg.mcap", stamps, [make_segments(2, Sensor.LASER, 0)] * 2, [])
    write_results(tmp_path / "res.mcap", small_run())
    write_segments(tmp_path / "seg2.mcap", stamps, [], [make_segments(1, Sensor.SONAR, 0)] * 2,
                   metadata={"fuzzyseg.segments": {"log": "x.mcap"}})
    # A file without attachments (segments) may get doctor "info" notes, never more.
    for name, infos in (("log.mcap", 0), ("seg.mcap", 3), ("seg2.mcap", 2), ("res.mcap", 0)):
        out = subprocess.run([str(DOCTOR), "doctor", "--format", "jsonl", str(tmp_path / name)],
                             capture_output=True, text=True, timeout=60)
        assert out.returncode == 0, out.stdout + out.stderr
        lines = [json.loads(line) for line in out.stdout.splitlines() if line.strip()]
        summary = [x for x in lines if x.get("type") == "summary"]
        assert len(summary) == 1, out.stdout
        assert (summary[0]["errors"], summary[0]["warnings"]) == (0, 0), out.stdout
        assert summary[0]["info"] <= infos, out.stdout
        assert summary[0]["complete"] and summary[0]["messages"] > 0


# ---------------------------------------------------------------- damaged and foreign inputs


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(FuzzysegError, match="no such file"):
        read_log(tmp_path / "nope.mcap")


def test_non_mcap_file_is_a_clear_error(tmp_path):
    path = tmp_path / "notes.mcap"
    path.write_text("hello, this is not a log\n" * 4)
    with pytest.raises(FuzzysegError, match="not an MCAP file"):
        read_log(path)
    with pytest.raises(FuzzysegError, match="not an MCAP file"):
        log_info(path)


def test_folder_that_is_not_a_bag(tmp_path):
    with pytest.raises(FuzzysegError, match="not a ROS 2 bag"):
        read_log(tmp_path)


def test_truncated_mcap_is_a_clear_error(tmp_path):
    path = tmp_path / "cut.mcap"
    write_log(path, small_log(n_scans=50))
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(FuzzysegError, match="truncated MCAP file"):
        read_log(path)
    with pytest.raises(FuzzysegError, match="truncated MCAP file"):
        log_info(path)


def test_missing_scan_topic_names_the_topics_and_the_option(tmp_path):
    path = tmp_path / "a.mcap"
    write_log(path, small_log())
    with pytest.raises(FuzzysegError) as err:
        read_log(path, scan_topic="/base_scan")
    text = str(err.value)
    assert "/base_scan" in text and "/scan" in text and "/odom" in text
    assert "--scan-topic" in text and "\n" not in text


def tf(parent, child, xyz, quat):
    return new("geometry_msgs/msg/TransformStamped",
               header=new("std_msgs/msg/Header", frame_id=parent), child_frame_id=child,
               transform=new("geometry_msgs/msg/Transform",
                             translation=new("geometry_msgs/msg/Vector3", x=xyz[0], y=xyz[1],
                                             z=xyz[2]),
                             rotation=new("geometry_msgs/msg/Quaternion", x=quat[0], y=quat[1],
                                          z=quat[2], w=quat[3])))


def write_foreign_bag(path, use_chunking=True):
    """A bag as another robot would record it: scans in frame `lidar` under a TF chain,
    odometry only on /tf (odom -> base_footprint), an unused topic."""
    store = typestore()
    with open(path, "wb") as f:
        w = Writer(f, use_chunking=use_chunking)
        w.start(profile="ros2", library="test")
        ids = {}
        for topic, typ in (("/tf_static", "tf2_msgs/msg/TFMessage"),
                           ("/tf", "tf2_msgs/msg/TFMessage"),
                           ("/front_scan", "sensor_msgs/msg/LaserScan"),
                           ("/chatter", "std_msgs/msg/String")):
            sid = w.register_schema(typ, "ros2msg", msgdef_text(typ).encode())
            ids[topic] = (w.register_channel(topic, "cdr", sid), typ)

        def put(topic, msg, t):
            cid, typ = ids[topic]
            w.add_message(cid, log_time=t, publish_time=t,
                          data=bytes(store.serialize_cdr(msg, typ)))

        s = math.sqrt(0.5)
        # base_footprint -> base_link: up 0.1; base_link -> lidar: forward 0.2, yawed 90°,
        # mounted upside down (rolled 180°): its beams sweep clockwise seen from above.
        q_roll_yaw = (s, s, 0.0, 0.0)  # yaw 90° then roll 180° about the lidar x axis
        put("/tf_static", new("tf2_msgs/msg/TFMessage", transforms=[
            tf("base_footprint", "base_link", (0, 0, 0.1), (0, 0, 0, 1)),
            tf("base_link", "lidar", (0.2, 0.05, 0.3), q_roll_yaw)]), T0)
        for i in range(5):
            t = T0 + i * 10**8
            put("/tf", new("tf2_msgs/msg/TFMessage", transforms=[
                tf("odom", "base_footprint", (0.1 * i, 0, 0), (0, 0, 0, 1))]), t)
            scan = new("sensor_msgs/msg/LaserScan",
                       header=new("std_msgs/msg/Header", frame_id="lidar",
                                  stamp=new("builtin_interfaces/msg/Time", sec=t // 10**9,
                                            nanosec=t % 10**9)),
                       angle_min=-math.pi, angle_increment=2 * math.pi / 8, range_min=0.1,
                       range_max=10.0, ranges=np.array([1, 2, 3, 20, 0.05, 5, 6, 7], np.float32))
            put("/front_scan", scan, t)
            put("/chatter", new("std_msgs/msg/String", data="hi"), t)
        w.finish()


@pytest.mark.parametrize("use_chunking", [True, False])
def test_foreign_bag_tf_chain_and_odometry_from_tf(tmp_path, use_chunking):
    path = tmp_path / "foreign.mcap"
    write_foreign_bag(path, use_chunking)
    with pytest.raises(FuzzysegError, match="--scan-topic"):
        read_log(path)
    log = read_log(path, scan_topic="/front_scan")
    assert log.scans.ranges.shape == (5, 8)
    assert np.isnan(log.scans.ranges[:, 3]).all() and np.isnan(log.scans.ranges[:, 4]).all()
    mount = log.scans.mount
    np.testing.assert_allclose(mount[:2], [0.2, 0.05], atol=1e-12)
    assert abs(wrap(mount[2] - math.pi / 2)) < 1e-9
    # upside down: the beam logged first (angle_min = -180°, range 1 m) points at
    # 90° + 180° = -90° in base_link, the one logged second (range 2 m, -135°) at -135°
    s = log.scans
    assert np.all(np.diff(s.angles) > 0)
    base = {float(s.ranges[0, i]): wrap(mount[2] + s.angles[i]) for i in range(8)}
    assert base[1.0] == pytest.approx(-math.pi / 2)
    assert base[2.0] == pytest.approx(-3 * math.pi / 4)
    assert len(log.odom) == 5 and log.odom.frame_id == "odom"
    np.testing.assert_allclose(log.odom.poses[:, 0], 0.1 * np.arange(5), atol=1e-12)
    assert log.sonar is None and log.ground_truth is None and log.line_map is None


# ---------------------------------------------------------------- real ROS 2 bags


@pytest.mark.parametrize("folder", ["olin-mac-first-floor", "olin-mac-first-floor-db3"])
def test_real_bag_reads_into_a_log(folder):
    path = DATASETS / folder
    if not path.is_dir():
        pytest.skip(f"{path} is absent")
    log = read_log(path)
    assert log.scans.ranges.shape == (357, 720)
    assert log.scans.frame_id == "rplidar_link"
    np.testing.assert_allclose(log.scans.mount[:2], [0.004, 0.0], atol=1e-3)
    assert log.scans.mount[2] == pytest.approx(math.pi / 2, abs=1e-6)
    assert np.all(np.diff(log.scans.stamps_ns) > 0)
    valid = log.scans.ranges[np.isfinite(log.scans.ranges)]
    assert valid.min() >= 0.15 - 1e-6 and valid.max() <= 12.0 + 1e-6
    assert len(log.odom) == 920 and log.odom.frame_id == "odom"
    assert log.sonar is None and log.ground_truth is None
    info = log_info(path)
    counts = {t["topic"]: t["count"] for t in info["topics"]}
    assert counts["/scan"] == 357 and counts["/odom"] == 920
    assert info["duration_s"] == pytest.approx(46.2, abs=0.1)


def test_real_bag_odometry_from_tf_matches_odom_topic():
    path = DATASETS / "olin-mac-first-floor"
    if not path.is_dir():
        pytest.skip(f"{path} is absent")
    from_tf = read_log(path, odom_topic="/no_such_odom")
    from_topic = read_log(path)
    assert len(from_tf.odom) > 900
    np.testing.assert_allclose(from_tf.odom.poses[-1, :2], from_topic.odom.poses[-1, :2],
                               atol=1e-3)


def test_rosbag2_folder_holding_our_file(tmp_path):
    """`rosbags` reads our file inside a rosbag2 folder, and so do we."""
    from rosbags.rosbag2 import Reader

    folder = tmp_path / "bag"
    folder.mkdir()
    write_log(folder / "log_0.mcap", small_log())
    info = log_info(folder / "log_0.mcap")
    topics = "".join(
        f"    - topic_metadata:\n        name: {t['topic']}\n        type: {t['type']}\n"
        f"        serialization_format: cdr\n        offered_qos_profiles: ''\n"
        f"      message_count: {t['count']}\n" for t in info["topics"])
    (folder / "metadata.yaml").write_text(
        "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: mcap\n"
        "  relative_file_paths:\n    - log_0.mcap\n"
        f"  duration:\n    nanoseconds: {info['end_ns'] - info['start_ns']}\n"
        f"  starting_time:\n    nanoseconds_since_epoch: {info['start_ns']}\n"
        f"  message_count: {info['message_count']}\n"
        f"  topics_with_message_count:\n{topics}"
        "  compression_format: ''\n  compression_mode: ''\n")
    with Reader(folder) as reader:
        assert {c.topic for c in reader.connections} >= {"/scan", "/odom", "/tf_static"}
        conn = next(c for c in reader.connections if c.topic == "/odom")
        n_odom = sum(1 for _ in reader.messages(connections=[conn]))
    assert n_odom == 12
    log = read_log(folder)
    assert log.scans.ranges.shape == (5, 37) and log.line_map is not None
    assert log_info(folder)["format"] == "rosbag2 (mcap)"


def test_fast_packers_match_rosbags_serialization():
    """The numpy CDR packers write exactly what rosbags' serializer writes."""
    from fuzzyseg_cli.io.cdr import pack_odometry, pack_scans, pack_sonar

    store = typestore()
    log = small_log()

    def header(stamp, frame):
        return new("std_msgs/msg/Header", frame_id=frame,
                   stamp=new("builtin_interfaces/msg/Time", sec=int(stamp) // 10**9,
                             nanosec=int(stamp) % 10**9))

    for track in (log.odom, log.ground_truth):
        for i, raw in enumerate(pack_odometry(track)):
            yaw = track.poses[i, 2]
            twist = new("geometry_msgs/msg/Twist")
            if track.velocities is not None:
                twist.linear.x, twist.angular.z = track.velocities[i]
            msg = new("nav_msgs/msg/Odometry", header=header(track.stamps_ns[i], track.frame_id),
                      child_frame_id=track.child_frame_id,
                      pose=new("geometry_msgs/msg/PoseWithCovariance", pose=new(
                          "geometry_msgs/msg/Pose",
                          position=new("geometry_msgs/msg/Point", x=track.poses[i, 0],
                                       y=track.poses[i, 1]),
                          orientation=new("geometry_msgs/msg/Quaternion", z=math.sin(yaw / 2),
                                          w=math.cos(yaw / 2)))),
                      twist=new("geometry_msgs/msg/TwistWithCovariance", twist=twist))
            assert raw == bytes(store.serialize_cdr(msg, "nav_msgs/msg/Odometry"))
    s = log.scans
    for i, raw in enumerate(pack_scans(s)):
        msg = new("sensor_msgs/msg/LaserScan", header=header(s.stamps_ns[i], s.frame_id),
                  angle_min=s.angle_min, angle_increment=s.angle_increment,
                  angle_max=s.angle_min + (s.ranges.shape[1] - 1) * s.angle_increment,
                  range_min=s.range_min, range_max=s.range_max, ranges=s.ranges[i])
        assert raw == bytes(store.serialize_cdr(msg, "sensor_msgs/msg/LaserScan"))
    r = log.sonar
    r.sensor = r.sensor + np.array([0, 10, 0, 0, 0, 0, 0, 0])  # two-digit frame name too
    for i, raw in enumerate(pack_sonar(r)):
        msg = new("sensor_msgs/msg/Range", header=header(r.stamps_ns[i], f"sonar_{r.sensor[i]}"),
                  radiation_type=0, field_of_view=r.field_of_view, min_range=r.min_range,
                  max_range=r.max_range, range=r.ranges[i])
        assert raw == bytes(store.serialize_cdr(msg, "sensor_msgs/msg/Range"))


@pytest.mark.parametrize("source", ["ours", "olin-mac-first-floor", "olin-mac-first-floor-db3"])
def test_bulk_decoding_equals_message_by_message_decoding(tmp_path, monkeypatch, source):
    import fuzzyseg_cli.io.logs as log_module

    if source == "ours":
        path = tmp_path / "ours.mcap"
        write_log(path, small_log())
    else:
        path = DATASETS / source
        if not path.is_dir():
            pytest.skip(f"{path} is absent")
    fast = read_log(path)
    monkeypatch.setattr(log_module, "cdr_table", lambda raws: None)
    slow = read_log(path)
    np.testing.assert_array_equal(fast.scans.ranges, slow.scans.ranges)
    np.testing.assert_array_equal(fast.scans.stamps_ns, slow.scans.stamps_ns)
    np.testing.assert_array_equal(fast.odom.stamps_ns, slow.odom.stamps_ns)
    np.testing.assert_allclose(fast.odom.poses, slow.odom.poses, rtol=0, atol=1e-12)
    if fast.odom.velocities is None:
        assert slow.odom.velocities is None
    else:
        np.testing.assert_array_equal(fast.odom.velocities, slow.odom.velocities)
    if source == "ours":
        for f in ("stamps_ns", "sensor", "ranges", "mounts"):
            np.testing.assert_array_equal(getattr(fast.sonar, f), getattr(slow.sonar, f))
        np.testing.assert_allclose(fast.ground_truth.poses, slow.ground_truth.poses, atol=1e-12)


def test_sonar_frames_of_one_message_size_but_other_name_lengths(tmp_path, monkeypatch):
    """Twelve transducers: "sonar_9" and "sonar_10" give Range messages of the same size
    whose names differ in length; the table decoding reads them as the message decoder does."""
    import fuzzyseg_cli.io.logs as logs

    log = small_log()
    n = 24
    rng = np.random.default_rng(4)
    mounts = np.column_stack([np.full(12, 0.2), np.zeros(12), np.linspace(-3, 3, 12)])
    log.sonar = SonarReadings(T0 + np.arange(n, dtype=np.int64) * 10_000_000 + 5,
                              np.arange(n) % 12, rng.uniform(0.2, 5.0, n), mounts, 0.26, 0.15,
                              5.0)
    path = tmp_path / "ring.mcap"
    write_log(path, log)
    fast = read_log(path).sonar
    monkeypatch.setattr(logs, "cdr_table", lambda raws: None)  # the per-message decoder
    slow = read_log(path).sonar
    for field in ("stamps_ns", "sensor", "ranges", "mounts"):
        np.testing.assert_array_equal(getattr(fast, field), getattr(slow, field))
    np.testing.assert_allclose(fast.ranges, log.sonar.ranges, rtol=1e-6)

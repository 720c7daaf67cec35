"""Trajectory metrics against hand-computed cases."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from fuzzyseg_cli.errors import FuzzysegError
from fuzzyseg_cli.records import Estimates, LocalizationRun, PoseTrack, RunInfo
from fuzzyseg_cli.report.metrics import (
    RUN_KEYS,
    ate,
    box_contains,
    interpolate_poses,
    read_tum,
    rpe,
    run_metrics,
    write_tum,
)

S = 1_000_000_000  # ns per second
T0 = 1_700_000_000 * S


def _estimates(stamps, poses, converged, half_box=(0.5, 0.5, 0.3), reliability=None):
    poses = np.asarray(poses, dtype=float)
    n = len(poses)
    hx, hy, ht = half_box
    return Estimates(
        stamps_ns=np.asarray(stamps, dtype=np.int64), poses=poses,
        reliability=np.full(n, 0.9) if reliability is None else np.asarray(reliability),
        converged=np.asarray(converged, dtype=bool),
        box_x=np.column_stack([poses[:, 0] - hx, poses[:, 0] + hx]),
        box_y=np.column_stack([poses[:, 1] - hy, poses[:, 1] + hy]),
        box_theta=np.column_stack([poses[:, 2] - ht, poses[:, 2] + ht]))


def test_interpolate_linear_shortest_arc_and_nan_outside():
    track = PoseTrack(np.array([0, 10, 20]) * S, np.array([[0.0, 0.0, 3.0],
                                                           [10.0, -4.0, -3.0],
                                                           [10.0, 6.0, -3.0]]))
    out = interpolate_poses(track, np.array([-1, 5, 10, 15, 21]) * S)
    assert np.isnan(out[0]).all() and np.isnan(out[4]).all()
    np.testing.assert_allclose(out[1, :2], [5.0, -2.0])
    # 3.0 -> -3.0 the short way passes through ±π (0.283 rad arc), not through 0.
    assert abs(out[1, 2]) == pytest.approx(math.pi, abs=1e-9)
    np.testing.assert_allclose(out[2], [10.0, -4.0, -3.0])
    np.testing.assert_allclose(out[3], [10.0, 1.0, -3.0])


def test_box_containment_with_wrapping_heading_intervals():
    n = 6
    bx = np.tile([-1.0, 1.0], (n, 1))
    by = np.tile([-1.0, 1.0], (n, 1))
    bt = np.array([[3.0, -3.0],            # wraps across ±π, written hi < lo
                   [3.0, 3.0 + 0.5],       # wraps across ±π, written hi > π
                   [3.0, -3.0],            # heading 0 is outside that wrapped interval
                   [-math.pi, math.pi],    # hi - lo = 2π: any heading
                   [-0.1, 0.1],            # ordinary interval, heading outside
                   [-0.1, 0.1]])           # ordinary, but x is outside the box
    poses = np.array([[0, 0, math.pi - 0.05], [0, 0, -math.pi + 0.1], [0, 0, 0.0],
                      [0, 0, 2.5], [0, 0, 0.2], [1.5, 0, 0.0]])
    got = box_contains(bx, by, bt, poses)
    assert got.tolist() == [True, True, False, True, False, False]


def test_ate_constant_offset_and_known_rotation():
    ref = np.array([[0, 0, 0], [4, 0, 0], [4, 3, 0], [0, 3, 0]], dtype=float)
    est = ref + [0.3, -0.4, 0.0]
    assert ate(est, ref)["rmse_m"] == pytest.approx(0.5)
    assert ate(est, ref, align=True)["rmse_m"] == pytest.approx(0.0, abs=1e-12)
    # Rotate the whole path by 30° about the origin: unaligned error per point is
    # 2 |p| sin(15°); aligning recovers the rotation exactly.
    a = math.radians(30)
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    est = ref.copy()
    est[:, :2] = ref[:, :2] @ rot.T
    radii = np.linalg.norm(ref[:, :2], axis=1)
    expect = math.sqrt(np.mean((2 * radii * math.sin(a / 2)) ** 2))
    assert ate(est, ref)["rmse_m"] == pytest.approx(expect)
    res = ate(est, ref, align=True)
    assert res["rmse_m"] == pytest.approx(0.0, abs=1e-9)
    assert res["yaw_rad"] == pytest.approx(-a)


def test_rpe_square_path_with_one_perturbed_corner():
    # Square of side 2 m, one pose per second, heading along the path.
    ref = np.array([[0, 0, 0], [2, 0, math.pi / 2], [2, 2, math.pi],
                    [0, 2, -math.pi / 2], [0, 0, 0]], dtype=float)
    stamps = np.arange(5) * S + T0
    assert rpe(ref, ref, stamps)["trans_rmse_m"] == pytest.approx(0.0, abs=1e-12)
    est = ref.copy()
    est[2, :2] += [0.1, 0.0]  # one pose 0.1 m off, heading right
    res = rpe(est, ref, stamps, delta_s=1.0)
    # Pairs (1,2) and (2,3) each see a 0.1 m relative error; (0,1), (3,4) none.
    assert res["pairs"] == 4
    assert res["trans_rmse_m"] == pytest.approx(math.sqrt(2 * 0.01 / 4))
    assert res["rot_rmse_deg"] == pytest.approx(0.0, abs=1e-9)
    # A constant global offset and a pure heading bias cancel in every relative motion
    # except the bias applied to the translation: rotate the whole est about the origin.
    a = math.radians(10)
    c, s = math.cos(a), math.sin(a)
    rot_est = ref.copy()
    rot_est[:, :2] = ref[:, :2] @ np.array([[c, s], [-s, c]]) + [5.0, -3.0]
    rot_est[:, 2] = ref[:, 2] + a
    res = rpe(rot_est, ref, stamps)
    assert res["trans_rmse_m"] == pytest.approx(0.0, abs=1e-9)
    assert res["rot_rmse_deg"] == pytest.approx(0.0, abs=1e-9)
    # Pairs 2 s apart over a heading error that grows by 2° a second: 4° per pair.
    drift = ref.copy()
    drift[:, 2] += np.radians(2.0) * np.arange(5)
    res = rpe(drift, ref, stamps, delta_s=2.0)
    assert res["pairs"] == 3
    assert res["rot_rmse_deg"] == pytest.approx(4.0)


def _straight_run(converged, offset=(0.0, 0.0, 0.0), info=None, truth=True):
    n = 21
    stamps = T0 + np.arange(n) * (S // 2)  # 2 Hz, 10 s
    true = np.column_stack([np.linspace(0, 10, n), np.zeros(n), np.zeros(n)])
    est = true + np.asarray(offset)
    gt = PoseTrack(stamps.copy(), true.copy(), frame_id="map") if truth else None
    return LocalizationRun("straight", _estimates(stamps, est, converged), gt, None,
                           run_info=info or RunInfo())


def test_run_metrics_offset_after_convergence_and_lost_convergence_still_counts():
    conv = np.zeros(21, dtype=bool)
    conv[4:10] = True  # converged at 2.0 s, lost again at 5.0 s
    run = _straight_run(conv, offset=(0.3, 0.4, math.radians(2.0)),
                        info=RunInfo(cycles=21, cpu_s=0.5, wall_s=0.7))
    run.estimates.poses[:4] += [5.0, 5.0, 1.0]  # huge errors before convergence are ignored
    m = run_metrics(run)
    assert tuple(m) == RUN_KEYS
    assert m["converged"] is True
    assert m["convergence_time_s"] == pytest.approx(2.0)
    for k in ("max", "mean", "rmse", "p95"):
        assert m["position_error_m"][k] == pytest.approx(0.5)
        assert m["heading_error_deg"][k] == pytest.approx(2.0)
    assert m["ate_rmse_m"] == pytest.approx(0.5)
    # The 2° heading bias turns each 1 m step seen from the estimate by 2°: 2 sin(1°) m.
    assert m["rpe_trans_rmse_m"] == pytest.approx(2 * math.sin(math.radians(1.0)))
    assert m["rpe_rot_rmse_deg"] == pytest.approx(0.0, abs=1e-9)
    assert m["box_containment"] == pytest.approx(1.0)  # 0.3 < 0.5, 0.4 < 0.5, 2° < 0.3 rad
    assert m["cycles"] == 21 and m["cpu_s"] == 0.5
    assert m["log_duration_s"] == pytest.approx(10.0)
    assert m["realtime_factor"] == pytest.approx(20.0)
    # Errors after convergence was lost are counted: a spike at the last cycle shows up.
    run.estimates.poses[-1, 0] += 2.0
    run.estimates.box_x[-1] += 2.0  # and its box went with it, missing the true pose
    m2 = run_metrics(run)
    assert m2["position_error_m"]["max"] == pytest.approx(math.hypot(2.3, 0.4))
    assert m2["box_containment"] == pytest.approx(16 / 17)


def test_run_metrics_log_start_from_run_info_and_explicit_duration():
    conv = np.zeros(21, dtype=bool)
    conv[4:] = True
    run = _straight_run(conv, info=RunInfo(log_start_ns=T0 - 3 * S))
    m = run_metrics(run, log_duration_s=60.0)
    assert m["convergence_time_s"] == pytest.approx(5.0)
    assert m["log_duration_s"] == 60.0
    assert m["cpu_s"] is None and m["realtime_factor"] is None


def test_never_converged_run_has_null_errors_in_json():
    run = _straight_run(np.zeros(21, dtype=bool), info=RunInfo(cpu_s=1.0))
    m = run_metrics(run)
    assert m["converged"] is False and m["convergence_time_s"] is None
    assert m["position_error_m"] == {"max": None, "mean": None, "rmse": None, "p95": None}
    assert m["heading_error_deg"]["rmse"] is None
    for k in ("box_containment", "ate_rmse_m", "rpe_trans_rmse_m", "rpe_rot_rmse_deg"):
        assert m[k] is None
    text = json.dumps(m, allow_nan=False)
    assert '"convergence_time_s": null' in text


def test_no_ground_truth_gives_null_errors_but_convergence():
    conv = np.ones(21, dtype=bool)
    m = run_metrics(_straight_run(conv, truth=False))
    assert m["converged"] is True and m["convergence_time_s"] == 0.0
    assert m["position_error_m"]["max"] is None and m["ate_rmse_m"] is None


def test_tum_round_trip_keeps_nanoseconds_and_yaw(tmp_path):
    stamps = np.array([T0 + 123_456_789, T0 + S, T0 + 2 * S + 1])
    poses = np.array([[1.0, 2.0, 0.5], [1.5, -2.0, -3.0], [0.0, 0.0, math.pi - 1e-6]])
    path = tmp_path / "est.tum"
    write_tum(path, stamps, poses)
    track = read_tum(path)
    assert track.stamps_ns.tolist() == stamps.tolist()
    np.testing.assert_allclose(track.poses[:, :2], poses[:, :2], atol=1e-6)
    np.testing.assert_allclose(np.cos(track.poses[:, 2] - poses[:, 2]), 1.0, atol=1e-9)


def test_read_tum_comments_and_malformed_line_number(tmp_path):
    path = tmp_path / "other.tum"
    half = math.sqrt(0.5)
    path.write_text("# evo style\n\n1.5 1 2 0 0 0 0 1\n2.5 3 4 0.2 0 0 "
                    f"{half} {half}  # comment\n")
    track = read_tum(path)
    assert track.stamps_ns.tolist() == [1_500_000_000, 2_500_000_000]
    assert track.poses[1, 2] == pytest.approx(math.pi / 2)
    path.write_text("1.0 0 0 0 0 0 0 1\n2.0 0 0 0 0 0 1\n")
    with pytest.raises(FuzzysegError, match=r":2: expected 8 values"):
        read_tum(path)
    path.write_text("1.0 0 0 0 0 0 0 1\nabc 0 0 0 0 0 0 1\n")
    with pytest.raises(FuzzysegError, match=r":2: not a number"):
        read_tum(path)

"""Trajectory errors of a localization run: per-cycle errors, ATE, RPE, box containment, TUM.

All poses are planar ``(x [m], y [m], yaw [rad])`` in frame ``map``; stamps are int64
nanoseconds since the epoch. The numeric functions take and return arrays and never do
I/O; only :func:`read_tum` and :func:`write_tum` touch files.

Conventions of :func:`run_metrics` (docs/formats.md "Reports" run record):

* **Log start** is ``run.run_info.log_start_ns`` when the localizer recorded it, else the
  stamp of the first estimate. ``convergence_time_s`` counts from there.
* **Log duration** is the ``log_duration_s`` argument, else ``run_info.log_duration_s``,
  else ``run_info.log_end_ns - log start``, else the span of the estimates' stamps.
* **Evaluated cycles** are all cycles from the first converged one to the end, whether or
  not they are still converged, at which ground truth (linearly interpolated to the
  estimate's stamp) exists.
* ``ate_rmse_m`` is *not* aligned: the estimates already live in ``map``, and aligning them
  would hide exactly the global offset a localizer can get wrong. It therefore equals
  ``position_error_m.rmse``. :func:`ate` offers the aligned variant.
* RPE pairs cycles ``Δt = 1 s`` apart (see :func:`rpe`).
* Missing quantities (never converged, no ground truth, no ``cpu_s``) are ``None``
  (JSON ``null``); every key is always present.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from ..errors import FuzzysegError
from ..geometry import compose, interpolate_track, relative, transform_points, wrap_angle
from ..io.atomic import atomic_path
from ..io.files import read_text
from ..linemap import LineMap
from ..records import LaserScans, LocalizationRun, PoseTrack
from ..sim.route import distance_to_segments  # the one point-to-segment distance

TWO_PI = 2.0 * math.pi
RUN_KEYS = ("name", "converged", "convergence_time_s", "position_error_m", "heading_error_deg",
            "box_containment", "ate_rmse_m", "rpe_trans_rmse_m", "rpe_rot_rmse_deg", "rpe_pairs",
            "scan_fit", "cycles", "cpu_s", "log_duration_s", "realtime_factor")
STAT_KEYS = ("max", "mean", "rmse", "p95")
RPE_DELTA_S = 1.0  # s, the pair spacing of the run record's RPE


def scan_points(scans: LaserScans, i: int, pose: np.ndarray) -> np.ndarray:
    """The returns of scan ``i`` (:meth:`~fuzzyseg_cli.records.LaserScans.returns`) as points
    (K, 2) in ``map``, through ``pose`` (base_link in map) ⊕ the laser mount: with a pose
    estimate and a map, how far they fall from its walls measures a run without reference."""
    r = np.asarray(scans.ranges[i], dtype=float)
    ok = scans.returns(r)
    a = scans.angles[ok]
    local = np.stack([r[ok] * np.cos(a), r[ok] * np.sin(a)], axis=-1)
    return transform_points(compose(np.asarray(pose, float), np.asarray(scans.mount, float)),
                            local)


SCAN_FIT_NEAR_M = 0.10  # m, a return this close to a map segment "fits" (within_10cm)


def scan_fit_points(scans: LaserScans | None, stamps_ns: np.ndarray, poses: np.ndarray,
                    converged: np.ndarray, line_map: LineMap | None) -> dict | None:
    """The scan fit's raw material, a score without ground truth: every valid return
    (:func:`scan_points`) of every scan from the first converged estimate to the last one,
    in ``map`` through the estimate (interpolated to the scan's stamp) ⊕ the laser mount,
    and its distance [m] to the nearest segment of ``line_map``.

    Returns ``{"points" (K, 2), "distances" (K,), "scan_t_ns" (M,), "scan_median_m" (M,)}``
    (M scans with at least one return), or ``None`` without scans, map, convergence or
    returns.
    """
    conv = np.flatnonzero(np.asarray(converged, dtype=bool))
    if scans is None or len(scans) == 0 or line_map is None or len(line_map) == 0 or not len(conv):
        return None
    st = np.asarray(stamps_ns, dtype=np.int64)[conv[0]:]
    ps = np.asarray(poses, dtype=float).reshape(-1, 3)[conv[0]:]
    scan_st = np.asarray(scans.stamps_ns, dtype=np.int64)
    pick = np.flatnonzero((scan_st >= st[0]) & (scan_st <= st[-1]))
    at, _, _ = interpolate_track(st, ps, scan_st[pick])
    pts, dist, t_ns, med = [], [], [], []
    for i, pose in zip(pick, at, strict=True):
        p = scan_points(scans, int(i), pose) if np.isfinite(pose).all() else np.zeros((0, 2))
        if not len(p):
            continue
        d = distance_to_segments(p, line_map.starts, line_map.ends)
        pts.append(p)
        dist.append(d)
        t_ns.append(int(scan_st[i]))
        med.append(float(np.median(d)))
    if not pts:
        return None
    return {"points": np.concatenate(pts), "distances": np.concatenate(dist),
            "scan_t_ns": np.asarray(t_ns, dtype=np.int64), "scan_median_m": np.asarray(med)}


def scan_fit(scans: LaserScans | None, stamps_ns: np.ndarray, poses: np.ndarray,
             converged: np.ndarray, line_map: LineMap | None) -> dict:
    """How well the scans fit the map through the estimates (:func:`scan_fit_points`):
    ``median_m``, ``p90_m`` [m] of the distances, ``within_10cm`` (share within
    :data:`SCAN_FIT_NEAR_M`) and ``scans`` (scored); values ``None`` (``scans`` 0) when
    there is nothing to score."""
    fit = scan_fit_points(scans, stamps_ns, poses, converged, line_map)
    if fit is None:
        return {"median_m": None, "p90_m": None, "within_10cm": None, "scans": 0}
    d = fit["distances"]
    return {"median_m": float(np.median(d)), "p90_m": float(np.percentile(d, 90)),
            "within_10cm": float(np.mean(d <= SCAN_FIT_NEAR_M)),
            "scans": int(len(fit["scan_t_ns"]))}


def run_scan_fit(run: LocalizationRun) -> dict | None:
    """The run record's ``scan_fit`` (docs/formats.md "Reports"): :func:`scan_fit` of the
    scans the results carry, ``None`` when there is nothing to score (no ``/scan`` in the
    results, no map, never converged)."""
    est = run.estimates
    fit = scan_fit(run.scans, est.stamps_ns, est.poses, est.converged, run.line_map)
    return None if fit["median_m"] is None else fit


def interpolate_poses(track: PoseTrack, stamps_ns: np.ndarray) -> np.ndarray:
    """The track's pose at each of ``stamps_ns`` [ns] -> (N, 3).

    Linear in x and y, along the shorter arc in yaw (result wrapped to ``[-π, π)``);
    NaN rows for stamps before the track's first or after its last stamp.
    """
    t = np.asarray(track.stamps_ns, dtype=np.int64)
    q = np.asarray(stamps_ns, dtype=np.int64).reshape(-1)
    out = np.full((len(q), 3), np.nan)
    if len(t) == 0 or len(q) == 0:
        return out
    order = np.argsort(t, kind="stable")
    poses, _, inside = interpolate_track(t[order], np.asarray(track.poses, float)[order], q)
    out[inside] = poses[inside]
    return out


def box_contains(box_x: np.ndarray, box_y: np.ndarray, box_theta: np.ndarray,
                 poses: np.ndarray) -> np.ndarray:
    """Whether each uncertainty box holds its pose -> bool (N,).

    ``box_x``, ``box_y`` (N, 2) [m] are ``[lo, hi]`` (inclusive); ``box_theta`` (N, 2) [rad] is a
    heading interval from ``lo`` counter-clockwise to ``hi``: it may wrap across ±π
    (``hi < lo`` or ``hi > π``), and ``hi - lo ≥ 2π`` means any heading. NaN poses or boxes
    give ``False``.
    """
    bx, by, bt = (np.asarray(b, dtype=float).reshape(-1, 2) for b in (box_x, box_y, box_theta))
    p = np.asarray(poses, dtype=float).reshape(-1, 3)
    eps = 1e-9
    in_x = (p[:, 0] >= bx[:, 0] - eps) & (p[:, 0] <= bx[:, 1] + eps)
    in_y = (p[:, 1] >= by[:, 0] - eps) & (p[:, 1] <= by[:, 1] + eps)
    raw = bt[:, 1] - bt[:, 0]
    any_heading = raw >= TWO_PI - eps
    width = np.mod(raw, TWO_PI)
    offset = np.mod(p[:, 2] - bt[:, 0], TWO_PI)
    in_t = any_heading | (offset <= width + eps) | (offset >= TWO_PI - eps)
    finite = np.isfinite(p).all(axis=1) & np.isfinite(bt).all(axis=1)
    return in_x & in_y & in_t & finite


def error_stats(errors: np.ndarray) -> dict[str, float | None]:
    """``{max, mean, rmse, p95}`` of the finite values of ``errors``; all ``None`` if none."""
    e = np.asarray(errors, dtype=float)
    e = e[np.isfinite(e)]
    if len(e) == 0:
        return dict.fromkeys(STAT_KEYS)
    return {"max": float(e.max()), "mean": float(e.mean()),
            "rmse": float(np.sqrt(np.mean(e * e))), "p95": float(np.percentile(e, 95))}


def _umeyama_2d(src: np.ndarray, dst: np.ndarray) -> tuple[float, np.ndarray]:
    """Rotation ``yaw`` and translation ``t`` minimising ``Σ |dst - (R(yaw) src + t)|²``."""
    mu_s, mu_d = src.mean(axis=0), dst.mean(axis=0)
    s, d = src - mu_s, dst - mu_d
    # For 2-D the optimal rotation angle has a closed form (Horn).
    num = np.sum(s[:, 0] * d[:, 1] - s[:, 1] * d[:, 0])
    den = np.sum(s[:, 0] * d[:, 0] + s[:, 1] * d[:, 1])
    yaw = math.atan2(num, den) if (num != 0.0 or den != 0.0) else 0.0
    c, sn = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -sn], [sn, c]])
    return yaw, mu_d - rot @ mu_s


def ate(est: np.ndarray, ref: np.ndarray, align: bool = False) -> dict:
    """Absolute trajectory error of positions ``est`` against ``ref`` (both (N, 3), same times).

    With ``align`` the estimate is first moved by the 2-D rigid transform (rotation and
    translation, no scale) that best fits it onto ``ref`` (Umeyama/Horn). Rows with any NaN
    are skipped. Returns ``rmse_m``, ``mean_m``, ``max_m`` [m], ``n`` (pairs used), and the
    alignment applied: ``yaw_rad`` [rad] and ``translation_m`` [x, y] (zero without ``align``).
    All error values are ``None`` if no pair is usable.
    """
    e = np.asarray(est, dtype=float).reshape(-1, 3)
    r = np.asarray(ref, dtype=float).reshape(-1, 3)
    if e.shape != r.shape:
        raise ValueError(f"ate: est {e.shape} and ref {r.shape} differ in shape")
    ok = np.isfinite(e).all(axis=1) & np.isfinite(r).all(axis=1)
    e, r = e[ok, :2], r[ok, :2]
    yaw, t = 0.0, np.zeros(2)
    if len(e) == 0:
        return {"rmse_m": None, "mean_m": None, "max_m": None, "n": 0,
                "yaw_rad": yaw, "translation_m": [0.0, 0.0]}
    if align and len(e) >= 2:
        yaw, t = _umeyama_2d(e, r)
        c, s = math.cos(yaw), math.sin(yaw)
        e = e @ np.array([[c, s], [-s, c]]) + t
    elif align:
        t = r[0] - e[0]
        e = e + t
    d = np.linalg.norm(e - r, axis=1)
    return {"rmse_m": float(np.sqrt(np.mean(d * d))), "mean_m": float(d.mean()),
            "max_m": float(d.max()), "n": int(len(d)),
            "yaw_rad": float(yaw), "translation_m": [float(t[0]), float(t[1])]}


def rpe(est: np.ndarray, ref: np.ndarray, stamps_ns: np.ndarray, delta_s: float = 1.0) -> dict:
    """Relative pose error over pairs of cycles ``delta_s`` [s] apart.

    Each cycle ``i`` is paired with the first cycle ``j`` at or after ``t_i + Δt`` (skipped
    if that gap exceeds ``1.5 Δt``, i.e. across a hole in the data). The error of a pair is
    ``E = (ref_i⁻¹ ref_j)⁻¹ (est_i⁻¹ est_j)`` in SE(2); returns ``trans_rmse_m`` (RMSE of
    ``|E_xy|`` [m]), ``rot_rmse_deg`` (RMSE of ``|E_yaw|`` [°]), ``trans_mean_m``,
    ``rot_mean_deg`` and ``pairs``. Pairs with NaN are skipped; ``None`` values if none is left.
    """
    e = np.asarray(est, dtype=float).reshape(-1, 3)
    r = np.asarray(ref, dtype=float).reshape(-1, 3)
    t = np.asarray(stamps_ns, dtype=np.int64).reshape(-1)
    if not (len(e) == len(r) == len(t)):
        raise ValueError("rpe: est, ref and stamps_ns differ in length")
    if delta_s <= 0:
        raise ValueError("rpe: delta_s must be positive")
    empty = {"trans_rmse_m": None, "rot_rmse_deg": None, "trans_mean_m": None,
             "rot_mean_deg": None, "pairs": 0}
    if len(t) < 2:
        return empty
    order = np.argsort(t, kind="stable")
    e, r, t = e[order], r[order], t[order]
    delta_ns = int(round(delta_s * 1e9))
    i = np.arange(len(t))
    j = np.searchsorted(t, t + delta_ns, side="left")
    keep = j < len(t)
    i, j = i[keep], j[keep]
    keep = (t[j] - t[i]) <= 1.5 * delta_ns
    i, j = i[keep], j[keep]
    err = relative(relative(r[i], r[j]), relative(e[i], e[j]))
    ok = np.isfinite(err).all(axis=1)
    err = err[ok]
    if len(err) == 0:
        return empty
    tr = np.hypot(err[:, 0], err[:, 1])
    rot = np.degrees(np.abs(wrap_angle(err[:, 2])))
    return {"trans_rmse_m": float(np.sqrt(np.mean(tr * tr))),
            "rot_rmse_deg": float(np.sqrt(np.mean(rot * rot))),
            "trans_mean_m": float(tr.mean()), "rot_mean_deg": float(rot.mean()),
            "pairs": int(len(err))}


def _finite(value: float | None) -> float | None:
    return float(value) if value is not None and math.isfinite(value) else None


def log_start_ns(run: LocalizationRun) -> int:
    """The log's start [ns]: ``run_info.log_start_ns`` if recorded, else the first estimate."""
    if run.run_info.log_start_ns is not None:
        return int(run.run_info.log_start_ns)
    st = run.estimates.stamps_ns
    return int(st[0]) if len(st) else 0


def _log_duration(run: LocalizationRun, given: float | None) -> float | None:
    if given is not None:
        return float(given)
    v = _finite(run.run_info.log_duration_s)
    if v is not None:
        return v
    end = _finite(run.run_info.log_end_ns)
    if end is not None:
        return (end - log_start_ns(run)) / 1e9
    st = run.estimates.stamps_ns
    return float(st[-1] - st[0]) / 1e9 if len(st) else None


def run_errors(run: LocalizationRun) -> dict[str, np.ndarray | int | float | None]:
    """Per-cycle errors of a run, for metrics and plots.

    Returns ``t_s`` (N,) seconds from the log start, ``truth`` (N, 3) ground truth at each
    estimate (NaN where there is none), ``position_error_m`` (N,), ``heading_error_deg`` (N,)
    (absolute, wrapped), ``contained`` bool (N,) (box holds the true pose), ``has_truth``
    bool (N,), ``first_converged`` (index of the first converged cycle or ``None``) and
    ``convergence_time_s`` (or ``None``).
    """
    est = run.estimates
    n = len(est)
    t0 = log_start_ns(run)
    t_s = (np.asarray(est.stamps_ns, dtype=np.int64) - t0) / 1e9
    poses = np.asarray(est.poses, dtype=float).reshape(-1, 3)
    if run.ground_truth is not None and len(run.ground_truth):
        truth = interpolate_poses(run.ground_truth, est.stamps_ns)
    else:
        truth = np.full((n, 3), np.nan)
    has_truth = np.isfinite(truth).all(axis=1)
    pos = np.hypot(poses[:, 0] - truth[:, 0], poses[:, 1] - truth[:, 1])
    head = np.degrees(np.abs(wrap_angle(poses[:, 2] - truth[:, 2])))
    contained = box_contains(est.box_x, est.box_y, est.box_theta, truth)
    conv = np.flatnonzero(np.asarray(est.converged, dtype=bool))
    first = int(conv[0]) if len(conv) else None
    return {"t_s": t_s, "truth": truth, "position_error_m": pos, "heading_error_deg": head,
            "contained": contained, "has_truth": has_truth, "first_converged": first,
            "convergence_time_s": None if first is None else float(t_s[first])}


def _clean(v: float | None) -> float | None:
    return None if v is None or not math.isfinite(v) else float(v)


def run_metrics(run: LocalizationRun, log_duration_s: float | None = None) -> dict:
    """The docs/formats.md "Reports" run record of ``run`` (conventions: module docstring).

    Keys: ``name``, ``converged``, ``convergence_time_s`` [s], ``position_error_m``
    {max, mean, rmse, p95} [m], ``heading_error_deg`` {…} [°], ``box_containment`` (0–1),
    ``ate_rmse_m``, ``rpe_trans_rmse_m`` [m], ``rpe_rot_rmse_deg`` [°], ``cycles``,
    ``cpu_s``, ``log_duration_s`` [s], ``realtime_factor`` (log duration / cpu_s).
    """
    err = run_errors(run)
    first = err["first_converged"]
    est = run.estimates
    n = len(est)
    pos_stats = dict.fromkeys(STAT_KEYS)
    head_stats = dict.fromkeys(STAT_KEYS)
    containment = ate_rmse = rpe_t = rpe_r = None
    rpe_pairs = 0
    if first is not None:
        sel = np.zeros(n, dtype=bool)
        sel[first:] = True
        sel &= err["has_truth"]
        if sel.any():
            pos_stats = error_stats(err["position_error_m"][sel])
            head_stats = error_stats(err["heading_error_deg"][sel])
            containment = float(np.mean(err["contained"][sel]))
            poses = np.asarray(est.poses, dtype=float).reshape(-1, 3)
            ate_rmse = ate(poses[sel], err["truth"][sel])["rmse_m"]
            r = rpe(poses[first:], err["truth"][first:], est.stamps_ns[first:], RPE_DELTA_S)
            rpe_t, rpe_r, rpe_pairs = r["trans_rmse_m"], r["rot_rmse_deg"], r["pairs"]
    cycles = _finite(run.run_info.cycles)
    cpu_s = _finite(run.run_info.cpu_s)
    duration = _log_duration(run, log_duration_s)
    rtf = duration / cpu_s if duration is not None and cpu_s is not None and cpu_s > 0 else None
    return {
        "name": run.name,
        "converged": first is not None,
        "convergence_time_s": _clean(err["convergence_time_s"]),
        "position_error_m": pos_stats,
        "heading_error_deg": head_stats,
        "box_containment": _clean(containment),
        "ate_rmse_m": _clean(ate_rmse),
        "rpe_trans_rmse_m": _clean(rpe_t),
        "rpe_rot_rmse_deg": _clean(rpe_r),
        "rpe_pairs": int(rpe_pairs),
        "scan_fit": run_scan_fit(run),
        "cycles": int(cycles) if cycles is not None else n,
        "cpu_s": cpu_s,
        "log_duration_s": _clean(duration),
        "realtime_factor": _clean(rtf),
    }


def track_metrics(name: str, track: PoseTrack, truth: PoseTrack,
                  window_ns: tuple[int, int] | None = None) -> dict:
    """The run record's keys for an external trajectory (e.g. a TUM file) against ``truth``.

    Every pose of ``track`` inside the truth's time span and inside ``window_ns`` (first,
    last stamp [ns]; the report passes the first run's evaluated window, so that both are
    scored over the same time) counts. There is no convergence flag or box, so
    ``converged``, ``convergence_time_s``, ``box_containment``, ``scan_fit``, ``cpu_s`` and
    ``realtime_factor`` are ``None``; ``log_duration_s`` is the scored poses' span.
    """
    stamps = np.asarray(track.stamps_ns, dtype=np.int64)
    poses = np.asarray(track.poses, dtype=float).reshape(-1, 3)
    if window_ns is not None:
        inside = (stamps >= window_ns[0]) & (stamps <= window_ns[1])
        stamps, poses = stamps[inside], poses[inside]
    ref = interpolate_poses(truth, stamps)
    ok = np.isfinite(ref).all(axis=1) & np.isfinite(poses).all(axis=1)
    pos = np.hypot(poses[:, 0] - ref[:, 0], poses[:, 1] - ref[:, 1])
    head = np.degrees(np.abs(wrap_angle(poses[:, 2] - ref[:, 2])))
    r = rpe(poses, ref, stamps, RPE_DELTA_S)
    return {
        "name": name, "converged": None, "convergence_time_s": None,
        "position_error_m": error_stats(pos[ok]), "heading_error_deg": error_stats(head[ok]),
        "box_containment": None,
        "ate_rmse_m": _clean(ate(poses[ok], ref[ok])["rmse_m"]) if ok.any() else None,
        "rpe_trans_rmse_m": _clean(r["trans_rmse_m"]),
        "rpe_rot_rmse_deg": _clean(r["rot_rmse_deg"]), "rpe_pairs": int(r["pairs"]),
        "scan_fit": None, "cycles": int(len(stamps)), "cpu_s": None,
        "log_duration_s": float(stamps[-1] - stamps[0]) / 1e9 if len(stamps) else None,
        "realtime_factor": None,
    }


def _parse_stamp_ns(text: str) -> int:
    """Seconds as text -> integer nanoseconds, exact for plain decimals."""
    s = text.strip()
    if "e" in s.lower() or s.lower() in ("nan", "inf", "-inf", "+inf"):
        v = float(s)
        if not math.isfinite(v):
            raise ValueError("timestamp is not finite")
        return int(round(v * 1e9))
    neg = s.startswith("-")
    whole, _, frac = s.lstrip("+-").partition(".")
    if not (whole or frac) or (whole and not whole.isdigit()) or (frac and not frac.isdigit()):
        raise ValueError(f"bad timestamp {text!r}")
    ns = int(whole or "0") * 1_000_000_000 + int((frac + "000000000")[:9])
    if len(frac) > 9 and int(frac[9]) >= 5:
        ns += 1
    return -ns if neg else ns


def read_tum(path: str | os.PathLike[str]) -> PoseTrack:
    """Read a TUM trajectory (``timestamp tx ty tz qx qy qz qw`` per line, seconds, ``#``
    comments) as a planar track in ``map``: x, y and the yaw of the quaternion.

    Lines are sorted by time. Malformed lines raise :class:`FuzzysegError` naming the line.
    """
    path = Path(path)
    text = read_text(path, "TUM trajectory")
    stamps: list[int] = []
    rows: list[tuple[float, float, float]] = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        body = line.split("#", 1)[0].strip()
        if not body:
            continue
        parts = body.replace(",", " ").split()
        if len(parts) != 8:
            raise FuzzysegError(f"{path}:{lineno}: expected 8 values "
                                f"'timestamp tx ty tz qx qy qz qw', got {len(parts)}")
        try:
            stamp = _parse_stamp_ns(parts[0])
            tx, ty, _tz, qx, qy, qz, qw = (float(v) for v in parts[1:])
        except ValueError:
            raise FuzzysegError(f"{path}:{lineno}: not a number in {body!r}") from None
        vals = (tx, ty, qx, qy, qz, qw)
        if not all(math.isfinite(v) for v in vals):
            raise FuzzysegError(f"{path}:{lineno}: non-finite value in {body!r}")
        if qx * qx + qy * qy + qz * qz + qw * qw < 1e-12:
            raise FuzzysegError(f"{path}:{lineno}: quaternion has zero length")
        yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        stamps.append(stamp)
        rows.append((tx, ty, yaw))
    if not rows:
        raise FuzzysegError(f"{path}: no poses in TUM trajectory")
    st = np.array(stamps, dtype=np.int64)
    order = np.argsort(st, kind="stable")
    return PoseTrack(st[order], np.array(rows, dtype=float)[order], frame_id="map",
                     child_frame_id="base_link")


def format_tum(stamps_ns: np.ndarray, poses: np.ndarray) -> str:
    """TUM text of planar poses: z = 0, quaternion about z, stamps in seconds (ns exact)."""
    st = np.asarray(stamps_ns, dtype=np.int64).reshape(-1)
    p = np.asarray(poses, dtype=float).reshape(-1, 3)
    if len(st) != len(p):
        raise ValueError("format_tum: stamps_ns and poses differ in length")
    lines = ["# timestamp tx ty tz qx qy qz qw"]
    for t, (x, y, yaw) in zip(st.tolist(), p.tolist(), strict=True):
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(yaw)):
            continue
        sec, ns = divmod(int(t), 1_000_000_000)
        lines.append(f"{sec}.{ns:09d} {x:.6f} {y:.6f} 0 0 0 "
                     f"{math.sin(yaw / 2):.9f} {math.cos(yaw / 2):.9f}")
    return "\n".join(lines) + "\n"


def write_tum(path: str | os.PathLike[str], stamps_ns: np.ndarray, poses: np.ndarray) -> None:
    """Write planar poses (N, 3) in ``map`` as a TUM trajectory (for evo), atomically.

    Rows with NaN are left out.
    """
    text = format_tum(stamps_ns, poses)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")

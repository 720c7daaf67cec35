"""Fuzzy segment extraction against the true walls of simulated office logs.

In the style of Nguyen et al., "A comparison of line extraction algorithms using 2D
laser rangefinder for indoor mobile robotics" (IROS 2005): per scan, the extracted
segments (in ``base_link``) are compared with the world's walls seen from the true pose.
A segment *matches* a wall when its orientation is within 3°, its ρ within 10 cm and its
projection overlaps the wall. Reported per sensor:

* TP (recall, laser only): share of the *extractable* walls of a scan that some segment
  matches; a wall is extractable when a noise-free scan hits it with at least ``n_min``
  consecutive beams spanning at least ``min_length``.
* precision: share of the extracted segments that match a wall; FP = 1 − precision.
  For sonar there is no clean notion of an extractable wall, so its TP is the precision.
* σΔρ, σΔθ of the matched segments (ρ and θ against the matched wall's true line).
* calibration: share of matched segments whose true ρ lies in the support (0-cut) and in
  the core (1-cut) of ``ρ + tρ``.
* speed: laser scans per second through ``extract_laser_segments`` alone, and log
  extractions per second through the whole ``segments_from_log`` (laser and sonar).

Run: ``python -m benchmarks.bench_segments [--seeds 1,2,3] [--holdout 4,5,6,7,8]
[--duration 180]``; writes ``docs/segments-benchmark.md``. The defaults of
``LaserSegmentConfig`` and ``SonarSegmentConfig`` were tuned on seeds 1-3 only.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fuzzyseg_cli import geometry
from fuzzyseg_cli.config import Config, SimConfig
from fuzzyseg_cli.records import FuzzySegments
from fuzzyseg_cli.segments import interpolate_odometry, segments_from_log
from fuzzyseg_cli.segments.laser import extract_laser_segments
from fuzzyseg_cli.sim.sensors import cast_rays
from fuzzyseg_cli.sim.simulate import simulate
from fuzzyseg_cli.sim.worlds import load_world

ANG_TOL = np.deg2rad(3.0)  # rad, orientation tolerance of a match
RHO_TOL = 0.10  # m, distance tolerance of a match
DOC = Path(__file__).resolve().parent.parent / "docs" / "segments-benchmark.md"


@dataclass
class Tally:
    """Accumulated comparison of one sensor's segments with the true walls."""

    extracted: int = 0
    matched: int = 0
    extractable: int = 0
    found: int = 0
    d_rho: list = field(default_factory=list)
    d_theta: list = field(default_factory=list)
    in_support: int = 0
    in_core: int = 0

    def row(self, name: str, recall: bool) -> dict:
        dr = np.concatenate(self.d_rho or [np.zeros(0)])
        dt = np.concatenate(self.d_theta or [np.zeros(0)])
        m = max(self.matched, 1)
        prec = self.matched / max(self.extracted, 1)
        return {"sensor": name, "segments": self.extracted,
                "TP": (self.found / max(self.extractable, 1)) if recall else prec,
                "precision": prec, "FP": 1.0 - prec,
                "sd_rho_cm": 100 * float(np.std(dr)) if len(dr) else float("nan"),
                "sd_theta_deg": float(np.rad2deg(np.std(dt))) if len(dt) else float("nan"),
                "support": self.in_support / m, "core": self.in_core / m}


def walls_in_frame(starts: np.ndarray, ends: np.ndarray, pose: np.ndarray):
    """Walls (map) seen from ``pose`` (map): endpoints and ``(ρ, θ)`` in the pose's frame."""
    inv = geometry.inverse(pose)
    s, e = geometry.transform_points(inv, starts), geometry.transform_points(inv, ends)
    rho, theta = geometry.line_from_endpoints(s, e)
    return s, e, rho, theta


def match(segs: FuzzySegments, s: np.ndarray, e: np.ndarray, rho: np.ndarray,
          theta: np.ndarray) -> np.ndarray:
    """Index of the wall each segment matches (−1: none); the nearest ρ among candidates."""
    if len(segs) == 0 or len(rho) == 0:
        return np.full(len(segs), -1)
    dth = np.abs(geometry.wrap_angle(segs.theta[:, None] - theta[None, :]))
    drho = np.abs(segs.rho[:, None] - rho[None, :])
    u = (e - s) / np.maximum(np.linalg.norm(e - s, axis=1), 1e-12)[:, None]  # wall directions
    ws, we = (s * u).sum(1), (e * u).sum(1)  # the wall's extent along itself
    ps = segs.start @ u.T
    pe = segs.end @ u.T
    lo, hi = np.minimum(ps, pe), np.maximum(ps, pe)
    overlap = (np.minimum(hi, we[None, :]) - np.maximum(lo, ws[None, :])) > 0
    ok = (dth < ANG_TOL) & (drho < RHO_TOL) & overlap
    cost = np.where(ok, drho, np.inf)
    j = np.argmin(cost, axis=1)
    return np.where(np.isfinite(cost[np.arange(len(segs)), j]), j, -1)


def tally_matches(t: Tally, segs: FuzzySegments, j: np.ndarray, rho: np.ndarray,
                  theta: np.ndarray) -> None:
    t.extracted += len(segs)
    ok = j >= 0
    t.matched += int(ok.sum())
    if not ok.any():
        return
    dr = rho[j[ok]] - segs.rho[ok]
    t.d_rho.append(dr)
    t.d_theta.append(geometry.wrap_angle(theta[j[ok]] - segs.theta[ok]))
    tr = segs.t_rho[ok]
    t.in_support += int(((dr >= tr[:, 0]) & (dr <= tr[:, 3])).sum())
    t.in_core += int(((dr >= tr[:, 1]) & (dr <= tr[:, 2])).sum())


def extractable_walls(world, laser_pose: np.ndarray, angles: np.ndarray, range_max: float,
                      n_min: int, min_length: float) -> np.ndarray:
    """Indices (into ``world``) of walls a noise-free scan sees well enough to extract."""
    keep = np.flatnonzero(world.materials != "glass")
    d, idx = cast_rays(np.repeat(laser_pose[None, :2], len(angles), 0), angles + laser_pose[2],
                       world.starts[keep], world.ends[keep])
    idx = np.where((idx >= 0) & (d <= range_max), keep[np.maximum(idx, 0)], -1)
    idx[(idx >= 0) & (world.materials[np.maximum(idx, 0)] != "wall")] = -1
    pts = laser_pose[:2] + d[:, None] * np.column_stack([np.cos(angles + laser_pose[2]),
                                                         np.sin(angles + laser_pose[2])])
    out = set()
    start = 0
    for i in range(1, len(idx) + 1):
        if i == len(idx) or idx[i] != idx[start]:
            if idx[start] >= 0 and i - start >= n_min \
                    and np.linalg.norm(pts[i - 1] - pts[start]) >= min_length:
                out.add(int(idx[start]))
            start = i
    return np.array(sorted(out), dtype=np.int64)


def evaluate_log(log, world, config: Config, sensors: tuple[str, ...] = ("laser", "sonar")
                 ) -> tuple[Tally, Tally, float, float]:
    """Compare one log's segments with the walls; also time the extraction."""
    t0 = time.perf_counter()
    stamps, laser, sonar = segments_from_log(log, config, sensors)
    whole = len(stamps) / (time.perf_counter() - t0)
    gt, _ = interpolate_odometry(log.ground_truth, stamps)
    lt, st = Tally(), Tally()
    for i in range(len(stamps)):
        s, e, rho, theta = walls_in_frame(world.starts, world.ends, gt[i])
        j = match(sonar[i], s, e, rho, theta)  # sonar sees every material
        tally_matches(st, sonar[i], j, rho, theta)
    if "laser" not in sensors:
        return lt, st, float("nan"), whole
    scans = log.scans
    angles = scans.angles
    rng_all = np.where((scans.ranges > scans.range_min) & (scans.ranges < scans.range_max),
                       scans.ranges, np.nan).astype(float)
    extract_laser_segments(rng_all[0], angles, scans.mount, config.laser)  # warm
    t0 = time.perf_counter()
    for i in range(len(stamps)):
        extract_laser_segments(rng_all[i], angles, scans.mount, config.laser, int(stamps[i]))
    alone = len(stamps) / (time.perf_counter() - t0)

    is_wall = world.materials == "wall"
    for i in range(len(stamps)):
        s, e, rho, theta = walls_in_frame(world.starts, world.ends, gt[i])
        # laser: only walls the laser can see (glass is passed through, dark gives nothing)
        js = np.flatnonzero(is_wall)
        j = match(laser[i], s[js], e[js], rho[js], theta[js])
        tally_matches(lt, laser[i], j, rho[js], theta[js])
        want = extractable_walls(world, geometry.compose(gt[i], scans.mount), angles,
                                 scans.range_max, config.laser.n_min, config.laser.min_length)
        lt.extractable += len(want)
        lt.found += len(np.intersect1d(want, js[j[j >= 0]]))
    return lt, st, alone, whole


def merge(a: Tally, b: Tally) -> Tally:
    return Tally(a.extracted + b.extracted, a.matched + b.matched, a.extractable + b.extractable,
                 a.found + b.found, a.d_rho + b.d_rho, a.d_theta + b.d_theta,
                 a.in_support + b.in_support, a.in_core + b.in_core)


def run(seeds: list[int], duration: float, world_name: str = "office",
        config: Config | None = None, sensors: tuple[str, ...] = ("laser", "sonar")) -> dict:
    """Simulate one log per seed and evaluate; returns the table rows and speeds."""
    config = config or Config()
    world = load_world(world_name)
    lt, st = Tally(), Tally()
    alone, whole = [], []
    for seed in seeds:
        log = simulate(world, SimConfig(duration=duration, seed=seed), world_name=world_name)
        a, b, sa, sw = evaluate_log(log, world, config, sensors)
        lt, st = merge(lt, a), merge(st, b)
        alone.append(sa)
        whole.append(sw)
    rows = [lt.row("laser", True)] if "laser" in sensors else []
    rows += [st.row("sonar", False)] if "sonar" in sensors else []
    return {"rows": rows,
            "scans_per_s": float(np.median(alone)), "log_per_s": float(np.median(whole)),
            "seeds": seeds, "duration": duration, "world": world_name}


def table(res: dict) -> str:
    lines = ["| sensor | segments | TP | precision | FP | σΔρ [cm] | σΔθ [°] | truth in support "
             "| truth in core |", "|---|---|---|---|---|---|---|---|---|"]
    for r in res["rows"]:
        lines.append(f"| {r['sensor']} | {r['segments']} | {100 * r['TP']:.1f} % "
                     f"| {100 * r['precision']:.1f} % | {100 * r['FP']:.1f} % "
                     f"| {r['sd_rho_cm']:.2f} | {r['sd_theta_deg']:.2f} "
                     f"| {100 * r['support']:.1f} % | {100 * r['core']:.1f} % |")
    lines.append("")
    lines.append(f"Laser extraction alone: {res['scans_per_s']:.0f} scans/s; whole "
                 f"`segments_from_log` (laser + sonar): {res['log_per_s']:.0f} extractions/s "
                 "(one core, median over logs).")
    return "\n".join(lines)


NOTES = """## Choices made where the paper leaves room (segments stage)

* **Standard error of ρ (eq. 5).** `s = σ·sqrt(1/k + t_c²/S_tt)`: the regression standard
  error of the offset measured from the frame's origin (`t_c` = centroid's position along
  the line from the foot of the normal, `S_tt` = the larger scatter eigenvalue). It is
  the paper's `σ/sqrt(k)` when the points face the origin squarely and adds what the
  orientation error does to ρ for a wall seen off to one side. Sonar segments are fitted
  in `odom` but their `s` is taken from the robot's latest position, since they are used
  in `base_link`.
* **Laser sensor floor.** `t1` alone left the truth outside the support in ~7 % of matched
  laser segments; `laser.rho_floor = 1.5 mm` (its normal 0.68/0.95 trapezoid added by ⊕)
  brings it to ~97 %. Sonar needs no floor: `t2`, `t3` cover it.
* **Laser end trimming.** After the iterative end-point fit an end point more than
  `end_trim` (2.5 cm) off its group's line is dropped and the group refitted: the split
  point at a corner often belongs to the next wall.
* **Sonar direction test.** The paper compares consecutive step directions; a few cm of range
  noise on 0.1 m steps turns them at random and cuts wall traces short. The default
  (`sonar.ang_test = "chord"`) compares the direction from the latest member at least
  `δmax` back to the new point with the candidate's chord `P_1 → P_u`; `"step"` is the paper's
  literal test. Measured (seeds 1-3, 120 s): chord 3361 segments, 74.7 % matching,
  σΔρ 1.8 cm; step 1650 segments, 86.1 % matching, σΔρ 1.3 cm. Chord gives twice the
  wall evidence at a lower match rate; `--set sonar.ang_test=step` switches.
* **Sonar new evidence.** Every extraction regroups the whole buffer, so a segment grows as
  the robot passes a wall, but only segments that contain a reading added since the
  previous extraction are returned; their `k` counts all their readings.
* **Sonar walk per transducer.** The walk does not run on from one transducer's readings
  into the next one's. Readings at the blanking distance (`min_range`) are dropped.
* **Sonar `min_points` = 5** (the paper: 4): with 4, 3938 segments and 69.9 % matching; with 5,
  3361 and 74.7 % (seeds 1-3, 120 s; the misses are mostly 4-8° off in orientation).
* **Sonar k1-k4.** With `k1..k4 = 0` (t1 alone) the support held the truth in 84 % of matched
  sonar segments, the core in 54 %; the defaults bring this to ~96 % and ~76 %.

"""

TARGETS = {  # the targets: (sensor, column, bound, "min" or "max")
    "laser TP >= 95 %": ("laser", "TP", 0.95, "min"),
    "laser σΔρ <= 1.5 cm": ("laser", "sd_rho_cm", 1.5, "max"),
    "laser σΔθ <= 0.5°": ("laser", "sd_theta_deg", 0.5, "max"),
    "laser truth in support >= 95 %": ("laser", "support", 0.95, "min"),
    "laser truth in core 40-95 %": ("laser", "core", (0.40, 0.95), "range"),
    "sonar TP >= 60 %": ("sonar", "TP", 0.60, "min"),
    "sonar σΔρ <= 6 cm": ("sonar", "sd_rho_cm", 6.0, "max"),
    "sonar truth in support >= 90 %": ("sonar", "support", 0.90, "min"),
}


def check_targets(res: dict) -> list[str]:
    """One line per target: met or missed, with the measured value."""
    rows = {r["sensor"]: r for r in res["rows"]}
    out = []
    for name, (sensor, col, bound, kind) in TARGETS.items():
        v = rows[sensor][col]
        ok = (v >= bound if kind == "min" else v <= bound if kind == "max"
              else bound[0] <= v <= bound[1])
        out.append(f"- {name}: {'met' if ok else 'MISSED'} ({v:.4g})")
    ok = res["scans_per_s"] >= 1000
    out.append(f"- laser extraction >= 1000 scans/s: {'met' if ok else 'MISSED'} "
               f"({res['scans_per_s']:.0f})")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bench_segments", description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1,2,3", help="tuning seeds (the defaults were tuned "
                    "on these), comma-separated")
    ap.add_argument("--holdout", default="4,5,6,7,8", help="held-out seeds, comma-separated "
                    "('' = none)")
    ap.add_argument("--duration", type=float, default=180.0, help="log length [s]")
    ap.add_argument("--world", default="office")
    ap.add_argument("--out", default=str(DOC), help="markdown file to write ('' = none)")
    args = ap.parse_args(argv)
    sim = SimConfig()
    parts = [f"# Fuzzy segment benchmark\n\nWorld `{args.world}`, {args.duration:.0f} s "
             f"per log, default `SimConfig` (laser noise {100 * sim.laser_noise:g} cm, sonar "
             f"{100 * sim.sonar_noise:g} %) and default `Config`. "
             "Produced by `python -m benchmarks.bench_segments`; definitions in its "
             "docstring: a match is within 3° and 10 cm and overlaps the wall; laser TP is "
             "the share of extractable walls (≥ `n_min` consecutive beams spanning "
             "≥ `min_length` in a noise-free scan) that a segment matches; sonar TP is the "
             "share of sonar segments that match a wall. σ and calibration are over matched "
             "segments only (errors beyond the 10 cm / 3° window are not counted).\n",
             NOTES]
    for title, seeds_s in (("Tuning seeds", args.seeds), ("Held-out seeds", args.holdout)):
        seeds = [int(s) for s in seeds_s.split(",") if s]
        if not seeds:
            continue
        res = run(seeds, args.duration, args.world)
        text = (f"## {title} {', '.join(map(str, seeds))}\n\n{table(res)}\n\n"
                + "\n".join(check_targets(res)) + "\n")
        print(text, flush=True)
        parts.append(text)
    if args.out:
        Path(args.out).write_text("\n".join(parts), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

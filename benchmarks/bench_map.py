"""Global fuzzy segment map quality (``fuzzyseg map --poses ground_truth``) on simulated logs.

For each world (office, lab) and seed: simulate 120 s, build the global map with the
ground-truth poses from laser + sonar, and compare it with the world's true walls.
Definitions (also written into ``docs/map-benchmark.md``):

* **laser hit**: a valid beam of a recorded scan whose range agrees within 0.10 m with
  the ray cast from the ground-truth laser pose against the laser-visible walls
  (material ``wall``); the hit belongs to the wall that ray met.
* **seen part** of a wall: its 5 cm bins that received ≥ 3 laser hits over the log; a wall
  **the laser saw** has a seen part of ≥ 0.5 m.
* a point of a fused segment **matches** a true wall when the orientations differ by
  ≤ 5°, the point lies ≤ 0.15 m from the wall's line and within its extent (± 0.05 m).
  A fused segment matches a wall when ≥ 0.10 m of it (sampled every 2 cm) does.
* **coverage** of a seen wall: share of its seen bins onto which a matching fused
  segment projects. **segments per wall**: fused segments matching it.
* **offsets**: per (segment, wall) match, the mean signed distance of its matching points
  from the wall (ρ) and the orientation difference (θ); rms over all matches.
* **unmatched length**: share of the total fused length whose points match no wall.
* **glass**: a glass wall "appears" when a fused segment matches it over ≥ 50 % of its
  length; reported with the segments' materials (``glass`` = only sonar supports it).

    python -m benchmarks.bench_map [--seeds 1] [--duration 120] [--worlds office,lab]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"

HIT_TOL = 0.10  # m
BIN = 0.05  # m
MIN_HITS = 3
MIN_SEEN = 0.5  # m
ANG_TOL = np.radians(5.0)
DIST_TOL = 0.15  # m
EXT_TOL = 0.05  # m
SAMPLE = 0.02  # m
MIN_MATCH = 0.10  # m
SONAR_BIN = 0.25  # m, sonar echoes are sparse (4 Hz, ~0.1 m apart along a wall per transducer)
SONAR_MIN_HITS = 2

TARGETS = {"coverage": 0.80, "per_wall": 1.5, "rho_rms": 0.03, "theta_rms_deg": 1.0,
           "unmatched": 0.10}


def laser_hits(log, world) -> np.ndarray:
    """Per true wall, the along-wall coordinates [m] of the laser hits (list of arrays)."""
    from fuzzyseg_cli.geometry import interpolate_track
    from fuzzyseg_cli.sim.sensors import cast_rays, sensor_poses

    scans = log.scans
    walls = np.flatnonzero(world.materials == "wall")
    starts, ends = world.starts[walls], world.ends[walls]
    gt = log.ground_truth
    pose, _, inside = interpolate_track(gt.stamps_ns, gt.poses, scans.stamps_ns)
    lp = sensor_poses(pose, np.asarray(scans.mount, float))
    ang = scans.angles
    r = np.asarray(scans.ranges, float)
    ok = np.isfinite(r) & (r > scans.range_min) & (r < scans.range_max) & inside[:, None]
    si, bi = np.nonzero(ok)
    origins = lp[si, :2]
    dirs = lp[si, 2] + ang[bi]
    dist, idx = cast_rays(origins, dirs, starts, ends)
    good = (idx >= 0) & (np.abs(dist - r[si, bi]) < HIT_TOL)
    pts = origins[good] + dist[good, None] * np.stack([np.cos(dirs[good]), np.sin(dirs[good])], 1)
    which = walls[idx[good]]
    out = [np.zeros(0) for _ in range(len(world))]
    for w in np.unique(which):
        d = world.ends[w] - world.starts[w]
        u = d / np.linalg.norm(d)
        out[w] = (pts[which == w] - world.starts[w]) @ u
    return out


def sonar_echoes(log, world, range_threshold: float) -> list[np.ndarray]:
    """Per true wall, the along-wall coordinates [m] of the sonar echoes it returned.

    An echo: a reading below ``range_threshold`` (the extractor's ``sonar.range_threshold``)
    whose point on the transducer's axis (ground-truth pose) lies ≤ ``DIST_TOL`` from the
    wall's line and within its extent ± ``EXT_TOL``: the points the sonar extractor gets.
    """
    from fuzzyseg_cli.geometry import interpolate_track

    son = log.sonar
    gt = log.ground_truth
    pose, _, inside = interpolate_track(gt.stamps_ns, gt.poses, son.stamps_ns)
    mt = np.asarray(son.mounts, float)[son.sensor]
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    sp = np.stack([pose[:, 0] + c * mt[:, 0] - s * mt[:, 1],
                   pose[:, 1] + s * mt[:, 0] + c * mt[:, 1], pose[:, 2] + mt[:, 2]], 1)
    r = np.asarray(son.ranges, float)
    ok = inside & np.isfinite(r) & (r < range_threshold) & (r < son.max_range)
    pts = sp[ok, :2] + r[ok, None] * np.stack([np.cos(sp[ok, 2]), np.sin(sp[ok, 2])], 1)
    out = []
    for w in range(len(world)):
        d = world.ends[w] - world.starts[w]
        ell = np.linalg.norm(d)
        u = d / ell
        rel = pts - world.starts[w]
        along, perp = rel @ u, rel @ np.array([-u[1], u[0]])
        sel = (np.abs(perp) <= DIST_TOL) & (along >= -EXT_TOL) & (along <= ell + EXT_TOL)
        out.append(along[sel])
    return out


def evaluate(m, world, hits, echoes=None) -> dict:
    """The metrics of fused map ``m`` against ``world`` (see the module docstring)."""
    W = len(world)
    wd = world.ends - world.starts
    wl = np.linalg.norm(wd, axis=1)
    wu = wd / wl[:, None]
    wn = np.stack([-wu[:, 1], wu[:, 0]], 1)
    seen_bins = []
    for w in range(W):
        nb = max(int(np.ceil(wl[w] / BIN)), 1)
        cnt = np.bincount(np.clip((hits[w] / BIN).astype(int), 0, nb - 1), minlength=nb)
        seen_bins.append(cnt >= MIN_HITS)
    seen = np.array([b.sum() * BIN >= MIN_SEEN for b in seen_bins])
    covered = [np.zeros_like(b) for b in seen_bins]
    per_wall = np.zeros(W, int)
    rho_off, th_off = [], []
    total_len = float(m.lengths.sum())
    unmatched = 0.0
    for i in range(len(m)):
        p, q = m.starts[i], m.ends[i]
        ell = float(np.linalg.norm(q - p))
        ns = max(int(np.ceil(ell / SAMPLE)), 1)
        s = (np.arange(ns) + 0.5) / ns
        pts = p + s[:, None] * (q - p)
        du = (q - p) / max(ell, 1e-9)
        ang = np.abs(np.arctan2(du[0] * wu[:, 1] - du[1] * wu[:, 0], du @ wu.T))
        ang = np.minimum(ang, np.pi - ang)  # (W,)
        rel = pts[:, None, :] - world.starts[None]  # (ns, W, 2)
        along = (rel * wu[None]).sum(2)
        perp = (rel * wn[None]).sum(2)
        ok = ((ang[None] <= ANG_TOL) & (np.abs(perp) <= DIST_TOL) & (along >= -EXT_TOL)
              & (along <= wl[None] + EXT_TOL))
        unmatched += (~ok.any(1)).sum() * ell / ns
        for w in np.flatnonzero(ok.sum(0) * ell / ns >= MIN_MATCH):
            per_wall[w] += 1
            sel = ok[:, w]
            rho_off.append(float(perp[sel, w].mean()))
            th_off.append(float(ang[w]))
            b = np.clip((along[sel, w] / BIN).astype(int), 0, len(covered[w]) - 1)
            lo, hi = b.min(), b.max()
            covered[w][lo:hi + 1] = True
    cov = np.array([(covered[w] & seen_bins[w]).sum() / max(seen_bins[w].sum(), 1)
                    for w in range(W)])
    glass = np.flatnonzero(world.materials == "glass")
    glass_cov, sonar_seen, sonar_cov = [], [], []
    for w in glass:
        glass_cov.append(covered[w].mean())
        nb = len(covered[w])
        e = np.zeros(0) if echoes is None else echoes[w]
        hit = np.bincount(np.clip((e / SONAR_BIN).astype(int), 0, nb - 1), minlength=nb)
        sb = np.repeat(hit >= SONAR_MIN_HITS, int(round(SONAR_BIN / BIN)))[:nb]  # on 5 cm bins
        sb = np.concatenate([sb, np.zeros(nb - len(sb), bool)])
        sonar_seen.append(sb.sum() * BIN)
        sonar_cov.append((covered[w] & sb).sum() / max(sb.sum(), 1))
    visible = [s >= MIN_SEEN for s in sonar_seen]
    rho_off, th_off = np.array(rho_off), np.array(th_off)
    return {
        "walls_seen": int(seen.sum()),
        "coverage": float((cov[seen] >= 0.8).mean()) if seen.any() else float("nan"),
        "mean_cov": float(cov[seen].mean()) if seen.any() else float("nan"),
        "per_wall": float(per_wall[seen].mean()) if seen.any() else float("nan"),
        "rho_rms": float(np.sqrt(np.mean(rho_off ** 2))) if len(rho_off) else float("nan"),
        "theta_rms_deg": float(np.degrees(np.sqrt(np.mean(th_off ** 2)))) if len(th_off)
        else float("nan"),
        "unmatched": unmatched / total_len if total_len else float("nan"),
        "segments": len(m),
        "glass_walls": len(glass),
        "glass_seen": int(sum(c >= 0.5 for c in glass_cov)),
        "glass_cov": [float(c) for c in glass_cov],
        "glass_sonar_seen": [float(x) for x in sonar_seen],
        "glass_sonar_cov": [float(c) for c in sonar_cov],
        "glass_visible": int(sum(visible)),
        "glass_seen_visible": int(sum(v and c >= 0.5
                                      for v, c in zip(visible, sonar_cov, strict=True))),
        "sonar_only": int((m.materials == "glass").sum()),
        "wall_cov": cov,
        "wall_seen": seen,
    }


def run(world_name: str, seed: int, duration: float, sensors=("laser", "sonar")):
    from fuzzyseg_cli.config import Config
    from fuzzyseg_cli.fusion import build_global_map
    from fuzzyseg_cli.sim.simulate import simulate
    from fuzzyseg_cli.sim.worlds import load_world

    cfg = Config()
    cfg.sim = dataclasses.replace(cfg.sim, duration=duration, seed=seed)
    world = load_world(world_name)
    log = simulate(world, cfg.sim, world_name=world_name)
    t0 = time.perf_counter()
    m = build_global_map(log, log.ground_truth, cfg, sensors)
    wall = time.perf_counter() - t0
    res = evaluate(m, world, laser_hits(log, world),
                   sonar_echoes(log, world, cfg.sonar.range_threshold))
    res.update(world=world_name, seed=seed, map_s=wall, scans=len(log.scans))
    return res, m, world


def _row(r: dict) -> str:
    return (f"| {r['world']} | {r['seed']} | {r['walls_seen']} | {r['coverage']:.0%} "
            f"({r['mean_cov']:.0%}) | {r['per_wall']:.2f} | {100 * r['rho_rms']:.1f} | "
            f"{r['theta_rms_deg']:.2f} | {r['unmatched']:.1%} | {r['segments']} | "
            f"{r['glass_seen']}/{r['glass_walls']} ({r['sonar_only']}) | "
            f"{r['glass_seen_visible']}/{r['glass_visible']} | {r['map_s']:.1f} |")


HEADER = ("| world | seed | walls seen | ≥ 80 % covered (mean cover) | fused segs / wall | "
          "ρ rms [cm] | θ rms [°] | unmatched length | segments | glass seen (sonar-only segs)"
          " | sonar-visible glass seen | map time [s] |\n"
          "|---|---|---|---|---|---|---|---|---|---|---|---|")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bench_map", description=__doc__.split("\n")[0])
    ap.add_argument("--worlds", default="office,lab")
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--duration", type=float, default=120.0)
    ap.add_argument("--no-docs", action="store_true", help="print only, write nothing")
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    from fuzzyseg_cli.io.atomic import write_text_atomic
    from fuzzyseg_cli.report.mapplot import plot_segment_map

    rows = []
    for world in args.worlds.split(","):
        for seed in (int(s) for s in args.seeds.split(",")):
            r, m, ref = run(world, seed, args.duration)
            rows.append(r)
            if not args.no_docs and seed == int(args.seeds.split(",")[0]):
                plot_segment_map(m, DOCS / f"map-{world}.png", reference=ref,
                                 title=f"{world}, seed {seed}, {args.duration:.0f} s, "
                                       "ground-truth poses, laser + sonar")
    table = HEADER + "\n" + "\n".join(_row(r) for r in rows)
    print(table)
    ok = all(r["coverage"] >= TARGETS["coverage"] and r["per_wall"] <= TARGETS["per_wall"]
             and r["rho_rms"] <= TARGETS["rho_rms"]
             and r["theta_rms_deg"] <= TARGETS["theta_rms_deg"]
             and r["unmatched"] <= TARGETS["unmatched"] for r in rows)
    print("targets met" if ok else "targets NOT met")
    if not args.no_docs:
        doc = (DOC_HEAD.format(duration=args.duration, seeds=args.seeds) + table + "\n\n"
               + DOC_TAIL + "\n".join(
                   f"* {r['world']} seed {r['seed']}: glass walls "
                   + "; ".join(f"{c:.0%} of the length covered, sonar echoes on {e:.2f} m "
                               f"({sc:.0%} of it covered)" for c, e, sc in
                               zip(r['glass_cov'], r['glass_sonar_seen'], r['glass_sonar_cov'],
                                   strict=True))
                   for r in rows) + "\n")
        write_text_atomic(DOCS / "map-benchmark.md", doc)
        print(f"wrote {DOCS / 'map-benchmark.md'}")
    return 0 if ok else 1


DOC_HEAD = """# Global fuzzy segment map — benchmark

`python -m benchmarks.bench_map --seeds {seeds} --duration {duration:.0f}` simulates each
world ({duration:.0f} s, default robot and sensors), builds the map as
`fuzzyseg map LOG --poses ground_truth` does (laser + sonar, `build_global_map` with the
default `[fusion]` parameters) and compares it with the world's true walls.

Targets: walls the laser saw that are ≥ 80 % covered ≥ 80 %; fused segments per wall
≤ 1.5; offsets ρ rms ≤ 3 cm and θ rms ≤ 1°; fused length matching no wall ≤ 10 %.

## Definitions

* **laser hit**: a valid beam of a recorded scan whose range agrees within 0.10 m with the
  ray cast from the ground-truth laser pose against the laser-visible walls (material
  `wall`); the hit belongs to the wall that ray met.
* **seen part** of a wall: its 5 cm bins with ≥ 3 laser hits over the log. A wall **the
  laser saw** has a seen part of ≥ 0.5 m (column "walls seen").
* A point of a fused segment **matches** a true wall (any material) when their
  orientations differ by ≤ 5°, the point is ≤ 0.15 m from the wall's line and within its
  extent ± 0.05 m. A fused segment matches a wall when ≥ 0.10 m of it (sampled every 2 cm)
  does.
* **coverage** of a seen wall: the share of its seen bins onto which a matching fused
  segment projects (between the extreme matching points). "≥ 80 % covered" is the share of
  seen walls with coverage ≥ 80 %; the mean coverage is in brackets.
* **fused segs / wall**: fused segments matching a seen wall, averaged over seen walls
  (1 = one segment per wall; collinear walls in the world, e.g. a cupboard standing
  against a wall, share segments).
* **ρ rms / θ rms**: per (segment, wall) match, the mean signed distance of the matching
  points from the wall's line and the orientation difference; rms over all matches.
* **unmatched length**: the share of the total fused length whose points match no wall.
* **glass seen**: glass walls matched over ≥ 50 % of their length; in brackets the number
  of sonar-only (`glass`) segments in the map.
* **sonar-visible glass seen** (added with the sonar layer): a glass wall is sonar-visible
  when ≥ 0.5 m of it lies in 25 cm bins holding ≥ 2 sonar echoes (readings below
  `sonar.range_threshold` = 3 m whose point on the transducer axis, ground-truth pose, is
  ≤ 0.15 m from the pane and within its extent ± 0.05 m): the sonar only returns from a
  pane it faces within ~8° and 3 m. Counted: sonar-visible panes whose echoed part is
  ≥ 50 % covered by matching fused segments. The column before keeps the old definition.

## Results

"""

DOC_TAIL = """Plots: `docs/map-office.png`, `docs/map-lab.png` (blue: laser-backed `wall` segments,
orange: sonar-only `glass` segments; the band is the ρ support, the darker band its core;
grey: the true map).

## What the fusion does beyond the paper's eq. 11-12 (and why)

* **Laser dominates sonar** (`fusion.laser_dominates = true`): a laser-backed segment fused
  with a sonar-only one keeps the laser part's line, `tρ` and endpoints; the sonar part only
  adds its `k`. The 25° sonar cone smears a wall's ends by about `r·tan(12.5°)` and its `tρ`
  is ~10× wider: with the plain k-weighted rule the sonar arcs lengthened laser walls past
  box corners (unmatched length 12 % → 3 % on office seed 1) and, through widened `tρ`,
  chained parallel faces 20 cm apart (ρ rms 2.3 cm → 0.4 cm; both measured with the
  laser extractor of the time, `laser.n_min = 6`). Sonar-only segments still
  fuse by the paper's rule, which is how glass walls appear.
* **Sonar layer for glass** (`fusion.global_sonar_layer`, `global_sonar_margin = 0.3` m): the
  panes in both worlds continue a laser wall on the same line (office y = 3.8 m, x = 10 m;
  lab y = 14 m), so in the joint fusion the laser wall absorbed the pane's sonar segments
  and, the laser dominating, dropped their extent (office y = 3.8 m: 84-118 sonar
  extractions on the pane, none left in the map). Sonar-only segments are now also fused
  among themselves; the map's `glass` segments are what of them no collinear laser wall
  (grown 0.3 m at its ends for the cone's smear) covers. Office pane y = 3.8 m: 0-74 % → 84 %
  covered, every seed.
* **Map extraction with `laser.n_min = 6`** (`fusion.global_laser_n_min`): lab seed 2 missed
  five box faces 0.5-0.7 m wide that the laser saw only from 4-7 m, with 4-9 points a scan
  (1° beams) against `n_min = 10`. 6 recovers three (coverage 78 % → 91 %); two 0.5 m faces
  never had more than 5 points in one scan and stay unmapped. The localizer keeps 10.
* **Sparse segments are not fused in** (`fusion.max_spacing = 0.5` m): a segment whose
  readings average more than 0.5 m apart (a grazing laser view joining far points) says
  little about its extent.
* **Widening** of `tρ` by the disagreement is `2·w1·w2·d` (`w = k / (k1 + k2)`, `d` the
  distance between the lines at the ends of their overlap): each part's set re-centred on
  the fused line and widened just enough to cover its own line again. A plain `gain·d`
  piles up over hundreds of fusions with a capped `k` (the bands grew to ±0.4 m).

## Known residue

Most of the remaining unmatched length is laser segments bridging door openings along a
wall (e.g. office y = 5.6 m, lab diagonal bench): beams through the door return nothing
(or beyond range), the invalid beams are dropped, and the breakpoint test compares the
two door-side points with an angular step of several beams, so the threshold
`r·sin Δφ / sin(λ − Δφ)` grows to ~r and lets a 1.2 m gap through. That is the laser
extractor's (`segments/laser.py`); fusion keeps the extent it is given.

"""


if __name__ == "__main__":
    sys.exit(main())

"""Maps of many distinct segments: ``fuzzyseg localize`` on the office log with the office
world plus N short clutter segments spread over the floor (issue: 100 000 segments within
60 s and within 10× of 1 000).

The clutter is random (seed 0): midpoints uniform over the office's box, directions
uniform, lengths uniform in ``--length`` (default 0.02-0.10 m), material ``wall`` (the
laser and the sonar see it and are blocked by it: the costliest kind). No piece is
collinear with another, so ``LineMap.merged()`` leaves them all. The log is the office,
180 s, seed 0, simulated without the clutter. Each run is a process of its own
(``os.wait4``: CPU user + sys, wall, max RSS), warm numba cache, with the band-index
cache off (``--no-cache`` is not used: ``FUZZYSEG_CACHE_MAX_MB`` stays, the map is new per
N, so the first run builds; ``--twice`` runs again to show the cached second run).

    python -m benchmarks.bench_segments_scale [--counts 1000,100000] [--work DIR] [--twice]
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from benchmarks.bench_peer import fuzzyseg_bin, run_measured


def clutter_map(n: int, path: Path, seed: int = 0, length: tuple[float, float] = (0.02, 0.10),
                base: str = "office") -> Path:
    """The ``base`` world plus ``n`` random short segments inside its box, as JSON."""
    from fuzzyseg_cli.sim.worlds import load_world

    m = load_world(base)
    pts = np.concatenate([m.starts, m.ends])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    rng = np.random.default_rng(seed)
    mid = rng.uniform(lo + 0.05, hi - 0.05, (n, 2))
    ang = rng.uniform(0.0, math.pi, n)
    half = 0.5 * rng.uniform(length[0], length[1], n)[:, None]
    d = np.stack([np.cos(ang), np.sin(ang)], axis=1) * half
    segs = [{"start": [float(s[0]), float(s[1])], "end": [float(e[0]), float(e[1])],
             "material": str(mat)} for s, e, mat in zip(m.starts, m.ends, m.materials,
                                                         strict=True)]
    segs += [{"start": [float(a), float(b)], "end": [float(c), float(e)], "material": "wall"}
             for (a, b), (c, e) in zip(mid - d, mid + d, strict=True)]
    path.write_text(json.dumps({"format": "fuzzyseg.line_map/1", "frame_id": "map",
                                "segments": segs}))
    return path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--counts", default="1000,100000")
    p.add_argument("--work", default=None)
    p.add_argument("--duration", type=float, default=180.0)
    p.add_argument("--twice", action="store_true", help="run each map a second time (cached)")
    a = p.parse_args(argv)
    work = Path(a.work or tempfile.mkdtemp(prefix="bench-segscale-"))
    work.mkdir(parents=True, exist_ok=True)
    log = work / f"office{a.duration:g}.mcap"
    if not log.exists():
        subprocess.run([fuzzyseg_bin(), "simulate", "--world", "office", "--duration",
                        str(a.duration), "--seed", "0", "--out", str(log), "--quiet"],
                       check=True)
    rows = []
    for n in (int(x) for x in a.counts.split(",")):
        mp = clutter_map(n, work / f"clutter-{n}.json")
        for run in range(2 if a.twice else 1):
            use = run_measured([fuzzyseg_bin(), "localize", str(log), "--map", str(mp),
                                "--out", str(work / f"clutter-{n}.localized.mcap"), "--quiet"])
            rows.append((n, run, use))
            print(f"{n} clutter segments (+ the office's), run {run + 1}: exit {use.status}, "
                  f"CPU {use.cpu_s:.1f} s, wall {use.wall_s:.1f} s, max RSS {use.rss_mb:.0f} MB",
                  flush=True)
    first = {n: u.cpu_s for n, r, u in rows if r == 0}
    if len(first) >= 2:
        ns = sorted(first)
        print(f"CPU ratio {ns[-1]} / {ns[0]}: {first[ns[-1]] / first[ns[0]]:.1f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

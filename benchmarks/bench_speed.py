"""Speed and memory of ``fuzzyseg localize``: per-cycle cost, real-time factor, max RSS.

For each case a simulated log is made (``fuzzyseg simulate``, seed 1) and localized by the
whole command (``fuzzyseg localize``, default outputs, warm cache), in a process of its own
measured with ``os.wait4`` (CPU user + sys, max RSS). The per-cycle CPU of the global
phase (cycles before the first converged one) and of tracking (from it on) is the run's
own record (``fuzzyseg.run`` metadata, docs/formats.md "Localization results").

Cases (``--cases``):

* ``office``, ``corridor``: 180 s logs, laser + sonar;
* ``corridor-5min``, ``corridor-20min``: the memory target (a 20-minute log's max RSS
  within 50 MB of a 5-minute log's);
* ``bigfloor``: ``--tiles`` × ``--tiles`` copies of the office (12.5 × 9.1 m each; 8 gives
  100 × 73 m), ``--bigfloor-duration`` s (default 60; the issue's 1 hour is extrapolated
  from the measured cycles, and said so).

    python -m benchmarks.bench_speed [--cases office,corridor,corridor-5min,corridor-20min]
                                     [--work DIR] [--out docs/speed-benchmark.md]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.bench_peer import fuzzyseg_bin, run_measured
from fuzzyseg_cli.io.atomic import write_text_atomic

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "speed-benchmark.md"
CASES = {"office": ("office", 180.0), "corridor": ("corridor", 180.0),
         "corridor-5min": ("corridor", 300.0), "corridor-20min": ("corridor", 1200.0),
         "bigfloor": ("bigfloor", None)}


def tiled_world(tiles: int, path: Path, base: str = "office") -> Path:
    """``tiles`` × ``tiles`` copies of a shipped world side by side, as a line-map JSON."""
    from fuzzyseg_cli.sim.worlds import load_world

    m = load_world(base)
    pts = [*m.starts, *m.ends]
    w = max(p[0] for p in pts) - min(p[0] for p in pts)
    h = max(p[1] for p in pts) - min(p[1] for p in pts)
    segs = []
    for i in range(tiles):
        for j in range(tiles):
            for s, e, mat in zip(m.starts, m.ends, m.materials, strict=True):
                segs.append({"start": [float(s[0] + i * w), float(s[1] + j * h)],
                             "end": [float(e[0] + i * w), float(e[1] + j * h)],
                             "material": str(mat)})
    path.write_text(json.dumps({"format": "fuzzyseg.line_map/1", "frame_id": "map",
                                "segments": segs}))
    return path


def run_case(name: str, work: Path, tiles: int, big_duration: float) -> dict:
    world, duration = CASES[name]
    if name == "bigfloor":
        world = str(tiled_world(tiles, work / f"bigfloor-{tiles}.json"))
        duration = big_duration
    log = work / f"{name}.mcap"
    if not log.exists():
        subprocess.run([fuzzyseg_bin(), "simulate", "--world", world, "--duration",
                        str(duration), "--seed", "1", "--out", str(log), "--quiet"], check=True)
    out = work / f"{name}.localized.mcap"
    use = run_measured([fuzzyseg_bin(), "localize", str(log), "--out", str(out), "--quiet"])
    from fuzzyseg_cli.io.results import read_results

    info = read_results(out).run_info
    return {"case": name, "log_s": duration, "cycles": info.cycles, "cpu_s": use.cpu_s,
            "wall_s": use.wall_s, "rss_mb": use.rss_mb, "status": use.status,
            "ms_global": info.ms_per_cycle_global, "ms_tracking": info.ms_per_cycle_tracking,
            "loop_cpu_s": info.cpu_s, "realtime": duration / use.cpu_s if use.cpu_s else math.nan}


def _f(v: float | None, fmt: str = ".2f") -> str:
    return "—" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, fmt)


def table(rows: list[dict]) -> str:
    lines = ["| case | log [s] | cycles | whole command CPU [s] | wall [s] | real-time factor "
             "(log / CPU) | max RSS [MB] | global phase [ms/cycle] | tracking [ms/cycle] |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['case']} | {r['log_s']:.0f} | {r['cycles']} | {_f(r['cpu_s'])} | "
                     f"{_f(r['wall_s'])} | {_f(r['realtime'], '.0f')} | {_f(r['rss_mb'], '.0f')} | "
                     f"{_f(r['ms_global'])} | {_f(r['ms_tracking'])} |")
    return "\n".join(lines) + "\n"


BIG_FLOOR_HEADING = "## A big floor"


def _kept_section(doc: Path, heading: str) -> str:
    """The section ``heading`` of the existing ``doc`` (to its end or the next ``## ``), or
    ``""``."""
    try:
        text = doc.read_text()
    except OSError:
        return ""
    start = text.find(f"\n{heading}\n")
    if start < 0:
        return ""
    end = text.find("\n## ", start + 1)
    return text[start + 1:end if end >= 0 else len(text)].rstrip() + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="bench_speed", description=__doc__.split("\n")[0])
    p.add_argument("--cases", default="office,corridor,corridor-5min,corridor-20min")
    p.add_argument("--work", default=None)
    p.add_argument("--out", default=str(DOC))
    p.add_argument("--tiles", type=int, default=8)
    p.add_argument("--bigfloor-duration", type=float, default=60.0)
    args = p.parse_args(argv)
    tmp = tempfile.TemporaryDirectory(prefix="fuzzyseg-speed-")
    work = Path(args.work) if args.work else Path(tmp.name)
    work.mkdir(parents=True, exist_ok=True)
    rows = []
    for name in [c.strip() for c in args.cases.split(",") if c.strip()]:
        r = run_case(name, work, args.tiles, args.bigfloor_duration)
        rows.append(r)
        print(json.dumps(r), flush=True)
    text = table(rows)
    print(text)
    doc = ["# Speed and memory of `fuzzyseg localize`\n",
           f"Written by `python -m benchmarks.bench_speed {' '.join(argv or sys.argv[1:])}` on "
           f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; {os.cpu_count()} cores, "
           f"load average {os.getloadavg()[1]:.1f} over the last 5 minutes when it ended (above "
           "about 1, other jobs were running and absolute timings are disturbed). Simulated "
           "logs, seed 1, laser + sonar, default "
           "outputs, warm cache; CPU and max RSS of the whole process (`os.wait4`); per-cycle "
           "figures from the run's own record.\n", text]
    names = {r["case"] for r in rows}
    kept = _kept_section(Path(args.out), BIG_FLOOR_HEADING) if "bigfloor" not in names else ""
    if kept:  # a run without the big floor keeps the last one's section, which says its date
        doc.append(kept)
    write_text_atomic(Path(args.out), "\n".join(doc))
    print(f"wrote {args.out}")
    tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())

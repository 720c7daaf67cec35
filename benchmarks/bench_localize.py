"""Global localization benchmark: office, corridor, lab × 3 seeds × (laser+sonar, laser).

Simulates each log (``fuzzyseg_cli.sim``), localizes it from total ignorance on one core,
and scores it with ``fuzzyseg_cli.report.metrics.run_metrics`` — docs/formats.md's counting:
every cycle from the first converged one to the end. Prints one row per run (convergence
time, position and heading errors, box containment, ms per cycle in the global phase and
in tracking, CPU seconds and the real-time factor) and writes ``docs/localize-benchmark.md``
with the issue's targets checked.

    python -m benchmarks.bench_localize [--worlds office,corridor] [--seeds 0,1,2] [--jobs 2]

``office`` and ``corridor`` are the paper's experiments (and where defaults were tuned, on
seeds 0-2); ``lab`` is a world no parameter was tuned on.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

DURATIONS = {"office": 180.0, "corridor": 300.0, "lab": 240.0}
# issue targets: (converged within s, position max, position mean, heading max, heading mean)
TARGETS = {"office": (30.0, 0.30, 0.10, 17.0, 5.0), "corridor": (60.0, 0.65, 0.25, 16.0, 7.0)}
DOC = Path(__file__).resolve().parents[1] / "docs" / "localize-benchmark.md"


def run_case(world: str, seed: int, sensors: str, duration: float) -> dict:
    """One simulated run, scored; returns the metrics record plus timing fields."""
    from fuzzyseg_cli.config import Config
    from fuzzyseg_cli.localize import localize
    from fuzzyseg_cli.report.metrics import run_metrics
    from fuzzyseg_cli.sim.simulate import simulate
    from fuzzyseg_cli.sim.worlds import load_world

    cfg = Config()
    cfg.sim = dataclasses.replace(cfg.sim, duration=duration, seed=seed)
    log = simulate(load_world(world), cfg.sim, world_name=world)
    run = localize(log, log.line_map, cfg, tuple(sensors.split(",")))
    run.name = f"{world}-seed{seed}-{sensors.replace(',', '+')}"
    rec = run_metrics(run)
    rec.update(world=world, seed=seed, sensors=sensors,
               ms_global=run.run_info.ms_per_cycle_global,
               ms_tracking=run.run_info.ms_per_cycle_tracking,
               outliers=run.run_info.outliers)
    return rec


def _f(v: float | None, digits: int = 2) -> str:
    return "—" if v is None or v != v else f"{v:.{digits}f}"


def row(r: dict) -> str:
    pe, he = r["position_error_m"], r["heading_error_deg"]
    box = r["box_containment"]
    return (f"| {r['world']} | {r['seed']} | {r['sensors']} | {_f(r['convergence_time_s'], 1)} | "
            f"{_f(pe['max'])} | {_f(pe['mean'], 3)} | {_f(he['max'], 1)} | {_f(he['mean'], 2)} | "
            f"{_f(None if box is None else 100 * box, 1)} | {_f(r['ms_global'], 1)} | "
            f"{_f(r['ms_tracking'], 2)} | {_f(r['cpu_s'], 1)} | {_f(r['realtime_factor'], 0)} |")


HEADER = ("| world | seed | sensors | converged at [s] | pos max [m] | pos mean [m] | "
          "head max [°] | head mean [°] | box holds truth [%] | ms/cycle global | "
          "ms/cycle tracking | CPU [s] | real-time × |\n" + "|---" * 13 + "|")


def check(r: dict) -> list[str]:
    """The issue's targets this run misses (empty when it meets them all)."""
    if r["world"] not in TARGETS:
        return []
    tc, pmax, pmean, hmax, hmean = TARGETS[r["world"]]
    pe, he = r["position_error_m"], r["heading_error_deg"]
    if not r["converged"]:
        return ["never converged"]
    misses = []
    for name, value, limit in (("convergence time", r["convergence_time_s"], tc),
                               ("position max", pe["max"], pmax),
                               ("position mean", pe["mean"], pmean),
                               ("heading max", he["max"], hmax),
                               ("heading mean", he["mean"], hmean)):
        if value is None or value > limit:
            misses.append(f"{name} {_f(value)} > {limit}")
    if r["box_containment"] is None or r["box_containment"] < 0.95:
        misses.append(f"box containment {_f(r['box_containment'], 3)} < 0.95")
    return misses


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worlds", default="office,corridor,lab")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--sensors", default="laser,sonar;laser", help="';'-separated sensor sets")
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1),
                    help="runs in parallel (each run is single-threaded)")
    ap.add_argument("--out", default=str(DOC), help="markdown file ('' = none)")
    args = ap.parse_args(argv)
    cases = [(w, int(s), sens, DURATIONS.get(w, 180.0)) for w in args.worlds.split(",")
             for s in args.seeds.split(",") for sens in args.sensors.split(";")]
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        results = list(pool.map(run_case, *zip(*cases, strict=True)))
    lines = [HEADER] + [row(r) for r in results]
    print("\n".join(lines))
    notes = []
    for r in results:
        for miss in check(r):
            notes.append(f"- {r['world']} seed {r['seed']} {r['sensors']}: {miss}")
    print("\n".join(notes) or "every target met")
    if args.out:
        from fuzzyseg_cli.io.atomic import write_text_atomic
        text = ["# Localization benchmark", "",
                "Generated by `make bench` (`python -m benchmarks.bench_localize`). Simulated "
                "logs (office 180 s, corridor 300 s, lab 240 s), global localization from a "
                "uniform belief, 10 cm cells, default parameters. Errors per docs/formats.md: "
                "every cycle from the first converged one to the end. CPU time is the "
                "localization loop on one core, including building the visibility index; "
                "the real-time factor is log duration / CPU time.", "",
                *lines, "", "## Targets missed", "", *(notes or ["none"])]
        write_text_atomic(args.out, "\n".join(text) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Global localization benchmark: office, corridor, lab × 3 seeds × (laser+sonar, laser).

Simulates each log (``fuzzyseg_cli.sim``), localizes it from total ignorance, and prints per
run: convergence time, position / heading errors from the first converged cycle to the end,
box containment, ms per cycle (global phase, tracking), real-time factor. Writes
``docs/localize-benchmark.md``. Usage: ``python -m benchmarks.bench_localize [--quick]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path

import numpy as np

from fuzzyseg_cli.config import Config
from fuzzyseg_cli.localize import localize
from fuzzyseg_cli.sim.simulate import simulate
from fuzzyseg_cli.sim.worlds import load_world

DURATIONS = {"office": 180.0, "corridor": 300.0, "lab": 240.0}


def errors(run, log) -> dict:  # noqa: ANN001
    """Errors against linearly interpolated ground truth, from the first converged cycle."""
    e, gt = run.estimates, log.ground_truth
    t = (e.stamps_ns - gt.stamps_ns[0]).astype(float)
    tg = (gt.stamps_ns - gt.stamps_ns[0]).astype(float)
    gx, gy = np.interp(t, tg, gt.poses[:, 0]), np.interp(t, tg, gt.poses[:, 1])
    gth = np.interp(t, tg, np.unwrap(gt.poses[:, 2]))
    pe = np.hypot(e.poses[:, 0] - gx, e.poses[:, 1] - gy)
    he = np.degrees(np.abs((e.poses[:, 2] - gth + math.pi) % (2 * math.pi) - math.pi))
    inbox = ((gx >= e.box_x[:, 0]) & (gx <= e.box_x[:, 1]) & (gy >= e.box_y[:, 0])
             & (gy <= e.box_y[:, 1])
             & ((gth - e.box_theta[:, 0]) % (2 * math.pi)
                <= (e.box_theta[:, 1] - e.box_theta[:, 0]) + 1e-9))
    out = {"cpu_s": float(run.run_info["cpu_s"]),
           "duration_s": (log.end_ns - log.start_ns) * 1e-9,
           "ms_global": float(run.run_info["ms_per_cycle_global"]),
           "ms_tracking": float(run.run_info["ms_per_cycle_tracking"])}
    out["rtf"] = out["duration_s"] / out["cpu_s"]
    if not e.converged.any():
        return out | {"conv_s": None}
    f = int(np.argmax(e.converged))
    return out | {"conv_s": (e.stamps_ns[f] - log.start_ns) * 1e-9,
                  "pos_max": pe[f:].max(), "pos_mean": pe[f:].mean(),
                  "head_max": he[f:].max(), "head_mean": he[f:].mean(),
                  "box": inbox[f:].mean(), "conv_frac": e.converged[f:].mean()}


def _fmt(r: dict) -> str:
    if r.get("conv_s") is None:
        return "| never converged | | | | | | |" + \
            f" {r['ms_global']:.1f} | {r['ms_tracking']:.1f} | {r['rtf']:.0f}× |"
    return (f"| {r['conv_s']:.1f} | {r['pos_max']:.2f} | {r['pos_mean']:.3f} | "
            f"{r['head_max']:.1f} | {r['head_mean']:.1f} | {r['box']:.3f} | {r['conv_frac']:.2f} |"
            f" {r['ms_global']:.1f} | {r['ms_tracking']:.1f} | {r['rtf']:.0f}× |")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--worlds", default="office,corridor,lab")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--quick", action="store_true", help="60 s logs instead of the full length")
    ap.add_argument("--out", default="docs/localize-benchmark.md")
    args = ap.parse_args(argv)
    config = Config()
    lines = ["# Global localization benchmark (`benchmarks/bench_localize.py`)", "",
             "Simulated logs, uniform initial belief, one core. Errors from the first converged "
             "cycle to the end; conv frac = share of those cycles flagged converged.", "",
             "| world | seed | sensors | conv [s] | pos max [m] | pos mean [m] | head max [°] |"
             " head mean [°] | box | conv frac | ms/cycle global | ms/cycle tracking | RTF |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for world_name in args.worlds.split(","):
        world = load_world(world_name)
        dur = 60.0 if args.quick else DURATIONS.get(world_name, 180.0)
        for seed in (int(s) for s in args.seeds.split(",")):
            log = simulate(world, dataclasses.replace(config.sim, duration=dur, seed=seed),
                           world_name=world_name)
            for sensors in (("laser", "sonar"), ("laser",)):
                run = localize(log, world, config, sensors)
                row = f"| {world_name} | {seed} | {'+'.join(sensors)} " + _fmt(errors(run, log))
                print(row, flush=True)
                lines.append(row)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

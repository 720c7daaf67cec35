"""Faults in the data (issue #17): a 10 s laser dropout and a 30 s kidnapping in the office.

    python -m benchmarks.bench_faults            # seeds 0-2, 90 s logs (~1 min)

Per run: converged share, cycles converged more than 0.3 m off, the peak error during the
gap and the time from the laser's return to the first converged cycle within 0.3 m.
The kidnapping: sensors off and wheels still for 30 s while the robot is carried.
"""

from __future__ import annotations

import copy
import sys

import numpy as np

from fuzzyseg_cli.config import Config
from fuzzyseg_cli.geometry import interpolate_track
from fuzzyseg_cli.localize import localize
from fuzzyseg_cli.sim.faults import drop_sensors, kidnap
from fuzzyseg_cli.sim.simulate import simulate
from fuzzyseg_cli.sim.worlds import load_world


def measure(log, gap: tuple[float, float] | None) -> dict:
    run = localize(log, log.line_map, Config())
    est = run.estimates
    gt, _, _ = interpolate_track(log.ground_truth.stamps_ns, log.ground_truth.poses,
                                 est.stamps_ns)
    err = np.hypot(*(est.poses[:, :2] - gt[:, :2]).T)
    t = (est.stamps_ns - log.start_ns) / 1e9
    c = est.converged
    out = {"cycles": len(est), "converged_share": round(float(c.mean()), 3),
           "converged_over_0.3m": int((c & (err > 0.3)).sum()),
           "nan_poses": int((~np.isfinite(est.poses)).any(axis=1).sum())}
    if gap is not None:
        inside = (t >= gap[0]) & (t < gap[1])
        good = (t >= gap[1]) & c & (err < 0.3)
        out.update(gap_cycles=int(inside.sum()), gap_converged=int((inside & c).sum()),
                   peak_error_in_gap_m=round(float(err[inside].max()), 3),
                   relocalized_after_s=round(float(t[good][0] - gap[1]), 1) if good.any()
                   else None)
    return out


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    seeds = [int(a) for a in argv] or [0, 1, 2]
    for seed in seeds:
        cfg = Config().sim
        cfg.duration, cfg.seed = 90.0, seed
        base = simulate(load_world("office"), cfg, world_name="office")
        print(f"seed {seed} clean:    {measure(copy.deepcopy(base), None)}", flush=True)
        log = copy.deepcopy(base)
        drop_sensors(log, 40.0, 50.0)
        print(f"seed {seed} dropout:  {measure(log, (40.0, 50.0))}", flush=True)
        log = copy.deepcopy(base)
        kidnap(log, 40.0, 70.0)
        print(f"seed {seed} kidnap:   {measure(log, (40.0, 70.0))}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

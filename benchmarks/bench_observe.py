"""Cost of the sensor model (``grid/observe.py``): ms per cycle in ``Observer.model``, split
into the global phase (cycles before the first converged one) and tracking (from it on),
and the band index build (time and peak RSS).

Runs the localizer in this process on a simulated log (made with ``fuzzyseg simulate``
when absent, seed 1) and times every ``Observer.model`` call with ``time.process_time``.
The band index is built without the disk cache so its cost is counted, separately;
numba's cache is the CLI's (warm after ``make install``).

    python -m benchmarks.bench_observe [--cases office,corridor] [--sensors laser,sonar]
                                       [--duration 180] [--work DIR] [--belief paper]
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.bench_peer import fuzzyseg_bin


def measure(log_path: Path, world: str | None, sensors: tuple[str, ...],
            sets: list[str]) -> dict:
    """Localize ``log_path`` in-process; observe's CPU per cycle and the band build."""
    from fuzzyseg_cli.io import cache

    cache.configure(True)  # numba's cache as the CLI uses it (warm) ...
    cache._enabled = False  # ... but no band-index cache: its build is measured
    from fuzzyseg_cli.grid import observe as obs_mod
    from fuzzyseg_cli.io.configfile import load_config
    from fuzzyseg_cli.io.logs import read_log
    from fuzzyseg_cli.localize import Localizer
    from fuzzyseg_cli.mapping import load_map
    from fuzzyseg_cli.sim.worlds import load_world

    log = read_log(log_path)
    line_map = load_map(world) if world and world.endswith(".json") else load_world(
        world or log.metadata.get("fuzzyseg.sim", {}).get("world", "office"))
    config = load_config(None, sets)
    spent = [0.0]
    built = [0.0]
    model, build = obs_mod.Observer.model, obs_mod.build_band_index

    def timed_model(self, *a, **k):  # noqa: ANN001, ANN202
        t = time.process_time()
        out = model(self, *a, **k)
        spent[0] += time.process_time() - t
        return out

    def timed_build(*a, **k):  # noqa: ANN002, ANN003, ANN202
        t = time.process_time()
        out = build(*a, **k)
        built[0] += time.process_time() - t
        return out

    obs_mod.Observer.model = timed_model
    obs_mod.build_band_index = timed_build
    import fuzzyseg_cli.grid.bandcache as bc
    bc.build_band_index = timed_build
    try:
        loc = Localizer(line_map, config, log.scans if "laser" in sensors else None,
                        log.sonar if "sonar" in sensors else None)
        loc.observer.band("laser" if "laser" in sensors else "sonar")
        if "sonar" in sensors and "laser" in sensors:
            loc.observer.band("sonar")
        band_s = built[0]
        rss_band = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        from fuzzyseg_cli.localize import readings
        n, cycles = readings(log, "laser" in sensors, "sonar" in sensors,
                             config.grid.cycle_rate)
        per = np.zeros(n)
        conv = np.zeros(n, bool)
        t0 = time.process_time()
        for i, r in enumerate(cycles):
            before = spent[0]
            conv[i] = loc.step(r).converged
            per[i] = spent[0] - before
        loop = time.process_time() - t0
    finally:
        obs_mod.Observer.model = model
        obs_mod.build_band_index = build
        bc.build_band_index = build
    first = int(np.argmax(conv)) if conv.any() else n
    return {"cycles": n, "first": first, "band_s": band_s, "rss_band_mb": rss_band,
            "ms_global": 1e3 * per[:first].mean() if first else float("nan"),
            "ms_tracking": 1e3 * per[first:].mean() if first < n else float("nan"),
            "observe_s": float(per.sum()), "loop_s": loop,
            "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--cases", default="office,corridor")
    p.add_argument("--sensors", default="laser,sonar")
    p.add_argument("--duration", type=float, default=180.0)
    p.add_argument("--map", default=None, help="a line-map JSON instead of the world's")
    p.add_argument("--log", default=None, help="a log instead of a simulated one")
    p.add_argument("--work", default=None)
    p.add_argument("--set", action="append", default=[], dest="sets")
    a = p.parse_args(argv)
    work = Path(a.work or tempfile.mkdtemp(prefix="bench-observe-"))
    work.mkdir(parents=True, exist_ok=True)
    sensors = tuple(a.sensors.split(","))
    for case in a.cases.split(","):
        log = Path(a.log) if a.log else work / f"{case}-{a.duration:g}.mcap"
        if not log.exists():
            subprocess.run([fuzzyseg_bin(), "simulate", "--world", case, "--duration",
                            str(a.duration), "--seed", "1", "--out", str(log), "--quiet"],
                           check=True)
        r = measure(log, a.map or case, sensors, a.sets)
        print(f"{case} {'+'.join(sensors)}: {r['cycles']} cycles, converged at {r['first']}; "
              f"observe global {r['ms_global']:.3f} ms/cycle, tracking "
              f"{r['ms_tracking']:.3f} ms/cycle ({r['observe_s']:.2f} s of a "
              f"{r['loop_s']:.2f} s loop); band build {r['band_s']:.2f} s "
              f"(RSS after {r['rss_band_mb']:.0f} MB); max RSS {r['rss_mb']:.0f} MB",
              flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

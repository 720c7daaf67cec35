"""Throughput of many logs: serial, --jobs 1/2 and a 1- and 2-worker Dask cluster (issue #16).

``python -m benchmarks.bench_scale [--logs 8] [--duration 180] [--long 600]`` simulates
``--logs`` office logs (seeds 100…) and one ``--long`` s log, localizes the fleet five ways
through :func:`fuzzyseg_cli.batch.run_jobs` (serial in this process, a process pool of 1
and of 2 workers, a Dask ``LocalCluster`` of 1 and of 2 single-threaded workers on
127.0.0.1), checks that every way gives the same results (messages and non-timing
metadata), and writes ``docs/scale-benchmark.md``. The long log's serial cost is the
per-log cost of the 1,000-log estimate in docs/scale.md.

Wall times are of the whole batch (pool start-up included; the Dask cluster is started
before the clock, as a user's cluster would be). The per-log overhead of a path is its
wall time on one worker minus the time its jobs took inside the worker, divided by the
number of logs: what the path adds around the work (scheduling, moving the job and its
outcome, process start-up for the pool).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

DOCS = Path(__file__).resolve().parent.parent / "docs"
TIMING = {"cpu_s", "wall_s", "ms_per_cycle_global", "ms_per_cycle_tracking"}


def _content(path: Path) -> tuple:
    from mcap.reader import make_reader
    with open(path, "rb") as f:
        msgs = [(c.topic, m.log_time, m.data) for _, c, m in make_reader(f).iter_messages()]
    with open(path, "rb") as f:
        meta = {m.name: {k: v for k, v in m.metadata.items() if k not in TIMING}
                for m in make_reader(f).iter_metadata()}
    return msgs, meta


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_scale")
    ap.add_argument("--logs", type=int, default=8)
    ap.add_argument("--duration", type=float, default=180.0, help="s, each fleet log")
    ap.add_argument("--long", type=float, default=600.0, help="s, the log of the estimate")
    ap.add_argument("--out", default=str(DOCS / "scale-benchmark.md"))
    args = ap.parse_args(argv)

    from distributed import LocalCluster

    from fuzzyseg_cli import batch
    from fuzzyseg_cli.io.atomic import write_text_atomic
    from fuzzyseg_cli.io.configfile import load_config
    from fuzzyseg_cli.io.logs import write_log
    from fuzzyseg_cli.io.provenance import file_digest
    from fuzzyseg_cli.sim.simulate import simulate
    from fuzzyseg_cli.sim.worlds import load_world

    load_start = os.getloadavg()
    work = Path(tempfile.mkdtemp(prefix="fuzzyseg-bench-scale-"))
    try:
        world = load_world("office")
        cfg = load_config()
        logs = []
        t0 = time.perf_counter()
        for k in range(args.logs):
            sim = dataclasses.replace(cfg.sim, duration=args.duration, seed=100 + k)
            p = work / "in" / f"office-seed{100 + k}.mcap"
            write_log(p, simulate(world, sim, world_name="office"))
            logs.append(str(p))
        sim = dataclasses.replace(cfg.sim, duration=args.long, seed=99)
        long_log = work / "in" / "long" / "office-seed99.mcap"
        write_log(long_log, simulate(world, sim, world_name="office"))
        print(f"simulated {args.logs} x {args.duration:.0f} s + {args.long:.0f} s in "
              f"{time.perf_counter() - t0:.0f} s", flush=True)
        spec = batch.RunSpec(cfg)
        size_mb = sum(os.path.getsize(p) for p in logs) / len(logs) / 1e6

        t = time.perf_counter()
        for p in logs:
            file_digest(p)
        hash_s = (time.perf_counter() - t) / len(logs)

        rows = []

        def measure(name: str, workers: int | None = None, scheduler: str | None = None,
                    nw: int = 1) -> dict:
            out = work / name
            jobs = batch.localize_jobs(logs, out, spec)
            res = batch.run_jobs(jobs, workers=workers, scheduler=scheduler)
            bad = [o for o in res.outcomes if o.status != batch.DONE]
            if bad:
                raise SystemExit(f"{name}: {bad[0].status}: {bad[0].message}")
            inside = sum(o.wall_s for o in res.outcomes)
            cpu = sum(o.cpu_s or 0.0 for o in res.outcomes)
            job_cpu = sum(o.job_cpu_s for o in res.outcomes)
            row = {"name": name, "workers": nw, "wall": res.wall_s, "inside": inside,
                   "cpu": cpu, "job_cpu": job_cpu, "out": out,
                   "overhead": (res.wall_s * nw - inside) / len(logs)}
            again = batch.run_jobs(jobs, workers=workers, scheduler=scheduler)
            if any(o.status != batch.SKIPPED for o in again.outcomes):
                raise SystemExit(f"{name}: a rerun redid a result that was up to date")
            row["rerun"] = again.wall_s / len(logs)
            rows.append(row)
            print(f"{name}: {res.wall_s:.1f} s wall, jobs {inside:.1f} s inside workers, "
                  f"{cpu:.1f} s localization CPU", flush=True)
            return row

        serial = measure("serial")
        measure("jobs1", workers=1)
        measure("jobs2", workers=2, nw=2)
        clusters = {}
        for n in (1, 2):
            t = time.perf_counter()
            with LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                              host="127.0.0.1", dashboard_address=None,
                              scheduler_kwargs={"dashboard": False}) as cluster:
                clusters[n] = time.perf_counter() - t
                measure(f"dask{n}", scheduler=cluster.scheduler_address, nw=n)

        reference = [_content(serial["out"] / Path(j.output).name)
                     for j in batch.localize_jobs(logs, serial["out"], spec)]
        same = {}
        for r in rows[1:]:
            same[r["name"]] = all(
                _content(r["out"] / Path(j.output).name) == ref
                for j, ref in zip(batch.localize_jobs(logs, r["out"], spec), reference,
                                  strict=True))

        lres = batch.run_jobs(batch.localize_jobs([str(long_log)], work / "long", spec))
        lo = lres.outcomes[0]
        long_mb = os.path.getsize(long_log) / 1e6
        long_out_mb = os.path.getsize(lo.output) / 1e6
    finally:
        shutil.rmtree(work, ignore_errors=True)

    load_end = os.getloadavg()
    by = {r["name"]: r for r in rows}
    base = by["serial"]["wall"]
    one = {"serial": base, "jobs1": by["jobs1"]["wall"], "jobs2": by["jobs1"]["wall"],
           "dask1": by["dask1"]["wall"], "dask2": by["dask1"]["wall"]}
    labels = {"serial": "serial (this process)", "jobs1": "--jobs 1 (process pool)",
              "jobs2": "--jobs 2 (process pool)", "dask1": "Dask LocalCluster, 1 worker",
              "dask2": "Dask LocalCluster, 2 workers"}
    stamp = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    lines = [
        "# Many logs: throughput on this machine",
        "",
        f"Generated by `python -m benchmarks.bench_scale` on {stamp}: "
        f"{len(logs)} simulated office logs of {args.duration:.0f} s (seeds 100–{99 + len(logs)}, "
        f"{size_mb:.1f} MB each), default parameters, laser + sonar, localized five ways "
        "through `fuzzyseg_cli.batch.run_jobs` (what `fuzzyseg localize LOG ...` runs). "
        f"Machine: {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"{platform.machine()}. **The machine was shared with other engineers' jobs while "
        "this ran, so the wall times (and the speed-ups) are disturbed; they are what was "
        "measured, once.** Load average (1, 5, 15 min) at the start: "
        f"{', '.join(f'{v:.1f}' for v in load_start)}; at the end: "
        f"{', '.join(f'{v:.1f}' for v in load_end)} (on {os.cpu_count()} cores).",
        "",
        "| run | workers | wall [s] | logs/min | speed-up vs serial | speed-up vs its 1 worker "
        "| time inside jobs [s] | CPU of the jobs [s] | localization CPU [s] | "
        "per-log overhead [s] | rerun, all up to date [s per log] | results = serial |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        lines.append(
            f"| {labels[r['name']]} | {r['workers']} | {r['wall']:.1f} | "
            f"{60 * len(logs) / r['wall']:.1f} | {base / r['wall']:.2f}× | "
            f"{one[r['name']] / r['wall']:.2f}× | {r['inside']:.1f} | {r['job_cpu']:.1f} | "
            f"{r['cpu']:.1f} | {r['overhead']:.2f} | {r['rerun']:.3f} | "
            f"{'—' if r['name'] == 'serial' else ('yes' if same[r['name']] else '**no**')} |")
    d1 = by["dask1"]
    lines += [
        "",
        "*Per-log overhead* = (wall × workers − time the jobs took inside the workers) / logs: "
        "for one worker, what the path adds around each job; for two, also the time a worker "
        "waits for the last log. *Time inside jobs* covers hashing the input, reading it, "
        "localizing and writing the result; *localization CPU* is the loop alone "
        "(`cpu_s`). Dask cluster start-up (not in the wall times): "
        f"{clusters[1]:.1f} s for 1 worker, {clusters[2]:.1f} s for 2. Hashing a log for the "
        f"rerun check: {1000 * hash_s:.0f} ms per log. *Rerun, all up to date*: the same "
        "command again, every result skipped (each job only hashes its log and reads its "
        "result's metadata): the cost of the path itself per log, start-up included.",
        "",
        f"**Dask per-log overhead (1 worker): {d1['overhead']:.2f} s** around each job, "
        f"against {by['jobs1']['overhead']:.2f} s for the process pool (which includes "
        f"starting its worker process) and {d1['inside'] / len(logs):.2f} s of work per log; "
        f"a Dask rerun with nothing to do costs {d1['rerun']:.3f} s per log.",
        "",
        f"**Per-log cost of a {args.long / 60:g}-minute log:** one {args.long:.0f} s office "
        f"log ({long_mb:.1f} MB in, {long_out_mb:.1f} MB out), serial: {lo.wall_s:.1f} s wall "
        f"for the whole job, {lo.job_cpu_s:.1f} s CPU for the whole job, {lo.cpu_s:.1f} s of "
        "it the localization loop.",
        "",
        f"## Estimate: 1,000 logs of {args.long / 60:g} minutes",
        "",
        f"Per log: the whole job's CPU time on one core ({lo.job_cpu_s:.1f} s; CPU rather "
        "than wall time, which the shared machine inflates) plus the Dask path's per-log "
        f"overhead ({max(d1['overhead'], 0.0):.2f} s). N single-threaded workers on N "
        "dedicated cores, each log independent, so the time is 1,000 × per-log cost / N:",
        "",
        "| workers N | hours for 1,000 logs | logs read per second | input read [MB/s] |",
        "|---:|---:|---:|---:|",
    ]
    per_log = lo.job_cpu_s + max(d1["overhead"], 0.0)
    for n in (1, 2, 8, 16, 32, 64, 128):
        lines.append(f"| {n} | {1000 * per_log / n / 3600:.2f} | {n / per_log:.2f} | "
                     f"{n * long_mb / per_log:.1f} |")
    eff = by["dask1"]["wall"] / by["dask2"]["wall"] / 2
    lines += [
        "",
        f"Data: {1000 * long_mb / 1000:.1f} GB of logs in, {1000 * long_out_mb / 1000:.1f} GB of "
        "results out for the day. On this shared 2-core machine the measured 2-worker "
        f"efficiency was {eff:.2f} (Dask, 2 workers against 1), i.e. "
        f"{1000 * per_log / (2 * eff) / 3600:.1f} h for the day here. Real logs cost more or "
        "less per minute than the simulated office (a larger map, longer global phases, "
        "other sensors): scale by their own per-log cost.",
        "",
    ]
    text = "\n".join(lines)
    write_text_atomic(args.out, text)
    print(text)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Commands on logs: simulate, import carmen, info, segments."""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import click

from ..errors import FuzzysegError
from ..io.configfile import load_config
from ..io.files import file_stem
from .app import cli
from .options import (
    LOGS,
    SENSORS_HELP,
    _check_sensors,
    _compile_notice,
    _read_log,
    _refuse_same,
    _say,
    _sensors,
    _wanted,
    common,
    salvage_option,
    topics,
)
from .progress import Progress


@cli.command()
@click.option("--world", default="office", show_default=True,
              help="A shipped world (office, corridor, lab) or a line-map JSON file.")
@click.option("--duration", type=float, default=None, help="Log length [s] (default 180).")
@click.option("--seed", type=int, default=None,
              help="Random seed (default 0): same seed, same log.")
@click.option("--route", type=str, default=None, metavar="FILE",
              help="Waypoints to drive (JSON {\"waypoints\": [[x, y], ...]} or CSV x,y).")
@click.option("--out", "-o", type=str, default=None,
              help="Output MCAP [logs/<world>-seed<seed>.mcap].")
@common
def simulate(world: str, duration: float | None, seed: int | None, route: str | None,
             out: str | None, config_path: str | None, sets: tuple[str, ...], quiet: bool) -> None:
    """Record a simulated robot driving through a world, to an MCAP log.

    The robot is a skid-steer base with poor odometry, a 180° laser and a ring of 17
    sonars. The log holds /scan, /sonar, /odom, /ground_truth, /tf_static and the map.

    \b
    Examples:
      fuzzyseg simulate
      fuzzyseg simulate --world corridor --duration 300 --seed 2
      fuzzyseg simulate --world my_floor.json --route tour.json --out logs/floor.mcap
    """
    from ..io.logs import write_log
    from ..sim.route import load_route
    from ..sim.simulate import simulate as run_simulation
    from ..sim.worlds import load_world, world_name

    cfg = load_config(config_path, sets)
    sim = cfg.sim
    if duration is not None:
        if duration <= 0:
            raise FuzzysegError("--duration must be positive")
        sim = dataclasses.replace(sim, duration=duration)
    if seed is not None:
        sim = dataclasses.replace(sim, seed=seed)
    line_map = load_world(world)
    waypoints = load_route(route) if route else None
    name = world_name(world)
    target = Path(out) if out else LOGS / f"{name}-seed{sim.seed}.mcap"
    _compile_notice(quiet)
    t0 = time.perf_counter()
    with Progress("simulate", quiet, counting="simulating",
                  phase="preparing the world") as progress:
        log = run_simulation(line_map, sim, route=waypoints, progress=progress, world_name=name)
        progress.phase("writing the log")
        write_log(target, log)
    dt = time.perf_counter() - t0
    _say(quiet, f"wrote {target} ({sim.duration:.0f} s simulated in {dt:.1f} s wall time, "
                f"{sim.duration / dt:.0f}x real time)")


@cli.command()
@click.argument("log_path", metavar="LOG")
@click.option("--out", "-o", type=str, default=None,
              help="Output MCAP [logs/<stem>.segments.mcap].")
@click.option("--sensors", default=None, help=SENSORS_HELP, callback=_check_sensors)
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
@salvage_option
@topics
@common
def segments(log_path: str, out: str | None, sensors: str | None, as_json: bool, salvage: bool,
             scan_topic: str, odom_topic: str, sonar_topic: str, base_frame: str,
             config_path: str | None, sets: tuple[str, ...], quiet: bool) -> None:
    """Extract fuzzy segments from laser scans and sonar readings.

    Writes /fuzzy_segments/laser and /fuzzy_segments/sonar (FuzzySegmentArray, base_link)
    and /fuzzy_segments/markers for Foxglove.

    \b
    Examples:
      fuzzyseg segments logs/office-seed0.mcap
      fuzzyseg segments logs/office-seed0.mcap --sensors laser --out /tmp/seg.mcap
    """
    cfg = load_config(config_path, sets)
    import numpy as np

    from ..io.segfile import write_segments
    from ..segments import segments_from_log

    target = Path(out) if out else LOGS / f"{file_stem(log_path)}.segments.mcap"
    _refuse_same(target, log_path)
    with Progress("segments", quiet or as_json, counting="extracting segments",
                  phase="reading the log") as progress:
        log = _read_log(log_path, scan_topic, odom_topic, sonar_topic, base_frame,
                        _wanted(sensors), salvage)
        use = _sensors(sensors, log)
        _compile_notice(quiet or as_json, progress)
        t0 = time.process_time()
        stamps, laser, sonar = segments_from_log(log, cfg, use, progress=progress)
        cpu = time.process_time() - t0
        progress.phase("writing the segments")
        write_segments(target, stamps, laser, sonar, metadata={"fuzzyseg.segments": {
            "source": str(log_path), "sensors": ",".join(use), **cfg.flat()}})

    def stats(sets_: list) -> dict:
        n = np.array([len(s) for s in sets_]) if sets_ else np.zeros(1)
        lengths = np.concatenate([s.lengths for s in sets_]) if sets_ else np.zeros(0)
        return {"segments": int(n.sum()), "per_extraction_mean": float(n.mean()),
                "mean_length_m": float(lengths.mean()) if len(lengths) else 0.0}

    summary = {"output": str(target), "extractions": int(len(stamps)),
               "laser": stats(laser) if "laser" in use else None,
               "sonar": stats(sonar) if "sonar" in use else None,
               "cpu_s": round(cpu, 3),
               "extractions_per_s": round(len(stamps) / cpu, 1) if cpu > 0 else None}
    if as_json:
        click.echo(json.dumps(summary, indent=1))
        return
    _say(quiet, f"wrote {target}: {len(stamps)} extractions in {cpu:.2f} s CPU")
    for name in use:
        s = summary[name]
        _say(quiet, f"  {name}: {s['segments']} segments, {s['per_extraction_mean']:.1f} per "
                    f"extraction, mean length {s['mean_length_m']:.2f} m")


@cli.command()
@click.argument("log_path", metavar="LOG")
@click.option("--json", "as_json", is_flag=True, help="Print as JSON.")
@click.option("--check", is_flag=True,
              help="Also verify every chunk's CRC and the data section's (reads the whole file).")
@salvage_option
def info(log_path: str, as_json: bool, check: bool, salvage: bool) -> None:
    """Topics, types, counts, duration and attachments of an MCAP file or ROS 2 bag.

    The summary's CRC is always checked; --check verifies every chunk too.

    \b
    Examples:
      fuzzyseg info logs/office-seed0.mcap
      fuzzyseg info logs/office-seed0.mcap --check
      fuzzyseg info path/to/rosbag2_folder --json
    """
    from ..io.logs import log_info

    data = log_info(log_path, check=check, salvage=salvage)
    if as_json:
        click.echo(json.dumps(data, indent=1, default=str))
        return
    click.echo(f"{log_path}")
    click.echo(f"  duration: {data.get('duration_s', 0):.2f} s")
    for t in data.get("topics", []):
        click.echo(f"  {t['topic']:<28} {t['type']:<42} {t['count']:>7}")
    for a in data.get("attachments", []):
        click.echo(f"  attachment {a['name']} ({a['size']} bytes)")
    for m in data.get("metadata", []):
        click.echo(f"  metadata {m}")


@cli.group(name="import")
def import_cmd() -> None:
    """Convert other people's logs into a fuzzyseg MCAP log.

    \b
    Examples:
      fuzzyseg import carmen intel-corrected.log.gz
      fuzzyseg import carmen intel.log --map intel.json --out logs/intel.mcap
    """


@import_cmd.command(name="carmen")
@click.argument("file", metavar="FILE.log[.gz]")
@click.option("--out", "-o", type=str, default=None, help="Output MCAP [logs/<stem>.mcap].")
@click.option("--map", "map_path", type=str, default=None,
              help="A map to attach as map.json (line map JSON or ROS map YAML).")
@click.option("--quiet", "-q", is_flag=True, help="Print nothing but errors.")
def import_carmen(file: str, out: str | None, map_path: str | None, quiet: bool) -> None:
    """Import a CARMEN log (ODOM, FLASER, RLASER, ROBOTLASER1 lines).

    For corrected logs the reference poses go on /ground_truth and the raw odometry
    is recovered.

    \b
    Examples:
      fuzzyseg import carmen intel-corrected.log.gz
      fuzzyseg import carmen intel.log --map intel.json --out logs/intel.mcap
    """
    from ..io.carmen import read_carmen
    from ..io.logs import write_log

    target = Path(out) if out else LOGS / f"{file_stem(file)}.mcap"
    _refuse_same(target, file, map_path)
    with Progress("import", quiet, phase="reading the CARMEN log") as progress:
        log = read_carmen(file)
        if map_path:
            from ..mapping import load_map
            progress.phase("reading the map")
            log.line_map = load_map(map_path)
        progress.phase("writing the log")
        write_log(target, log)
    n = len(log.scans) if log.scans is not None else 0
    gt = "with" if log.ground_truth is not None else "without"
    _say(quiet, f"wrote {target} ({n} scans, {gt} reference poses)")
    meta = log.metadata.get("fuzzyseg.import", {})
    if meta.get("time_base", "logged stamps") != "logged stamps":
        _say(quiet, f"  time base: {meta['time_base']}")
    if meta.get("odometry", "measured") != "measured":
        _say(quiet, f"  raw odometry {meta['odometry']}: the log maps, but cannot be localized")
    repairs = meta.get("clock_repairs", "none")
    if repairs != "none":
        _say(quiet, f"  records stamped behind the one before them, kept in file order: "
                    f"{repairs}")

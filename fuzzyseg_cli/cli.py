"""The ``fuzzyseg`` command line: parse, call the library, report what was written.

Every command prints the files it wrote. Errors a user can cause come out as one line
on stderr (``fuzzyseg: error: ...``) with exit status 1; usage errors exit with 2.
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import click

from . import __version__
from .errors import FuzzysegError
from .io.configfile import load_config
from .io.files import file_stem
from .records import sensor_names

LOGS = Path("logs")


# --- helpers shared by the commands -----------------------------------------------------

class Progress:
    """Progress on stderr: a one-line bar with an ETA on a terminal, a line every
    ``period`` s otherwise (from the first cycle on); on a terminal the label is shown at
    once, while the input is still being read. Silent with --quiet."""

    def __init__(self, label: str, quiet: bool, period: float = 5.0) -> None:
        self.label = label
        self.enabled = not quiet
        self.tty = sys.stderr.isatty()
        self.period = period
        self.start = time.monotonic()
        self.last = 0.0
        self.first: tuple[float, int] | None = None  # (time, done) of the first call
        if self.enabled and self.tty:
            sys.stderr.write(f"{label}: reading input ...")
            sys.stderr.flush()

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if self.first is None:
            self.first = (now, done)
        gap = 0.1 if self.tty else self.period
        if now - self.last < gap and done < total:
            return
        self.last = now
        frac = done / total if total else 1.0
        t0, d0 = self.first
        rate = (done - d0) / (now - t0) if now > t0 and done > d0 else 0.0
        eta = f"ETA {(total - done) / rate:.0f} s" if rate > 0 and done < total else ""
        if self.tty:
            bar = "#" * int(30 * frac)
            sys.stderr.write(f"\r\033[K{self.label} [{bar:<30}] {done}/{total} {eta}")
            if done >= total:
                sys.stderr.write("\n")
        else:
            sys.stderr.write(f"{self.label}: {done}/{total} ({100 * frac:.0f} %) {eta}\n")
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled and self.tty:
            sys.stderr.write("\r\033[K")
            sys.stderr.flush()


def _wanted(sensors: str | None) -> tuple[str, ...]:
    """The sensors to read from the log: --sensors, or both when it is not given."""
    return sensor_names(sensors, "--sensors") if sensors else ("laser", "sonar")


def _sensors(sensors: str | None, log) -> tuple[str, ...]:  # noqa: ANN001
    """--sensors, or by default the sensors the log has (laser and/or sonar)."""
    if sensors:
        return sensor_names(sensors, "--sensors")
    have = tuple(name for name, data in (("laser", log.scans), ("sonar", log.sonar))
                 if data is not None and len(data))
    if not have:
        raise FuzzysegError("the log has neither laser scans nor sonar readings")
    return have


SENSORS_HELP = "Sensors to use: laser, sonar or laser,sonar [the ones the log has]."


def _check_sensors(ctx: click.Context, param: click.Parameter, value: str | None) -> str | None:
    if value:
        sensor_names(value, "--sensors")  # a bad list fails before the log is read
    return value


def _say(quiet: bool, text: str) -> None:
    if not quiet:
        click.echo(text)


def common(f: Callable) -> Callable:
    """--config, --set and --quiet, shared by every command that computes."""
    f = click.option("--quiet", "-q", is_flag=True, help="Print nothing but errors.")(f)
    f = click.option("--set", "sets", multiple=True, metavar="SECTION.NAME=VALUE",
                     help="Override one parameter (repeatable), e.g. --set grid.cell_size=0.05.")(f)
    f = click.option("--config", "config_path", type=str, default=None, metavar="FILE.toml",
                     help="Parameters from a TOML file (sections as in `fuzzyseg params`).")(f)
    return f


def topics(f: Callable) -> Callable:
    """Topic and frame names for other people's bags (defaults: docs/formats.md's)."""
    f = click.option("--base-frame", default="base_link", show_default=True,
                     help="The robot's frame in /tf and /tf_static.")(f)
    f = click.option("--sonar-topic", default="/sonar", show_default=True,
                     help="sensor_msgs/Range topic (optional).")(f)
    f = click.option("--odom-topic", default="/odom", show_default=True,
                     help="nav_msgs/Odometry topic; when the log has no such topic, odometry "
                          "comes from /tf (odom -> --base-frame).")(f)
    f = click.option("--scan-topic", default="/scan", show_default=True,
                     help="sensor_msgs/LaserScan topic.")(f)
    return f


def _read_log(path: str, scan_topic: str, odom_topic: str, sonar_topic: str,
              base_frame: str, sensors: tuple[str, ...] = ("laser", "sonar"),
              salvage: bool = False):  # noqa: ANN202
    from .io.logs import read_log
    # sonar not used is not read: a million sonar messages cost nothing with --sensors laser
    # (scans are always read: their stamps are the cycles even of a sonar-only run)
    return read_log(path, scan_topic=scan_topic, odom_topic=odom_topic,
                    sonar_topic=sonar_topic if "sonar" in sensors else None,
                    base_frame=base_frame, salvage=salvage)


def _refuse_same(target: Path, *inputs: str | None) -> None:
    """Refuse, before any work, an output that is one of the inputs (it would be replaced
    by the output), a folder or a device."""
    if target.is_dir():
        raise FuzzysegError(f"{target}: is a folder; give a file name for the output")
    if target.exists() and not target.is_file():
        raise FuzzysegError(f"{target}: not a regular file; give a file name for the output")
    folder = target.absolute().parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not os.access(folder, os.W_OK | os.X_OK):  # a read-only folder or file system
        raise FuzzysegError(f"{target}: cannot write (the folder {folder} is not writable)")
    for item in inputs:
        if not item or item == "-":
            continue
        src = Path(item)
        try:
            same = (src.exists() and target.exists() and os.path.samefile(src, target)) \
                or src.resolve() == target.resolve()
        except OSError:
            same = False
        if same:
            raise FuzzysegError(f"{target}: the output is the input {item}; "
                                "choose another --out")


def salvage_option(f: Callable) -> Callable:
    return click.option("--salvage", is_flag=True,
                        help="Skip MCAP chunks that fail their CRC check (counted and "
                             "reported) instead of stopping.")(f)


# --- the commands -----------------------------------------------------------------------

@click.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.version_option(__version__, prog_name="fuzzyseg")
@click.option("--no-cache", is_flag=True,
              help="Use no cache folder: compile the kernels and rebuild precomputed arrays "
                   "in this run only (also FUZZYSEG_NO_CACHE=1).")
def cli(no_cache: bool) -> None:
    """Mobile robot localization with fuzzy segments (Herrero-Pérez et al., 2013).

    \b
    The first three commands a user types:
      fuzzyseg simulate                          # office world, 180 s -> logs/office-seed0.mcap
      fuzzyseg localize logs/office-seed0.mcap   # -> logs/office-seed0.localized.mcap
      fuzzyseg report                            # every logs/**/*.localized.mcap -> logs/report/

    \b
    Compiled kernels and precomputed arrays are cached in $XDG_CACHE_HOME/fuzzyseg
    (default ~/.cache/fuzzyseg; $FUZZYSEG_CACHE_DIR overrides it), at most
    $FUZZYSEG_CACHE_MAX_MB (default 512) of arrays; `make install` fills it once.
    """
    from .io.cache import configure

    configure(use_cache=not no_cache)


def _compile_notice(quiet: bool) -> None:
    """One line on stderr when this run must compile the numeric kernels first."""
    from .io.cache import compiled_code_cached

    folder = os.environ.get("NUMBA_CACHE_DIR")
    if not quiet and folder and not compiled_code_cached(Path(folder)):
        click.echo("fuzzyseg: compiling the numeric kernels (once; later runs reuse them from "
                   f"{folder})", err=True)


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
    from .io.logs import write_log
    from .sim.route import load_route
    from .sim.simulate import simulate as run_simulation
    from .sim.worlds import load_world, world_name

    cfg = load_config(config_path, sets)
    _compile_notice(quiet)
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
    progress = Progress("simulate", quiet)
    t0 = time.perf_counter()
    log = run_simulation(line_map, sim, route=waypoints, progress=progress, world_name=name)
    progress.close()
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
    _compile_notice(quiet or as_json)
    import numpy as np

    from .io.segfile import write_segments
    from .segments import segments_from_log

    target = Path(out) if out else LOGS / f"{file_stem(log_path)}.segments.mcap"
    _refuse_same(target, log_path)
    log = _read_log(log_path, scan_topic, odom_topic, sonar_topic, base_frame,
                    _wanted(sensors), salvage)
    use = _sensors(sensors, log)
    progress = Progress("segments", quiet or as_json)
    t0 = time.process_time()
    stamps, laser, sonar = segments_from_log(log, cfg, use, progress=progress)
    cpu = time.process_time() - t0
    progress.close()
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


@cli.command(name="map")
@click.argument("log_path", metavar="LOG", required=False)
@click.option("--poses", default="ground_truth", show_default=True,
              help="Where to place segments: ground_truth, odometry or estimate:RES.mcap.")
@click.option("--from-grid", "from_grid", type=str, default=None, metavar="MAP.yaml",
              help="Instead of a log: convert a ROS map_server map (YAML + PGM/PNG) to lines.")
@click.option("--sensors", default=None, help=SENSORS_HELP, callback=_check_sensors)
@click.option("--out", "-o", type=str, default=None, help="Output line map [logs/<stem>.map.json].")
@click.option("--plot", type=str, default=None, metavar="MAP.png", help="Also draw the map.")
@salvage_option
@topics
@common
def map_cmd(log_path: str | None, poses: str, from_grid: str | None, sensors: str | None,
            out: str | None, plot: str | None, salvage: bool, scan_topic: str, odom_topic: str,
            sonar_topic: str, base_frame: str, config_path: str | None, sets: tuple[str, ...],
            quiet: bool) -> None:
    """Fuse a log's fuzzy segments into a fuzzy segment map (a line map with fuzzy fields).

    This is how an a-priori map for `fuzzyseg localize --map` is built from a mapping run.

    \b
    Examples:
      fuzzyseg map logs/office-seed0.mcap --plot logs/office-map.png
      fuzzyseg map logs/run.mcap --poses estimate:logs/run.localized.mcap
      fuzzyseg map --from-grid maps/floor.yaml --out floor.json
    """
    from .io.linemap import save_line_map

    cfg = load_config(config_path, sets)
    _compile_notice(quiet)
    reference = None
    if from_grid:
        from .mapping import load_ros_map
        if log_path:
            raise FuzzysegError("give either LOG or --from-grid, not both")
        target = Path(out) if out else LOGS / f"{Path(from_grid).stem}.map.json"
        _refuse_same(target, from_grid)
        if plot:
            _refuse_same(Path(plot), from_grid)
        line_map = load_ros_map(from_grid)
    else:
        if not log_path:
            raise FuzzysegError("missing LOG (or --from-grid MAP.yaml); see fuzzyseg map --help")
        from .fusion import build_global_map
        from .io.results import read_results

        target = Path(out) if out else LOGS / f"{file_stem(log_path)}.map.json"
        est_path = poses.split(":", 1)[1] if poses.startswith("estimate:") else None
        _refuse_same(target, log_path, est_path)
        if plot:
            _refuse_same(Path(plot), log_path, est_path)
        log = _read_log(log_path, scan_topic, odom_topic, sonar_topic, base_frame,
                        _wanted(sensors), salvage)
        use = _sensors(sensors, log)
        reference = log.line_map
        if poses == "ground_truth":
            if log.ground_truth is None:
                raise FuzzysegError(f"{log_path}: no /ground_truth; use --poses odometry "
                                    "or --poses estimate:RES.mcap")
            track = log.ground_truth
        elif poses == "odometry":
            track = log.odom
        elif poses.startswith("estimate:"):
            from .records import PoseTrack
            run = read_results(poses.split(":", 1)[1])
            est = run.estimates
            track = PoseTrack(est.stamps_ns, est.poses, frame_id="map")
        else:
            raise FuzzysegError(f"--poses {poses!r}: use ground_truth, odometry or "
                                "estimate:RES.mcap")
        progress = Progress("map", quiet)
        line_map = build_global_map(log, track, cfg, use, progress=progress)
        progress.close()
    if len(line_map) == 0:
        raise FuzzysegError(f"{from_grid or log_path}: no walls found, so no map was written")
    save_line_map(line_map, target)
    _say(quiet, f"wrote {target} ({len(line_map)} segments, {line_map.lengths.sum():.1f} m)")
    if plot:
        from .report.mapplot import plot_segment_map
        plot_segment_map(line_map, plot, reference=reference, title=target.stem)
        _say(quiet, f"wrote {plot}")


def batch_options(f: Callable) -> Callable:
    """--jobs, --scheduler and --force of the commands that run many logs (docs/scale.md)."""
    f = click.option("--force", is_flag=True,
                     help="Redo results already made from the same input, parameters and "
                          "version.")(f)
    f = click.option("--scheduler", default=None, metavar="tcp://HOST:PORT",
                     help="Run on the workers of this Dask scheduler (paths must be reachable "
                          "by every worker).")(f)
    f = click.option("--jobs", "-j", "n_jobs", type=int, default=None, metavar="N",
                     help="Run on N worker processes of this machine [serial].")(f)
    return f


def _run_batch(jobs: list, n_jobs: int | None, scheduler: str | None, quiet: bool,
               as_json: bool, noun: str = "log"):  # noqa: ANN202
    """Run a batch (fuzzyseg_cli.batch): a line per log as it ends, errors on stderr."""
    from . import batch

    def show(o: batch.Outcome) -> None:
        if o.status == batch.FAILED:
            click.echo(f"fuzzyseg: error: {batch.describe(o)}", err=True)
        elif not as_json:
            _say(quiet, batch.describe(o))
        sys.stdout.flush()  # a line per log as it ends, also into a pipe

    result = batch.run_jobs(jobs, workers=n_jobs, scheduler=scheduler, on_outcome=show)
    if as_json:
        click.echo(json.dumps({"summary": batch.summary_dict(result),
                               "runs": [batch.outcome_dict(o) for o in result.outcomes]},
                              indent=1))
    elif not quiet or result.failed or result.interrupted:
        click.echo(batch.summary(result, noun), err=quiet)
    return result


def _end_batch(result, noun: str = "log") -> None:  # noqa: ANN001
    if result.interrupted:
        if result.signal == signal.SIGTERM:  # the status a shell shows for SIGTERM
            click.echo("fuzzyseg: interrupted", err=True)
            raise click.exceptions.Exit(128 + signal.SIGTERM)
        raise KeyboardInterrupt
    if result.failed:
        raise FuzzysegError(f"{result.failed} of {len(result.outcomes)} {noun}s failed")


@cli.command()
@click.argument("log_paths", nargs=-1, required=True, metavar="LOG [LOG ...]")
@click.option("--map", "map_path", type=str, default=None,
              help="Line map JSON or ROS map YAML [the log's map.json attachment].")
@click.option("--sensors", default=None, help=SENSORS_HELP, callback=_check_sensors)
@click.option("--initial-pose", type=str, default=None,
              metavar="X,Y,THETA[,SIGMA_XY,SIGMA_THETA]",
              help="Start from a known pose in map [m, m, rad] (σ default 0.5 m, 0.26 rad, "
                   "as AMCL's) instead of total ignorance.")
@click.option("--out", "-o", type=str, default=None,
              help="Output MCAP of a single log [logs/<stem>.localized.mcap].")
@click.option("--out-dir", type=str, default=None, metavar="DIR",
              help="With several logs: DIR/<stem>.localized.mcap each [logs].")
@click.option("--json", "as_json", is_flag=True, help="Print the run summary as JSON.")
@click.option("--no-inputs", is_flag=True,
              help="Leave the log's /scan, /sonar, /odom, /tf, /tf_static out of the results.")
@click.option("--max-memory", "max_memory", type=str, default=None, metavar="SIZE",
              help="Memory budget of the grid, e.g. 4G or 500M [half of the machine's RAM].")
@salvage_option
@batch_options
@topics
@common
def localize(log_paths: tuple[str, ...], map_path: str | None, sensors: str | None,
             initial_pose: str | None, out: str | None, out_dir: str | None, as_json: bool,
             no_inputs: bool, max_memory: str | None, salvage: bool, n_jobs: int | None,
             scheduler: str | None, force: bool,
             scan_topic: str, odom_topic: str, sonar_topic: str, base_frame: str,
             config_path: str | None, sets: tuple[str, ...], quiet: bool) -> None:
    """Global localization on the 2½-D fuzzy possibility grid, from total ignorance
    (or from --initial-pose).

    Writes /estimate, /localization (+ /localization/markers, the uncertainty box),
    /tf (map -> odom each cycle), /map, /map/segments, /belief (≤ 1 Hz), a copy of
    /ground_truth and, unless --no-inputs, of the log's /scan, /sonar, /odom, /tf and
    /tf_static: open the file in Foxglove to see the whole run.
    Several logs (or --out-dir, --jobs, --scheduler) run as a batch: a failed log does not
    stop the others, results already made from the same input, parameters and version are
    skipped, and the command ends with a summary (docs/scale.md).

    \b
    Examples:
      fuzzyseg localize logs/office-seed0.mcap
      fuzzyseg localize logs/office-seed0.mcap --sensors laser --out logs/laser-only.localized.mcap
      fuzzyseg localize bag_folder/ --map floor.yaml --set grid.cell_size=0.05
      fuzzyseg localize logs/office-seed0.mcap --initial-pose 7.5,6.9,-1.15 --no-inputs
      fuzzyseg localize fleet/*.mcap --out-dir results --jobs 2
      fuzzyseg localize /shared/day/*.mcap --out-dir /shared/out --scheduler tcp://head:8786
    """
    cfg = load_config(config_path, sets)
    if max_memory is not None:
        cfg.grid = dataclasses.replace(cfg.grid, max_memory=_parse_size(max_memory))
    if len(log_paths) > 1 or out_dir or n_jobs is not None or scheduler:
        if salvage:
            raise FuzzysegError("--salvage reads one log at a time; give a single LOG")
        if out:
            raise FuzzysegError("--out names one result; with several logs give --out-dir DIR")
        if initial_pose:
            raise FuzzysegError("--initial-pose is the start of one log; give one LOG")
        from .batch import localize_jobs, make_spec
        use = sensor_names(sensors, "--sensors") if sensors else ("laser", "sonar")
        spec = make_spec(cfg, use, map_path, scan_topic=scan_topic, odom_topic=odom_topic,
                         sonar_topic=sonar_topic, base_frame=base_frame)
        spec = dataclasses.replace(spec, inputs=not no_inputs)
        jobs = localize_jobs(log_paths, out_dir or LOGS, spec, force)
        _end_batch(_run_batch(jobs, n_jobs, scheduler, quiet, as_json))
        return
    log_path = log_paths[0]
    start = None
    if initial_pose is not None:
        try:
            start = [float(v) for v in initial_pose.split(",")]
        except ValueError:
            start = []
        if len(start) not in (3, 5):
            raise FuzzysegError(f"--initial-pose {initial_pose!r}: expected "
                                "X,Y,THETA[,SIGMA_XY,SIGMA_THETA] (numbers)")
        start = tuple(start + [0.5, 0.26][len(start) - 3:])
    from .budget import check_grid
    _compile_notice(quiet or as_json)
    from .io.results import write_results

    target = Path(out) if out else LOGS / f"{file_stem(log_path)}.localized.mcap"
    _refuse_same(target, log_path, map_path)
    progress = Progress("localize", quiet or as_json)
    log = _read_log(log_path, scan_topic, odom_topic, sonar_topic, base_frame,
                    _wanted(sensors), salvage)
    use = _sensors(sensors, log)
    if map_path:
        from .mapping import load_map
        line_map = load_map(map_path)
    elif log.line_map is not None:
        line_map = log.line_map
    else:
        raise FuzzysegError(f"{log_path}: the log carries no map.json; give --map MAP")
    check_grid(line_map, cfg.grid)  # before the (slow) import of the loop and any allocation
    from .localize import localize as run_localization

    run = run_localization(log, line_map, cfg, use, progress=progress, initial_pose=start)
    progress.close()
    run.run_info.source = str(log_path)
    if "fuzzyseg.sim" not in log.metadata:  # a real log: the simulator's settings mean nothing
        run.run_info.config = {k: v for k, v in run.run_info.config.items()
                               if not k.startswith("sim.")}
    run.run_info.extra["base_frame"] = base_frame
    copy = {scan_topic: "/scan", sonar_topic: "/sonar", odom_topic: "/odom", "/tf": "/tf",
            "/tf_static": "/tf_static"}
    write_results(target, run, odom=log.odom, inputs=None if no_inputs else log_path,
                  input_topics=copy, base_frame=base_frame)
    est = run.estimates
    conv = est.converged.nonzero()[0]
    t_conv = (est.stamps_ns[conv[0]] - log.start_ns) / 1e9 if len(conv) else None
    duration = (log.end_ns - log.start_ns) / 1e9
    cpu = run.run_info.cpu_s
    summary = {"output": str(target), "cycles": len(est), "converged": bool(len(conv)),
               "convergence_time_s": t_conv, "cpu_s": cpu, "wall_s": run.run_info.wall_s,
               "ms_per_cycle": 1000 * cpu / max(len(est), 1),
               "realtime_factor": duration / cpu if cpu > 0 else None}
    if as_json:
        click.echo(json.dumps(summary, indent=1))
        return
    conv_text = f"converged at {t_conv:.1f} s" if t_conv is not None else "never converged"
    _say(quiet, f"wrote {target}: {len(est)} cycles, {conv_text}, "
                f"{summary['ms_per_cycle']:.1f} ms CPU per cycle, "
                f"{summary['realtime_factor'] or 0:.0f}x real time on CPU time "
                f"({cpu:.1f} s CPU, {run.run_info.wall_s or 0:.1f} s wall)")


@cli.command()
@click.argument("log_paths", nargs=-1, required=True, metavar="LOG [LOG ...]")
@click.option("--out", "-o", type=str, required=True, metavar="DIR",
              help="Output folder: sweep.csv, sweep.md, a figure per swept parameter, runs/.")
@click.option("--map", "map_path", type=str, default=None,
              help="Line map JSON or ROS map YAML [each log's map.json attachment].")
@click.option("--sensors", default="laser,sonar", show_default=True, help="Sensors to use.")
@click.option("--json", "as_json", is_flag=True, help="Print the runs as JSON.")
@batch_options
@topics
@common
def sweep(log_paths: tuple[str, ...], out: str, map_path: str | None, sensors: str,
          as_json: bool, n_jobs: int | None, scheduler: str | None, force: bool,
          scan_topic: str, odom_topic: str, sonar_topic: str, base_frame: str,
          config_path: str | None, sets: tuple[str, ...], quiet: bool) -> None:
    """Localize every log with every combination of parameter values, and score each run.

    A --set with several comma-separated values is swept (tuple values in brackets); one
    with a single value holds for every run. Writes DIR/sweep.csv (one row per log and
    setting), DIR/sweep.md, DIR/sweep-<parameter>.png and the results in DIR/runs/.

    \b
    Examples:
      fuzzyseg sweep logs/a.mcap logs/b.mcap --set grid.cell_size=0.1,0.15 --out logs/sweep
      fuzzyseg sweep logs/*.mcap --set grid.update_min_d=0.05,0.1,0.2 \\
          --set grid.outlier_gate=0.3,0.5 --jobs 2 --out logs/gate
    """
    from .batch import make_spec, sweep_jobs, sweep_settings
    from .report.sweep import write_sweep

    fixed, settings = sweep_settings(config_path, sets)
    use = sensor_names(sensors, "--sensors")
    spec = make_spec(load_config(config_path, fixed), use, map_path, scan_topic=scan_topic,
                     odom_topic=odom_topic, sonar_topic=sonar_topic, base_frame=base_frame)
    jobs = sweep_jobs(log_paths, out, spec, config_path, fixed, settings, force)
    result = _run_batch(jobs, n_jobs, scheduler, quiet, as_json, "run")
    written = write_sweep(out, [name for name, _ in settings[0]], result.outcomes)
    if not as_json:
        _say(quiet, "wrote " + ", ".join(str(p) for p in written))
    _end_batch(result, "run")


@cli.command()
@click.argument("results", nargs=-1, metavar="[RES.mcap ...]")
@click.option("--out", "-o", type=str, default=None, help="Output folder [logs/report].")
@click.option("--compare", multiple=True, metavar="NAME=FILE.tum",
              help="An external trajectory (TUM format) to put beside ours, e.g. amcl=amcl.tum.")
@click.option("--json", "as_json", is_flag=True, help="Print metrics.json to stdout.")
@click.option("--quiet", "-q", is_flag=True, help="Print nothing but errors.")
def report(results: tuple[str, ...], out: str | None, compare: tuple[str, ...], as_json: bool,
           quiet: bool) -> None:
    """Trajectory and error figures, metrics.json and report.md from localization results.

    Without arguments, reports on every logs/**/*.localized.mcap (sub-folders too).

    \b
    Examples:
      fuzzyseg report
      fuzzyseg report logs/a.localized.mcap logs/b.localized.mcap --out logs/ab
      fuzzyseg report logs/run.localized.mcap --compare amcl=amcl.tum --json
    """
    from .io.results import read_results
    from .report.many import MAX_PANELS
    from .report.metrics import read_tum
    from .report.report import make_many_report, make_report, report_files

    paths = [Path(p) for p in results] or sorted(LOGS.glob("**/*.localized.mcap"))
    if not paths:
        raise FuzzysegError("no results given and no logs/**/*.localized.mcap found; "
                            "run fuzzyseg localize first")
    external = {}
    for item in compare:
        name, sep, file = item.partition("=")
        if not sep or not name or not file:
            raise FuzzysegError(f"--compare {item!r}: expected NAME=FILE.tum")
        external[name] = read_tum(file)
    target = Path(out) if out else LOGS / "report"
    if len(paths) > MAX_PANELS:  # one run in memory at a time
        metrics = make_many_report((read_results(p, with_beliefs=False) for p in paths),
                                   target, compare=external)
    else:
        metrics = make_report([read_results(p) for p in paths], target, compare=external)
    if as_json:
        click.echo(json.dumps(metrics, indent=1))
        return
    fit = ", scan_fit.png" if len(paths) <= MAX_PANELS and any(
        r["scan_fit"] for r in metrics["runs"]) else ""
    _say(quiet, f"wrote {target}/" + ", ".join(report_files(len(paths))) + fit)
    for r in metrics["runs"]:
        if r["converged"] and r["position_error_m"]["mean"] is not None:
            pe, he = r["position_error_m"], r["heading_error_deg"]
            _say(quiet, f"  {r['name']}: converged at {r['convergence_time_s']:.1f} s, position "
                        f"mean {pe['mean']:.3f} max {pe['max']:.3f} m, heading mean "
                        f"{he['mean']:.1f} max {he['max']:.1f}°, box {r['box_containment']:.0%}")
        elif r["converged"]:
            _say(quiet, f"  {r['name']}: converged at {r['convergence_time_s']:.1f} s "
                        "(no ground truth to score against)")
        else:
            _say(quiet, f"  {r['name']}: never converged")
        if r["scan_fit"] is not None:
            f = r["scan_fit"]
            _say(quiet, f"    scan fit: median {f['median_m']:.3f} m, "
                        f"{100 * f['within_10cm']:.1f} % within 10 cm ({f['scans']} scans)")
    for r in metrics["compare"]:
        pe = r["position_error_m"]
        if pe["mean"] is None:
            _say(quiet, f"  {r['name']} (compared): no pose inside the first run's window")
            continue
        _say(quiet, f"  {r['name']} (compared, same window): position mean {pe['mean']:.3f} "
                    f"max {pe['max']:.3f} m, heading mean {r['heading_error_deg']['mean']:.1f}°")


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
    from .io.logs import log_info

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
    from .io.carmen import read_carmen
    from .io.logs import write_log

    target = Path(out) if out else LOGS / f"{file_stem(file)}.mcap"
    _refuse_same(target, file, map_path)
    log = read_carmen(file)
    if map_path:
        from .mapping import load_map
        log.line_map = load_map(map_path)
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


@cli.group()
def export() -> None:
    """Write fuzzyseg's results in other tools' formats (TUM for evo, map_server maps).

    \b
    Examples:
      fuzzyseg export tum logs/office-seed0.localized.mcap --out office.tum
      fuzzyseg export map logs/office-seed0.map.json --out floor.yaml
    """


@export.command(name="tum")
@click.argument("file", metavar="FILE")
@click.option("--topic", default="/estimate", show_default=True,
              help="Pose topic (/estimate, /ground_truth, /odom, ...).")
@click.option("--out", "-o", type=str, required=True, help="Output TUM file.")
@click.option("--quiet", "-q", is_flag=True, help="Print nothing but errors.")
def export_tum(file: str, topic: str, out: str, quiet: bool) -> None:
    """A pose topic of any MCAP or ROS 2 bag as a TUM trajectory (evo_ape tum, evo_rpe tum).

    \b
    Examples:
      fuzzyseg export tum logs/office-seed0.localized.mcap --out est.tum
      fuzzyseg export tum logs/office-seed0.mcap --topic /ground_truth --out gt.tum
    """
    from .io.logs import read_track
    from .report.metrics import write_tum

    track = read_track(file, topic)
    write_tum(out, track.stamps_ns, track.poses)
    _say(quiet, f"wrote {out} ({len(track)} poses of {topic})")


@export.command(name="map")
@click.argument("map_path", metavar="MAP.json|MAP.yaml")
@click.option("--out", "-o", type=str, required=True, metavar="FLOOR.yaml",
              help="Output map_server YAML; the PGM is written beside it.")
@click.option("--resolution", type=float, default=0.05, show_default=True,
              help="Cell size [m].")
@click.option("--quiet", "-q", is_flag=True, help="Print nothing but errors.")
def export_map(map_path: str, out: str, resolution: float, quiet: bool) -> None:
    """A line map (or a map_server map) as a map_server YAML + PGM, for ROS and fuzzyseg.

    Every segment (any material) becomes occupied cells; the rest of the map's bounds
    (plus 0.5 m) is free.

    \b
    Examples:
      fuzzyseg export map logs/office-seed0.map.json --out floor.yaml
      fuzzyseg export map fuzzyseg_cli/worlds/office.json --out office.yaml --resolution 0.1
    """
    from .io.rosmap import write_ros_map
    from .mapping import load_map

    if not resolution > 0:
        raise FuzzysegError("--resolution must be positive")
    occupied, origin = load_map(map_path).rasterise(resolution)
    pgm = write_ros_map(out, occupied, origin, resolution)
    _say(quiet, f"wrote {out} and {pgm} ({occupied.shape[1]} x {occupied.shape[0]} cells of "
                f"{resolution:g} m)")


@cli.command()
@click.option("--config", "config_path", type=str, default=None, metavar="FILE.toml")
@click.option("--set", "sets", multiple=True, metavar="SECTION.NAME=VALUE")
def params(config_path: str | None, sets: tuple[str, ...]) -> None:
    """Print every parameter in force, as TOML (a starting point for --config).

    \b
    Examples:
      fuzzyseg params > my.toml
      fuzzyseg params --set grid.cell_size=0.05 --config my.toml
    """
    cfg = load_config(config_path, sets)
    for section, values in cfg.to_dict().items():
        click.echo(f"[{section}]")
        for k, v in values.items():
            if isinstance(v, str):
                v = json.dumps(v)
            elif isinstance(v, bool):
                v = str(v).lower()
            elif isinstance(v, tuple | list):
                v = json.dumps(list(v))
            click.echo(f"{k} = {v}")
        click.echo("")


def _parse_size(text: str) -> float:
    """``"4G"``, ``"500M"``, ``"2.5GB"``, ``"1e9"`` -> bytes."""
    import re
    m = re.fullmatch(r"\s*([0-9]+(?:\.[0-9]*)?(?:[eE][+-]?[0-9]+)?)\s*([kKmMgGtT]?)[bB]?\s*",
                     text, flags=re.ASCII)
    if not m or float(m.group(1)) <= 0:
        raise FuzzysegError(f"--max-memory {text!r}: expected a positive size such as 4G or 500M")
    scale = {"": 1, "k": 2**10, "m": 2**20, "g": 2**30, "t": 2**40}[m.group(2).lower()]
    return float(m.group(1)) * scale


class Terminated(BaseException):
    """SIGTERM, raised in the main thread so that every ``finally`` (temporary files) runs."""


def _on_sigterm(signum: int, frame: object) -> None:
    raise Terminated


def _note(message: warnings.WarningMessage | Warning | str, category: type, filename: str,
          lineno: int, file: object = None, line: str | None = None) -> None:
    """Warnings from the library reach the terminal as one ``fuzzyseg: note:`` line each."""
    click.echo(f"fuzzyseg: note: {message}", err=True)


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the CLI, turning every error into one line and an exit status."""
    import numpy as np

    np.seterr(all="ignore")  # the code checks its numbers; no numpy warning is shown
    warnings.filterwarnings("ignore", category=RuntimeWarning)
    previous_show = warnings.showwarning
    warnings.showwarning = _note
    try:
        previous_term = signal.signal(signal.SIGTERM, _on_sigterm)
    except ValueError:  # not the main thread (e.g. called from a test runner's worker)
        previous_term = None
    try:
        return _run(argv)
    finally:
        warnings.showwarning = previous_show
        if previous_term is not None:
            signal.signal(signal.SIGTERM, previous_term)


def _run(argv: list[str] | None) -> int:
    try:
        status = cli.main(args=argv, prog_name="fuzzyseg", standalone_mode=False)
        if isinstance(status, int) and status:  # click.exceptions.Exit(status) in a command
            return status
    except FuzzysegError as exc:
        click.echo(f"fuzzyseg: error: {exc}", err=True)
        return 1
    except click.exceptions.UsageError as exc:
        msg = exc.format_message()
        cmd = exc.ctx.command_path if exc.ctx else "fuzzyseg"
        click.echo(f"fuzzyseg: usage error: {msg} (see '{cmd} --help')", err=True)
        return 2
    except click.ClickException as exc:
        click.echo(f"fuzzyseg: error: {exc.format_message()}", err=True)
        return 1
    except click.exceptions.Exit as exc:
        return exc.exit_code
    except click.exceptions.Abort:
        click.echo("fuzzyseg: interrupted", err=True)
        return 130
    except KeyboardInterrupt:
        click.echo("fuzzyseg: interrupted", err=True)
        return 130
    except Terminated:
        click.echo("fuzzyseg: terminated", err=True)
        return 143
    except BrokenPipeError:
        return 1
    except MemoryError:
        click.echo("fuzzyseg: error: out of memory; use a coarser grid (--set grid.cell_size) "
                   "or a smaller map", err=True)
        return 1
    except OSError as exc:  # the environment: permissions, a full disk, a folder in the way
        where = f"{exc.filename}: " if exc.filename else ""
        click.echo(f"fuzzyseg: error: {where}{exc.strerror or exc}", err=True)
        return 1
    except Exception as exc:  # a bug: still one line, the traceback on request
        if os.environ.get("FUZZYSEG_DEBUG"):
            raise
        click.echo(f"fuzzyseg: internal error: {type(exc).__name__}: {exc} "
                   "(set FUZZYSEG_DEBUG=1 for a traceback, and please report it)", err=True)
        return 3
    return 0


if __name__ == "__main__":
    sys.exit(main())

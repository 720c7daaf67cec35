"""Commands that localize: localize (one log, or a batch) and sweep."""

from __future__ import annotations

import dataclasses
import json
import signal
import sys
from pathlib import Path

import click

from ..errors import FuzzysegError
from ..io.configfile import load_config
from ..io.files import file_stem
from ..records import sensor_names
from .app import cli
from .options import (
    LOGS,
    SENSORS_HELP,
    _check_sensors,
    _compile_notice,
    _parse_size,
    _read_log,
    _refuse_same,
    _say,
    _sensors,
    _wanted,
    batch_options,
    common,
    salvage_option,
    topics,
)
from .progress import progress_for


def _initial_pose(text: str | None) -> tuple[float, float, float, float, float] | None:
    """``--initial-pose X,Y,THETA[,SIGMA_XY,SIGMA_THETA]`` -> the five numbers (σ default
    0.5 m and 0.26 rad), or ``None`` without the option."""
    if text is None:
        return None
    try:
        start = [float(v) for v in text.split(",")]
    except ValueError:
        start = []
    if len(start) not in (3, 5):
        raise FuzzysegError(f"--initial-pose {text!r}: expected "
                            "X,Y,THETA[,SIGMA_XY,SIGMA_THETA] (numbers)")
    return tuple(start + [0.5, 0.26][len(start) - 3:])  # type: ignore[return-value]


def _run_batch(jobs: list, n_jobs: int | None, scheduler: str | None, quiet: bool,
               as_json: bool, noun: str = "log", label: str = "localize"):  # noqa: ANN202
    """Run a batch (fuzzyseg_cli.batch): a line per log as it ends, errors on stderr."""
    from .. import batch

    progress = progress_for(label, quiet or as_json, counting=f"localizing {noun}s")
    ended = [0]
    progress(0, len(jobs))  # the ETA counts from the start of the batch

    def show(o: batch.Outcome) -> None:
        progress.suspend()
        if o.status == batch.FAILED:
            click.echo(f"fuzzyseg: error: {batch.describe(o)}", err=True)
        elif not as_json:
            _say(quiet, batch.describe(o))
        sys.stdout.flush()  # a line per log as it ends, also into a pipe
        if o.status != batch.INTERRUPTED:  # a log ended (done, up to date or failed)
            ended[0] += 1
            progress(ended[0], len(jobs))

    result = batch.run_jobs(jobs, workers=n_jobs, scheduler=scheduler, on_outcome=show)
    progress.close()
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
        from ..batch import localize_jobs, make_spec
        use = sensor_names(sensors, "--sensors") if sensors else ("laser", "sonar")
        spec = make_spec(cfg, use, map_path, scan_topic=scan_topic, odom_topic=odom_topic,
                         sonar_topic=sonar_topic, base_frame=base_frame)
        spec = dataclasses.replace(spec, inputs=not no_inputs,
                                   initial_pose=_initial_pose(initial_pose))
        jobs = localize_jobs(log_paths, out_dir or LOGS, spec, force)
        _end_batch(_run_batch(jobs, n_jobs, scheduler, quiet, as_json))
        return
    log_path = log_paths[0]
    start = _initial_pose(initial_pose)
    progress = progress_for("localize", quiet or as_json, counting="localizing cycle",
                            phase="reading the log")
    from ..budget import check_grid
    from ..io.results import write_results

    target = Path(out) if out else LOGS / f"{file_stem(log_path)}.localized.mcap"
    _refuse_same(target, log_path, map_path)
    line_map = None
    if map_path:  # before the log: a bad map is refused before the long read
        from ..io.cache import preload_blas_table
        from ..mapping import load_map
        preload_blas_table()  # a ROS map's tracing runs kernels (_compile_notice)
        line_map = load_map(map_path)
    log = _read_log(log_path, scan_topic, odom_topic, sonar_topic, base_frame,
                    _wanted(sensors), salvage)
    use = _sensors(sensors, log)
    if line_map is None:
        if log.line_map is None:
            raise FuzzysegError(f"{log_path}: the log carries no map.json; give --map MAP")
        line_map = log.line_map
    check_grid(line_map, cfg.grid)  # before the (slow) import of the loop and any allocation
    _compile_notice(quiet or as_json, progress)
    progress.phase("building the band index")  # until the first cycle has run
    from ..localize import localize as run_localization

    run = run_localization(log, line_map, cfg, use, progress=progress, initial_pose=start)
    run.run_info.source = str(log_path)
    if log_path != "-":  # the input's content, as a batch records it (io/provenance.py)
        from ..io.provenance import file_digest
        progress.phase("hashing the input")
        run.run_info.extra["input_sha256"] = file_digest(log_path)
    if "fuzzyseg.sim" not in log.metadata:  # a real log: the simulator's settings mean nothing
        run.run_info.config = {k: v for k, v in run.run_info.config.items()
                               if not k.startswith("sim.")}
    run.run_info.extra["base_frame"] = base_frame
    copy = {scan_topic: "/scan", sonar_topic: "/sonar", odom_topic: "/odom", "/tf": "/tf",
            "/tf_static": "/tf_static"}
    progress.phase("writing the results")
    write_results(target, run, odom=log.odom, inputs=None if no_inputs else log_path,
                  input_topics=copy, base_frame=base_frame, salvage=salvage)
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
    from ..batch import make_spec, sweep_jobs, sweep_settings
    from ..report.sweep import write_sweep

    fixed, settings = sweep_settings(config_path, sets)
    use = sensor_names(sensors, "--sensors")
    spec = make_spec(load_config(config_path, fixed), use, map_path, scan_topic=scan_topic,
                     odom_topic=odom_topic, sonar_topic=sonar_topic, base_frame=base_frame)
    jobs = sweep_jobs(log_paths, out, spec, config_path, fixed, settings, force)
    result = _run_batch(jobs, n_jobs, scheduler, quiet, as_json, "run", "sweep")
    written = write_sweep(out, [name for name, _ in settings[0]], result.outcomes)
    if not as_json:
        _say(quiet, "wrote " + ", ".join(str(p) for p in written))
    _end_batch(result, "run")

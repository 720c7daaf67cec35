"""Commands on maps: map (a fuzzy segment map from a log, or from a map_server map) and
export (TUM trajectories, map_server maps)."""

from __future__ import annotations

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
from .progress import progress_for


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
    from ..io.linemap import save_line_map

    progress = progress_for("map", quiet, counting="extracting and fusing segments",
                            phase="reading the map" if from_grid else "reading the log")
    cfg = load_config(config_path, sets)
    reference = None
    if from_grid:
        from ..mapping import load_ros_map
        if log_path:
            raise FuzzysegError("give either LOG or --from-grid, not both")
        target = Path(out) if out else LOGS / f"{Path(from_grid).stem}.map.json"
        _refuse_same(target, from_grid)
        if plot:
            _refuse_same(Path(plot), from_grid)
        progress.phase("tracing the map's walls")
        from ..io.cache import preload_blas_table
        preload_blas_table()  # the tracing runs kernels (a few, no compile notice for them)
        line_map = load_ros_map(from_grid)
    else:
        if not log_path:
            raise FuzzysegError("missing LOG (or --from-grid MAP.yaml); see fuzzyseg map --help")
        target = Path(out) if out else LOGS / f"{file_stem(log_path)}.map.json"
        est_path = poses.split(":", 1)[1] if poses.startswith("estimate:") else None
        _refuse_same(target, log_path, est_path)
        if plot:
            _refuse_same(Path(plot), log_path, est_path)
        log = _read_log(log_path, scan_topic, odom_topic, sonar_topic, base_frame,
                        _wanted(sensors), salvage)
        # imported once the log is read: numba's import (~0.5 s) would otherwise come
        # before a damaged log's one-line refusal, and a progress line with it
        from ..fusion import build_global_map

        use = _sensors(sensors, log)
        _compile_notice(quiet, progress)
        reference = log.line_map
        if poses == "ground_truth":
            if log.ground_truth is None:
                raise FuzzysegError(f"{log_path}: no /ground_truth; use --poses odometry "
                                    "or --poses estimate:RES.mcap")
            track = log.ground_truth
        elif poses == "odometry":
            track = log.odom
        elif poses.startswith("estimate:"):
            from ..io.results import read_results
            from ..records import PoseTrack
            progress.phase("reading the estimates")
            run = read_results(poses.split(":", 1)[1])
            est = run.estimates
            track = PoseTrack(est.stamps_ns, est.poses, frame_id="map")
        else:
            raise FuzzysegError(f"--poses {poses!r}: use ground_truth, odometry or "
                                "estimate:RES.mcap")
        line_map = build_global_map(log, track, cfg, use, progress=progress)
    if len(line_map) == 0:
        raise FuzzysegError(f"{from_grid or log_path}: no walls found, so no map was written")
    save_line_map(line_map, target)
    _say(quiet, f"wrote {target} ({len(line_map)} segments, {line_map.lengths.sum():.1f} m)")
    if plot:
        from ..report.mapplot import plot_segment_map
        progress.phase("drawing the map")
        plot_segment_map(line_map, plot, reference=reference, title=target.stem)
        _say(quiet, f"wrote {plot}")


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
    from ..io.logs import read_track
    from ..report.metrics import write_tum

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

    Every segment becomes occupied cells, in a gray level per material (wall 0, glass 40,
    dark 80, named in the YAML's fuzzyseg_materials key, which map_server ignores and
    fuzzyseg reads back); the rest of the map's bounds (plus 0.5 m) is free.

    \b
    Examples:
      fuzzyseg export map logs/office-seed0.map.json --out floor.yaml
      fuzzyseg export map fuzzyseg_cli/worlds/office.json --out office.yaml --resolution 0.1
    """
    from ..io.rosmap import write_ros_map
    from ..mapping import load_map

    if not resolution > 0:
        raise FuzzysegError("--resolution must be positive")
    cells, origin = load_map(map_path).rasterise_materials(resolution)
    pgm = write_ros_map(out, cells, origin, resolution)
    _say(quiet, f"wrote {out} and {pgm} ({cells.shape[1]} x {cells.shape[0]} cells of "
                f"{resolution:g} m)")

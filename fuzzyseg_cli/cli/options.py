"""Options and helpers shared by the commands: sensors, topics, --config/--set/--quiet,
the output checks, the log reader, the batch options."""

from __future__ import annotations

import os
import re
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import click

from ..errors import FuzzysegError
from ..records import sensor_names

if TYPE_CHECKING:
    from .progress import Progress

LOGS = Path("logs")
MIN_FREE_BYTES = 1 << 20  # an output folder with less free space is refused before any work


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
    from ..io.logs import read_log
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
    from ..io.atomic import _hold_sigterm, _release_sigterm

    held = _hold_sigterm()  # the probe is never left behind by a SIGTERM
    try:  # a full disk, or a file system that takes no files (/proc), before any work
        free = shutil.disk_usage(folder).free
        fd, probe = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".probe", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        _release_sigterm(held)
        raise FuzzysegError(f"{target}: cannot write ({exc.strerror or exc})") from None
    _release_sigterm(held)
    if free < MIN_FREE_BYTES:
        raise FuzzysegError(f"{target}: cannot write (No space left on device: "
                            f"{free} bytes free in {folder})")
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


def _compile_notice(quiet: bool, progress: Progress | None = None) -> None:
    """One line on stderr when this run must compile the numeric kernels first. The
    commands that run kernels call this once their inputs are read and checked (so that a
    refused input stays one line) and before the first kernel; it also preloads the BLAS
    table numba's first kernel call checks for (io/cache.preload_blas_table). ``progress``:
    the running reporter, whose terminal line is cleared first."""
    from ..io.cache import compiled_code_cached, preload_blas_table

    preload_blas_table()

    folder = os.environ.get("NUMBA_CACHE_DIR")
    if not quiet and folder and not compiled_code_cached(Path(folder)):
        if progress is not None:
            progress.suspend()
        click.echo("fuzzyseg: compiling the numeric kernels (once; later runs reuse them from "
                   f"{folder})", err=True)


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


def _parse_size(text: str) -> float:
    """``"4G"``, ``"500M"``, ``"2.5GB"``, ``"1e9"`` -> bytes."""
    m = re.fullmatch(r"\s*([0-9]+(?:\.[0-9]*)?(?:[eE][+-]?[0-9]+)?)\s*([kKmMgGtT]?)[bB]?\s*",
                     text, flags=re.ASCII)
    if not m or float(m.group(1)) <= 0:
        raise FuzzysegError(f"--max-memory {text!r}: expected a positive size such as 4G or 500M")
    scale = {"": 1, "k": 2**10, "m": 2**20, "g": 2**30, "t": 2**40}[m.group(2).lower()]
    return float(m.group(1)) * scale



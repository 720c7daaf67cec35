"""The ``fuzzyseg`` command line: parse, call the library, report what was written.

Every command prints the files it wrote. Errors a user can cause come out as one line
on stderr (``fuzzyseg: error: ...``) with exit status 1; usage errors exit with 2.
The commands live in this package's modules, one per group (docs/ARCHITECTURE.md):
``logs`` (simulate, import, info, segments), ``maps`` (map, export), ``localize``
(localize, sweep) and ``report`` (report, params); ``options`` holds what they share.
"""

from __future__ import annotations

import os
import signal
import warnings

import click

from ..errors import FuzzysegError
from . import localize, logs, maps, report  # noqa: F401 - registers the commands
from .app import cli

__all__ = ["cli", "main"]


class Terminated(BaseException):
    """SIGTERM, raised in the main thread so that every ``finally`` (temporary files) runs."""


def _on_sigterm(signum: int, frame: object) -> None:
    raise Terminated


def _note(message: warnings.WarningMessage | Warning | str, category: type, filename: str,
          lineno: int, file: object = None, line: str | None = None) -> None:
    """Warnings from the library reach the terminal as one ``fuzzyseg: note:`` line each."""
    click.echo(f"fuzzyseg: note: {message}", err=True)


# glibc's mallopt parameters and the values the CLI sets (docs/formats.md "Memory")
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_MMAP_THRESHOLD = 32 << 20  # B, the largest glibc accepts on 64-bit systems
_TRIM_THRESHOLD = 256 << 20  # B


def _tune_allocator() -> None:
    """Keep freed blocks of up to 32 MiB in the process instead of handing them back to the
    system on every ``free`` (glibc only; elsewhere nothing happens). A cycle allocates and
    frees the same grid-sized arrays again and again; with glibc's defaults each came back
    as fresh pages from the kernel: Intel's ``localize`` took 670 k page faults and 2.0 s
    of system CPU, 30 k and 0.2 s with this, at the same peak memory (docs/formats.md
    "Memory")."""
    import ctypes
    import sys

    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(None)
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # not glibc (musl has no mallopt)
        return
    mallopt(_M_MMAP_THRESHOLD, _MMAP_THRESHOLD)
    mallopt(_M_TRIM_THRESHOLD, _TRIM_THRESHOLD)


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the CLI, turning every error into one line and an exit status."""
    _tune_allocator()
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

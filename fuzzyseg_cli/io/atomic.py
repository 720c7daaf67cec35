"""Write outputs to a temporary file beside the target and rename it at the end.

A failure (an exception, Ctrl-C, SIGTERM turned into an exception by the CLI) leaves no
half-written output behind and an existing output untouched. Operating-system errors
(permissions, a full disk, a folder in the way) become one :class:`FuzzysegError` naming
the target.
"""

from __future__ import annotations

import contextlib
import os
import signal
import tempfile
from collections.abc import Iterator
from pathlib import Path

from ..errors import FuzzysegError


def _hold_sigterm() -> bool:
    """Block SIGTERM in this thread (where the platform allows); True when blocked. The
    CLI's other threads block it for good, so a blocked signal waits here."""
    if not hasattr(signal, "pthread_sigmask"):
        return False
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM})
    return True


def _release_sigterm(held: bool) -> None:
    """Unblock SIGTERM; a signal that came meanwhile is delivered now."""
    if held:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGTERM})


def _cannot_write(target: Path, exc: OSError) -> FuzzysegError:
    return FuzzysegError(f"{target}: cannot write ({exc.strerror or exc})")


@contextlib.contextmanager
def atomic_path(target: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path in the target's folder; rename it onto ``target`` on success."""
    target = Path(target)
    if target.is_dir():
        raise FuzzysegError(f"{target}: is a folder; give a file name for the output")
    if target.exists() and not target.is_file():  # a device or FIFO is never replaced
        raise FuzzysegError(f"{target}: not a regular file; give a file name for the output")
    # SIGTERM (turned into an exception by the CLI) is held back while the temporary file is
    # made, so that it cannot land between its creation and the ``try`` that removes it
    held = _hold_sigterm()
    try:
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".part",
                                       dir=target.parent)
            os.close(fd)
        except OSError as exc:
            raise _cannot_write(target, exc) from None
        tmp_path = Path(tmp)
    except BaseException:
        _release_sigterm(held)
        raise
    try:
        _release_sigterm(held)
        yield tmp_path
        if tmp_path.is_file():  # mkstemp makes 0600; give the file the usual umask mode
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp_path, 0o666 & ~umask)
        os.replace(tmp_path, target)
    except OSError as exc:
        raise _cannot_write(target, exc) from None
    finally:
        with contextlib.suppress(OSError):
            tmp_path.unlink(missing_ok=True)


def write_text_atomic(target: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``target`` atomically (UTF-8)."""
    with atomic_path(target) as tmp:
        tmp.write_text(text, encoding="utf-8")

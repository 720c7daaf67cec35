"""Progress of a long command on stderr, from a background thread.

Nothing is shown during the first moment of a command (until 0.8 s after the process
started, at least 0.3 s; 0.7 s when the CLI runs inside a longer-lived process, and in
either case not before the process has used 0.7 s of CPU, unless 2.5 s have gone by), so
that an input refused at once stays one line on stderr, even on a busy machine. From then on:

* on a terminal, one line redrawn in place: the phase (``reading the log``, ``building the
  band index``...), or for a counted phase a bar, ``done/total`` and an ETA;
* otherwise (a pipe, a file), a line as the first delay ends, a line when a new phase has
  run for ``PHASE_LINE`` s, a line every ``period`` s, and a last one when a counted phase
  ends, e.g. ``localize: localizing cycle 120/601 (20 %), ETA 12 s``.

``--quiet`` (and ``--json``) silence it. A command uses it as a context manager, so that
the thread is stopped and a terminal's line is cleared before any error is printed.
"""

from __future__ import annotations

import signal
import sys
import threading
import time
from types import TracebackType

FIRST = 0.7  # s after the reporter starts before anything is shown
FIRST_SINCE_START = 0.8  # s: in a fresh process, the first line this long after it started
FIRST_MIN = 0.3  # s: ... but never sooner than this after the reporter starts
FIRST_CPU = 0.7  # s of the process's CPU before the first line (a fresh process counts its
#                  start-up), so that on a loaded machine a refused input still stays one line
FIRST_LATEST = 2.5  # s: the first line comes by then even if the process waits on I/O
PHASE_LINE = 0.5  # s into a new phase before its line (off a terminal)
TICK = 0.1  # s between the thread's looks at the state


def process_age() -> float | None:
    """Seconds since this process started (Linux ``/proc``), or ``None`` if unknown."""
    import os

    try:
        with open("/proc/self/stat", "rb") as f:
            fields = f.read().rsplit(b")", 1)[1].split()
        with open("/proc/uptime", "rb") as f:
            uptime = float(f.read().split()[0])
        return uptime - int(fields[19]) / os.sysconf("SC_CLK_TCK")  # field 22: starttime
    except (OSError, ValueError, IndexError):
        return None


def first_delay() -> float:
    """How long a new reporter stays silent: in a process started just now (the ``fuzzyseg``
    command), until ``FIRST_SINCE_START`` s after its start, so that the interpreter's own
    start-up counts; otherwise (the CLI called in a long-lived process) ``FIRST``."""
    age = _fresh_age()
    return FIRST if age is None else max(FIRST_MIN, FIRST_SINCE_START - age)


def _fresh_age() -> float | None:
    """The process's age [s] when it started just now (under 2 s: the ``fuzzyseg``
    command), else ``None`` (unknown, or the CLI called in a long-lived process)."""
    age = process_age()
    return age if age is not None and 0.0 <= age < 2.0 else None


class Progress:
    """``Progress(label, quiet, counting=...)``: call ``phase(text)`` as the command moves
    on, and the object itself as ``progress(done, total)`` (the library's callback); the
    first call switches to the counted phase ``counting``."""

    def __init__(self, label: str, quiet: bool, counting: str = "", period: float = 5.0,
                 phase: str = "working", first: float | None = None) -> None:
        self.label, self.counting, self.period = label, counting, period
        self.enabled = not quiet
        self.tty = sys.stderr.isatty()
        self.start = time.monotonic()
        self.first = first_delay() if first is None else first
        # by default the silence also lasts until the process has done FIRST_CPU s of work
        # (a machine shared with other jobs stretches the wall time of a quick refusal)
        self._cpu_first = FIRST_CPU if first is None else 0.0
        # ... counted from the process's start when it started just now, else from here
        self._cpu0 = 0.0 if first is None and _fresh_age() is not None else time.process_time()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._phase = phase
        self._phase_t = self.start
        self._count: tuple[int, int] | None = None  # (done, total) of a counted phase
        self._origin: tuple[float, int] | None = None  # (time, done) of its first call
        self._shown = False  # a line was written (off a terminal) or drawn (on one)
        self._phase_shown = False
        self._last = 0.0  # time of the last line
        self._drawn = False  # a terminal line is on screen
        self._thread: threading.Thread | None = None
        if self.enabled:
            self._thread = threading.Thread(target=self._watch, name="fuzzyseg-progress",
                                            daemon=True)
            self._thread.start()

    # --- what the command tells it -------------------------------------------------------

    def phase(self, text: str) -> None:
        """A new phase of work, without a count (e.g. ``"reading the log"``)."""
        with self._lock:
            self._set_phase(text)

    def _set_phase(self, text: str) -> None:
        self._phase, self._phase_t = text, time.monotonic()
        self._count = self._origin = None
        self._phase_shown = False

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled:
            return
        with self._lock:
            if self._count is None and self.counting:
                self._set_phase(self.counting)
            if self._origin is None:
                self._origin = (time.monotonic(), done)
            self._count = (done, total)
            if done >= total and not self.tty and self._shown:
                self._line()  # the counted phase's last line

    def close(self) -> None:
        """Stop the thread; clear a terminal's line."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join()
        with self._lock:
            self._clear()

    def suspend(self) -> None:
        """Clear a terminal's line so that the caller can print (it is redrawn next tick)."""
        with self._lock:
            self._clear()

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    # --- what it shows -------------------------------------------------------------------

    def text(self, now: float | None = None) -> str:
        """The current state as one line (without the label), e.g.
        ``localizing cycle 120/601 (20 %), ETA 12 s`` or ``reading the log (3 s)``."""
        now = time.monotonic() if now is None else now
        if self._count is None:
            return f"{self._phase} ({now - self._phase_t:.0f} s)"
        done, total = self._count
        pct = 100 * done / total if total else 100.0
        out = f"{self._phase} {done}/{total} ({pct:.0f} %)"
        eta = self._eta(now)
        return out + (f", ETA {eta:.0f} s" if eta is not None else "")

    def _eta(self, now: float) -> float | None:
        if self._count is None or self._origin is None:
            return None
        done, total = self._count
        t0, d0 = self._origin
        if done >= total or done <= d0 or now <= t0:
            return None
        return (total - done) * (now - t0) / (done - d0)

    def _bar(self, now: float) -> str:
        if self._count is None:
            return f"{self.label}: {self._phase} ..."
        done, total = self._count
        frac = done / total if total else 1.0
        eta = self._eta(now)
        tail = f" ETA {eta:.0f} s" if eta is not None else ""
        return (f"{self.label}: {self._phase} [{'#' * int(30 * frac):<30}] {done}/{total}"
                + tail)

    def _line(self) -> None:
        now = time.monotonic()
        sys.stderr.write(f"{self.label}: {self.text(now)}\n")
        sys.stderr.flush()
        self._shown = self._phase_shown = True
        self._last = now

    def _clear(self) -> None:
        if self._drawn:
            sys.stderr.write("\r\033[K")
            sys.stderr.flush()
            self._drawn = False

    def _silent(self, now: float) -> bool:
        """Still in the first moment: before ``first``, or (by default) before the process
        has used ``FIRST_CPU`` s of CPU, unless ``FIRST_LATEST`` s have gone by."""
        waited = now - self.start
        if waited < self.first:
            return True
        return (waited < FIRST_LATEST
                and time.process_time() - self._cpu0 < self._cpu_first)

    def _watch(self) -> None:
        if hasattr(signal, "pthread_sigmask"):  # signals go to the main thread, never here
            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM, signal.SIGINT})
        while not self._stop.wait(TICK):
            now = time.monotonic()
            if self._silent(now):
                continue
            with self._lock:
                if self._stop.is_set():
                    return
                if self.tty:
                    sys.stderr.write("\r\033[K" + self._bar(now))
                    sys.stderr.flush()
                    self._drawn = self._shown = True
                elif (not self._shown or now - self._last >= self.period
                      or (not self._phase_shown and now - self._phase_t >= PHASE_LINE)):
                    self._line()


def progress_for(label: str, quiet: bool, **kwargs: object) -> Progress:
    """A :class:`Progress` for the running click command, closed when the command ends
    (normally or by an error, before the error is printed)."""
    import click

    progress = Progress(label, quiet, **kwargs)  # type: ignore[arg-type]
    ctx = click.get_current_context(silent=True)
    if ctx is not None:
        ctx.call_on_close(progress.close)
    return progress

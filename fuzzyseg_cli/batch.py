"""Many logs in one command: serially, on worker processes of this machine, or on a Dask
cluster (``fuzzyseg localize LOG LOG ...``, ``fuzzyseg sweep``; docs/scale.md).

A :class:`Job` names one log, its output and the parameters; :func:`run_job` does the whole
job where it runs (reads the log from its path, localizes, writes the result beside the
others, scores it for a sweep) and returns a small :class:`Outcome`. Nothing large travels
between the caller and the workers: paths, the parameters, a line map given by ``--map``,
and the outcome's few numbers.

Three ways to run the same jobs (:func:`run_jobs`), with the same results:

* serial, in this process (no ``--jobs``, no ``--scheduler``);
* ``jobs=N``: a pool of N worker processes on this machine
  (:class:`concurrent.futures.ProcessPoolExecutor`, started with ``spawn``);
* ``scheduler="tcp://HOST:PORT"``: the workers of a running Dask cluster
  (:class:`distributed.Client`); every path must be reachable by every worker.

Failures stay with their log: a job's error becomes its outcome's one-line message.
A result records the SHA-256 of its input, of its parameters and the fuzzyseg version
(``input_sha256``, ``params_sha256``, ``fuzzyseg_version`` in ``fuzzyseg.run``); a job whose
result already records the same three is skipped unless ``force``. Ctrl-C or SIGTERM sets a
cancel flag that the workers check every cycle (on a cluster, every
:data:`CANCEL_POLL_S`; a local pool's workers are also sent SIGTERM by process id):
running jobs stop before writing, queued ones do not start, and the outcomes so far come
back marked ``interrupted``. A local worker that dies fails only the log that kills it
(see :func:`_run_pool`).
"""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import json
import math
import multiprocessing
import os
import signal
import threading
import time
import traceback
import uuid
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures import as_completed as futures_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path

from . import __version__
from .config import Config
from .errors import FuzzysegError
from .io.configfile import load_config
from .io.files import file_stem
from .io.provenance import file_digest, read_run_metadata
from .linemap import LineMap
from .records import LaserScans, LocalizationRun

# fuzzyseg.run metadata keys that measure time: they differ between any two runs of the same job
TIMING_KEYS = frozenset({"cpu_s", "wall_s", "ms_per_cycle_global", "ms_per_cycle_tracking"})
PROVENANCE_KEYS = ("input_sha256", "params_sha256", "fuzzyseg_version")
CANCEL_POLL_S = 0.5  # s, how often a job on a Dask worker asks whether to stop
RESULT_SUFFIX = ".localized.mcap"

DONE, SKIPPED, FAILED, INTERRUPTED = "done", "up to date", "failed", "interrupted"


class Interrupted(Exception):  # noqa: N818 - a state, not an error
    """Raised inside a job when the batch was told to stop."""


@dataclass(frozen=True)
class RunSpec:
    """How to localize, everything but the log: parameters, sensors, topic options
    (``read_log`` keywords) and the line map of ``--map`` (``None``: each log's own)."""

    config: Config
    sensors: tuple[str, ...] = ("laser", "sonar")
    topics: tuple[tuple[str, str], ...] = ()
    line_map: LineMap | None = None
    inputs: bool = True  # copy the log's /scan, /sonar, /odom, /tf, /tf_static into results
    # --initial-pose (x [m], y [m], θ [rad], σ_xy [m], σ_θ [rad]) of every log, or ignorance
    initial_pose: tuple[float, float, float, float, float] | None = None

    def digest(self) -> str:
        """SHA-256 (hex) of everything here that changes a result."""
        spec = {"config": self.config.flat(), "sensors": list(self.sensors),
                "topics": [list(t) for t in self.topics],
                "map": None if self.line_map is None else self.line_map.to_json()}
        if self.initial_pose is not None:  # absent otherwise: earlier results stay current
            spec["initial_pose"] = list(self.initial_pose)
        text = json.dumps(spec, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()


@dataclass(frozen=True)
class Job:
    """One log to localize: absolute paths, the spec, and for a sweep its setting."""

    log: str
    output: str
    spec: RunSpec
    params_sha256: str
    force: bool = False
    setting: tuple[tuple[str, str], ...] = ()  # sweep: (section.name, value text)
    score: bool = False  # sweep: also compute the sweep row's metrics


@dataclass
class Outcome:
    """What a job sends back (small): status, one-line message, a few numbers."""

    log: str
    output: str
    status: str
    message: str = ""
    cycles: int | None = None
    converged_at_s: float | None = None
    cpu_s: float | None = None
    wall_s: float = 0.0  # s, the whole job on its worker (hash, read, localize, write)
    job_cpu_s: float = 0.0  # s, CPU time of the worker process over the whole job
    worker: str = ""
    setting: tuple[tuple[str, str], ...] = ()
    metrics: dict | None = None


@dataclass
class BatchResult:
    """Every job's outcome in the jobs' order (``interrupted`` for those never run)."""

    outcomes: list[Outcome]
    wall_s: float
    workers: int
    interrupted: bool = False
    signal: int | None = None  # the signal that interrupted it (SIGINT, SIGTERM)

    def count(self, status: str) -> int:
        return sum(o.status == status for o in self.outcomes)

    @property
    def failed(self) -> int:
        return self.count(FAILED)


# --- planning ---------------------------------------------------------------------------

def make_spec(config: Config, sensors: tuple[str, ...], map_path: str | None = None,
              **topics: str) -> RunSpec:
    """The spec of a batch: ``map_path`` (``--map``) is read here, once, for every job;
    ``topics`` are ``read_log``'s topic and frame keywords."""
    line_map = None
    if map_path:
        from .mapping import load_map
        line_map = load_map(map_path)
    return RunSpec(config, tuple(sensors), tuple(sorted(topics.items())), line_map)


def check_stems(logs: Sequence[str | os.PathLike[str]]) -> None:
    """Refuse two inputs whose results would share a name (same stem)."""
    seen: dict[str, str] = {}
    for log in logs:
        stem = file_stem(log)
        if stem in seen:
            raise FuzzysegError(f"{seen[stem]} and {log} have the same name {stem!r}: their "
                                f"results would overwrite each other; rename one")
        seen[stem] = str(log)


def localize_jobs(logs: Sequence[str], out_dir: str | os.PathLike[str], spec: RunSpec,
                  force: bool = False) -> list[Job]:
    """One job per log, writing ``out_dir/<stem>.localized.mcap``; paths made absolute."""
    check_stems(logs)
    out = Path(out_dir).absolute()
    digest = spec.digest()
    return [Job(str(Path(log).absolute()), str(out / f"{file_stem(log)}{RESULT_SUFFIX}"), spec,
                digest, force) for log in logs]


def split_values(text: str) -> list[str]:
    """``"a,b,[1,2],c"`` -> ``["a", "b", "[1,2]", "c"]``: commas outside brackets split."""
    parts, depth, cur = [], 0, []
    for ch in text:
        if ch in "[(":
            depth += 1
        elif ch in "])":
            depth -= 1
        if ch == "," and depth == 0:
            parts.append("".join(cur).strip())
            cur = []
        else:
            cur.append(ch)
    parts.append("".join(cur).strip())
    if depth != 0 or any(not p for p in parts):
        raise FuzzysegError(f"--set value {text!r}: empty value or unbalanced brackets")
    return parts


def sweep_settings(config_path: str | None, sets: Sequence[str]
                   ) -> tuple[list[str], list[tuple[tuple[str, str], ...]]]:
    """The swept parameter names and the Cartesian product of their values.

    A ``--set section.name=v1,v2,...`` with several values is swept; with one it is fixed
    for every run. A tuple parameter's values are written in brackets
    (``sim.laser_mount=[0.2,0,0],[0.1,0,0]``); without brackets the whole text is one
    tuple, as in ``--set``. Every combination is checked here, before any work.
    """
    defaults = Config()
    names: list[str] = []
    values: list[list[str]] = []
    fixed: list[str] = []
    for item in sets:
        key, sep, text = item.partition("=")
        section, dot, name = key.strip().partition(".")
        if not sep or not dot or not name:
            raise FuzzysegError(f"--set {item!r}: expected section.name=v1,v2,...")
        default = getattr(getattr(defaults, section, None), name, None)
        is_tuple = isinstance(default, tuple)
        vals = split_values(text) if (not is_tuple or "[" in text) else [text.strip()]
        if len(vals) == 1:
            fixed.append(f"{key.strip()}={vals[0]}")
        elif key.strip() in names:
            raise FuzzysegError(f"--set {key.strip()} is swept twice")
        else:
            names.append(key.strip())
            values.append(vals)
    if not names:
        raise FuzzysegError("sweep: no --set with several values (e.g. --set grid.cell_size="
                            "0.1,0.15)")
    settings = [tuple(zip(names, combo, strict=True)) for combo in itertools.product(*values)]
    for setting in settings:  # one line naming the bad value, before any work
        load_config(config_path, [*fixed, *(f"{k}={v}" for k, v in setting)])
    return fixed, settings


def sweep_jobs(logs: Sequence[str], out_dir: str | os.PathLike[str], spec: RunSpec,
               config_path: str | None, fixed: Sequence[str],
               settings: Sequence[tuple[tuple[str, str], ...]], force: bool = False
               ) -> list[Job]:
    """One job per log and setting, writing ``out_dir/runs/<stem>.s<k>.localized.mcap``."""
    check_stems(logs)
    runs = Path(out_dir).absolute() / "runs"
    jobs = []
    for log in logs:
        for k, setting in enumerate(settings):
            cfg = load_config(config_path, [*fixed, *(f"{n}={v}" for n, v in setting)])
            s = RunSpec(cfg, spec.sensors, spec.topics, spec.line_map)
            jobs.append(Job(str(Path(log).absolute()),
                            str(runs / f"{file_stem(log)}.s{k}{RESULT_SUFFIX}"), s, s.digest(),
                            force, setting, score=True))
    return jobs


# --- one job, wherever it runs ----------------------------------------------------------

def _never() -> bool:
    return False


def _converged_at(run: LocalizationRun) -> float | None:
    from .report.metrics import log_start_ns

    conv = run.estimates.converged.nonzero()[0]
    return float((run.estimates.stamps_ns[conv[0]] - log_start_ns(run)) / 1e9) if len(conv) \
        else None


def score_run(run: LocalizationRun, scans: LaserScans | None) -> dict:
    """The sweep row's metrics of a run (report/metrics.py), with the scan fit of ``scans``."""
    from .report.metrics import run_metrics, scan_fit

    m = run_metrics(run)
    est = run.estimates
    fit = scan_fit(scans, est.stamps_ns, est.poses, est.converged, run.line_map)
    pe, he = m["position_error_m"], m["heading_error_deg"]
    return {"converged": m["converged"], "converged_at_s": m["convergence_time_s"],
            "position_mean_m": pe["mean"], "position_max_m": pe["max"],
            "position_p95_m": pe["p95"], "heading_mean_deg": he["mean"],
            "heading_max_deg": he["max"], "box_containment": m["box_containment"],
            "cpu_s": m["cpu_s"], "scan_fit.within_10cm": fit["within_10cm"],
            "scan_fit.median_m": fit["median_m"]}


def run_job(job: Job, cancelled: Callable[[], bool] = _never) -> Outcome:
    """Do one job here: skip it if its result is up to date, else read the log, localize,
    write the result atomically; score it for a sweep. Errors become the outcome's message;
    ``cancelled()`` is asked every cycle, and a True stops the job before it writes."""
    from .io.cache import preload_blas_table
    from .io.logs import read_log
    from .io.results import read_results, write_results
    from .localize import localize

    preload_blas_table()  # before the worker's first kernel call (io/cache.py)
    t0, c0 = time.perf_counter(), time.process_time()
    out = Outcome(job.log, job.output, FAILED, setting=job.setting,
                  worker=f"{os.uname().nodename}:{os.getpid()}")
    try:
        if cancelled():
            raise Interrupted
        try:
            digest = file_digest(job.log)
        except FileNotFoundError:
            raise FuzzysegError(f"{job.log}: no such file or folder") from None
        except OSError as exc:
            raise FuzzysegError(f"{job.log}: cannot read ({exc.strerror or exc})") from None
        provenance = {"input_sha256": digest, "params_sha256": job.params_sha256,
                      "fuzzyseg_version": __version__}
        topics = dict(job.spec.topics)
        old = None if job.force else read_run_metadata(job.output)
        if old is not None and all(old.get(k) == v for k, v in provenance.items()):
            out.status = SKIPPED
            out.cycles = int(old["cycles"]) if old.get("cycles", "").isdigit() else None
            out.cpu_s = _float(old.get("cpu_s"))
            if job.score:
                run = read_results(job.output)
                out.metrics = score_run(run, read_log(job.log, **topics).scans)
                out.converged_at_s = out.metrics["converged_at_s"]
            return out
        log = read_log(job.log, **topics)
        line_map = job.spec.line_map if job.spec.line_map is not None else log.line_map
        if line_map is None:
            raise FuzzysegError(f"{job.log}: the log carries no map.json; give --map MAP")

        def progress(done: int, total: int) -> None:
            if cancelled():
                raise Interrupted

        run = localize(log, line_map, job.spec.config, job.spec.sensors, progress=progress,
                       initial_pose=job.spec.initial_pose)
        if cancelled():
            raise Interrupted
        run.run_info.source = job.log
        run.run_info.extra.update(provenance)
        base = topics.get("base_frame", "base_link")
        run.run_info.extra["base_frame"] = base
        copy = {topics.get("scan_topic", "/scan"): "/scan",
                topics.get("sonar_topic", "/sonar"): "/sonar",
                topics.get("odom_topic", "/odom"): "/odom", "/tf": "/tf",
                "/tf_static": "/tf_static"}
        write_results(job.output, run, odom=log.odom,
                      inputs=job.log if job.spec.inputs else None, input_topics=copy,
                      base_frame=base)
        out.status = DONE
        out.cycles = len(run.estimates)
        out.converged_at_s = _converged_at(run)
        out.cpu_s = run.run_info.cpu_s
        if job.score:
            out.metrics = score_run(run, log.scans)
    except Interrupted:
        out.status = INTERRUPTED
    except FuzzysegError as exc:
        out.message = str(exc)
    except MemoryError:
        out.message = "out of memory"
    except Exception as exc:  # a bug: still contained to this log, in one line
        out.message = f"internal error: {type(exc).__name__}: {exc}"
        if os.environ.get("FUZZYSEG_DEBUG"):  # the worker's traceback, on request
            out.message += "\n" + traceback.format_exc()
    finally:
        out.wall_s = time.perf_counter() - t0
        out.job_cpu_s = time.process_time() - c0
    return out


def _float(text: str | None) -> float | None:
    try:
        v = float(text)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


# --- worker processes on this machine ---------------------------------------------------

_CANCEL = None  # the pool's shared cancel flag, in each worker process
_STARTED = None  # shared flags: job i has started on a worker


_IN_JOB = False  # a worker is running a job (its SIGTERM then stops the job first)


def _worker_sigterm(signum, frame) -> None:  # noqa: ANN001
    if not _IN_JOB:
        os._exit(128 + signal.SIGTERM)
    raise Terminated


def _init_pool_worker(cancel, started, pids) -> None:  # noqa: ANN001
    global _CANCEL, _STARTED
    _CANCEL, _STARTED = cancel, started
    with pids.get_lock():  # tell the parent which process to stop on Ctrl-C
        slot = next((k for k in range(len(pids)) if pids[k] == 0), None)
        if slot is not None:
            pids[slot] = os.getpid()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides; it sets the flag
    signal.signal(signal.SIGTERM, _worker_sigterm)  # stop: clean up, then end the process


def _pool_job(i: int, job: Job) -> Outcome:
    global _IN_JOB
    _STARTED[i] = 1
    _IN_JOB = True
    try:
        return run_job(job, _CANCEL.is_set)
    except KeyboardInterrupt:  # SIGTERM: the job has cleaned up; the process must end too,
        os._exit(128 + signal.SIGTERM)  # or a broken pool would wait for it forever
    finally:
        _IN_JOB = False


# --- workers of a Dask cluster ----------------------------------------------------------

def _dask_job(job: Job, event_name: str) -> Outcome:
    from distributed import Event

    flag = Event(event_name)
    last = [-math.inf, False]

    def cancelled() -> bool:
        now = time.monotonic()
        if not last[1] and now - last[0] >= CANCEL_POLL_S:
            last[0] = now
            last[1] = bool(flag.is_set())
        return last[1]

    return run_job(job, cancelled)


# --- running a batch --------------------------------------------------------------------

class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C's KeyboardInterrupt so that the same cleanup runs."""


def _raise_interrupt(signum, frame) -> None:  # noqa: ANN001
    raise Terminated


@contextlib.contextmanager
def _sigterm_interrupts() -> Iterator[None]:
    """In the main thread, SIGTERM raises KeyboardInterrupt like Ctrl-C does."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def run_jobs(jobs: Sequence[Job], *, workers: int | None = None, scheduler: str | None = None,
             on_outcome: Callable[[Outcome], None] | None = None) -> BatchResult:
    """Run ``jobs`` serially (neither option), on ``workers`` local processes, or on the
    Dask cluster at ``scheduler``; ``on_outcome`` sees each outcome as it arrives."""
    if workers is not None and scheduler is not None:
        raise FuzzysegError("give either --jobs or --scheduler, not both")
    if workers is not None and workers < 1:
        raise FuzzysegError("--jobs must be at least 1")
    jobs = list(jobs)
    outcomes: list[Outcome | None] = [None] * len(jobs)

    def record(i: int, outcome: Outcome) -> None:
        outcomes[i] = outcome
        if on_outcome is not None:
            on_outcome(outcome)

    t0 = time.perf_counter()
    interrupted = False
    signum = None
    n_workers = [1]  # set by the runner as soon as it knows
    with _sigterm_interrupts():
        try:
            if scheduler is not None:
                _run_dask(jobs, scheduler, record, n_workers)
            elif workers is not None:
                n_workers[0] = min(workers, max(len(jobs), 1))
                _run_pool(jobs, n_workers[0], record)
            else:
                for i, job in enumerate(jobs):
                    try:
                        record(i, run_job(job))
                    except KeyboardInterrupt:
                        record(i, Outcome(job.log, job.output, INTERRUPTED, setting=job.setting))
                        raise
        except KeyboardInterrupt as exc:
            interrupted = True
            signum = signal.SIGTERM if isinstance(exc, Terminated) else signal.SIGINT
    final = [o if o is not None else Outcome(j.log, j.output, INTERRUPTED, setting=j.setting)
             for o, j in zip(outcomes, jobs, strict=True)]
    return BatchResult(final, time.perf_counter() - t0, n_workers[0], interrupted, signum)


def _run_pool(jobs: list[Job], n: int, record: Callable[[int, Outcome], None]) -> None:
    """Run on ``n`` worker processes. A worker that dies (killed, out of memory, a crash)
    breaks the pool: the jobs it had not started go on in a new pool, and those that were
    running then are run again each alone, so that only a log that kills its worker by
    itself fails."""
    ctx = multiprocessing.get_context("spawn")
    cancel = ctx.Event()
    started = ctx.Array("b", len(jobs), lock=False)
    pending = list(range(len(jobs)))
    suspects: list[int] = []
    while pending:
        pending, broken = _pool_round(jobs, pending, n, ctx, cancel, started, record,
                                      last_try=False)
        for i in broken:  # a killed worker could not remove the temporary file it was writing
            out = Path(jobs[i].output)
            for tmp in out.parent.glob(f".{out.name}.*.part"):
                tmp.unlink(missing_ok=True)
        suspects += broken
    for i in suspects:  # alone, so that another log's crash cannot take it down
        _pool_round(jobs, [i], 1, ctx, cancel, started, record, last_try=True)


def _pool_round(jobs: list[Job], todo: list[int], n: int, ctx, cancel, started,  # noqa: ANN001
                record: Callable[[int, Outcome], None], last_try: bool
                ) -> tuple[list[int], list[int]]:
    """One pool over the jobs ``todo``; returns (not started, running) when it broke."""
    size = min(n, len(todo))
    pids = ctx.Array("i", size)
    pool = ProcessPoolExecutor(size, mp_context=ctx, initializer=_init_pool_worker,
                               initargs=(cancel, started, pids))
    futures = {pool.submit(_pool_job, i, jobs[i]): i for i in todo}
    again: list[int] = []
    broken: list[int] = []

    def collect(fut, stopping: bool = False) -> None:  # noqa: ANN001
        i = futures.pop(fut)
        job = jobs[i]
        exc = None if fut.cancelled() else fut.exception()
        if exc is None and not fut.cancelled():
            record(i, fut.result())
        elif stopping or fut.cancelled() or isinstance(exc, KeyboardInterrupt):
            record(i, Outcome(job.log, job.output, INTERRUPTED, setting=job.setting))
        elif isinstance(exc, BrokenProcessPool) and not last_try:
            (broken if started[i] else again).append(i)
        else:
            why = ("its worker process died (killed, out of memory or a crash)"
                   if isinstance(exc, BrokenProcessPool) else f"{type(exc).__name__}: {exc}")
            record(i, Outcome(job.log, job.output, FAILED, setting=job.setting,
                              message=f"{job.log}: {why}"))

    try:
        for fut in futures_completed(list(futures)):
            collect(fut)
    except KeyboardInterrupt:
        cancel.set()  # workers still starting see it before their first job
        for fut in list(futures):
            fut.cancel()
        for pid in list(pids):  # our workers: a running job stops now, leaving no temp file
            if pid:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGTERM)
        for fut in futures_completed(list(futures)):
            collect(fut, stopping=True)
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    return again, broken


def _run_dask(jobs: list[Job], scheduler: str, record: Callable[[int, Outcome], None],
              n_workers: list[int]) -> None:
    try:
        from distributed import Client, Event
        from distributed import as_completed as dask_completed
    except ImportError:  # pragma: no cover - a declared dependency
        raise FuzzysegError("--scheduler needs dask.distributed (pip install "
                            "'dask[distributed]')") from None
    try:
        client = Client(scheduler, timeout=10, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise FuzzysegError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
    try:
        n_workers[0] = max(len(client.scheduler_info(n_workers=-1).get("workers", {})), 1)
        event_name = f"fuzzyseg-cancel-{uuid.uuid4().hex}"
        flag = Event(event_name, client=client)
        token = uuid.uuid4().hex[:8]
        futures = {client.submit(_dask_job, job, event_name, pure=False,
                                 key=f"fuzzyseg-{i}-{file_stem(job.output)}-{token}"): i
                   for i, job in enumerate(jobs)}

        def collect(fut) -> None:  # noqa: ANN001
            i = futures[fut]
            try:
                record(i, fut.result())
            except Exception as exc:  # noqa: BLE001 - e.g. KilledWorker: the log's failure
                record(i, Outcome(jobs[i].log, jobs[i].output, FAILED, setting=jobs[i].setting,
                                  message=f"Dask worker failed: {type(exc).__name__}: {exc}"))

        done = set()
        try:
            for fut in dask_completed(list(futures), loop=client.loop):
                done.add(fut)
                collect(fut)
        except KeyboardInterrupt:
            flag.set()  # running jobs stop within CANCEL_POLL_S; queued ones return at once
            with contextlib.suppress(Exception):
                for fut in dask_completed([f for f in futures if f not in done],
                                          loop=client.loop, timeout=30 + 2 * CANCEL_POLL_S):
                    collect(fut)
            raise
        finally:
            with contextlib.suppress(Exception):
                flag.clear()
    finally:
        client.close()


# --- what the CLI prints ----------------------------------------------------------------

def describe(o: Outcome) -> str:
    """One line for an outcome (errors are printed by the caller, on stderr)."""
    if o.status == DONE:
        conv = (f"converged at {o.converged_at_s:.1f} s" if o.converged_at_s is not None
                else "never converged")
        return f"wrote {o.output}: {o.cycles} cycles, {conv}, {o.cpu_s or 0:.1f} s CPU"
    if o.status == SKIPPED:
        return f"up to date: {o.output} (same input, parameters and version; --force redoes it)"
    if o.status == INTERRUPTED:
        return f"interrupted: {o.log}"
    return o.message if o.message.startswith(o.log) else f"{o.log}: {o.message}"


def summary(result: BatchResult, noun: str = "log") -> str:
    """``3 logs: 2 done, 0 up to date, 1 failed, 0 interrupted in 12.3 s on 2 workers``."""
    n = len(result.outcomes)
    parts = ", ".join(f"{result.count(s)} {s}" for s in (DONE, SKIPPED, FAILED, INTERRUPTED))
    where = f"{result.workers} worker{'s' if result.workers != 1 else ''}"
    return f"{n} {noun}{'s' if n != 1 else ''}: {parts} in {result.wall_s:.1f} s on {where}"


def summary_dict(result: BatchResult) -> dict:
    """The summary as JSON-ready data (``--json``)."""
    return {"total": len(result.outcomes),
            **{s.replace(" ", "_"): result.count(s) for s in (DONE, SKIPPED, FAILED, INTERRUPTED)},
            "wall_s": round(result.wall_s, 3), "workers": result.workers}


def outcome_dict(o: Outcome) -> dict:
    """An outcome as JSON-ready data (``--json``)."""
    return {"log": o.log, "output": o.output, "status": o.status, "message": o.message or None,
            "cycles": o.cycles, "converged_at_s": o.converged_at_s, "cpu_s": o.cpu_s,
            "wall_s": round(o.wall_s, 3), "job_cpu_s": round(o.job_cpu_s, 3),
            "setting": dict(o.setting) or None,
            **({"metrics": o.metrics} if o.metrics is not None else {})}


"""fuzzyseg against a peer: MRPT ``pf-localization`` on the same logs, side by side.

For each log (the simulated office and corridor, 180 s, seed 0; the Intel lab's CARMEN log)
both tools localize the robot globally, from total ignorance, in the same map. One run of
this benchmark interleaves the tools: for each repetition, fuzzyseg laser only, fuzzyseg
laser + sonar (when the log has sonar), then MRPT (laser only: it has no sonar model).

What is measured, per process (``os.wait4``): CPU user + sys of the whole process, wall
time and maximum RSS. MRPT's figure counts ``pf-localization`` alone (the converters
``carmen2rawlog`` and ``image2gridmap`` run once, untimed). fuzzyseg's figure is the whole
``fuzzyseg localize`` command (imports, reading the log, writing the default outputs)
with a warm cache. Beside it, the *first run*: one run with an empty user cache folder
and the kernels ``make install`` compiled into the package (docs/formats.md "Caches"), what a
user's first run costs; and the *fully cold* run: an empty user cache folder without the
installed kernels (``FUZZYSEG_NO_INSTALLED_KERNELS=1``), so every kernel compiles, what the
installation saves. Figures are medians of ``--runs`` repetitions (3 by default);
``--only-first`` measures the first, fully cold and second runs alone, ``--runs`` times
interleaved, fuzzyseg only, and prints them (no document).

How MRPT is fed (each point is a trap its 2.5.8 sources hold):

* The log goes in as CARMEN ``ROBOTLASER1`` lines written here from the same log fuzzyseg
  reads (the laser's own aperture, the odometric robot pose and the laser pose); a
  ``FLASER`` line without ``PARAM`` lines would be read with a 0.5° beam spacing.
  ``carmen2rawlog`` takes the odometry from these lines (it ignores ``ODOM``) and drops
  the stamps, so MRPT's estimates are scored by order: the k-th ``PDF estimation:``
  console line belongs to the k-th laser line. For Intel the robot pose written is the
  raw odometry that ``fuzzyseg import carmen`` recovers (the corrected log's own laser
  lines carry the corrected poses, which would hand MRPT perfect odometry).
* The map is the same line map fuzzyseg uses, drawn one pixel wide (surface-style walls,
  like the line map) as an 8-bit gray PNG (0 = wall, 255 = free) at 5 cm, converted by
  ``image2gridmap`` with ``--px/--py`` = the pixel of world (0, 0), ``py`` counted from the
  bottom row. A PNG map is refused by ``pf-localization``; a ``.gridmap.gz`` is loaded.
* Likelihood: the gridmap carries its own likelihood options (likelihood field, stdHit
  0.35 m, decimation 5, maxRange 81 m); the ``.ini`` likelihood options are ignored for a
  loaded gridmap, so none are written.
* Filter: 40 000 initial particles uniform over the map's box and all headings
  (``init_PDF_mode=1``), KLD sampling in [150, 40 000] (the key read is ``KLD_binSize_PHI``,
  in degrees, not the example's ``KLD_binSize_PHI_deg``), motion noise floors
  ``minStdXY = 0.03`` m, ``minStdPHI = 1``° per scan, ``3DSceneFrequency=-1``,
  ``SAVE_STATS_ONLY=false`` (without the per-step console lines there is nothing to score).
  MRPT cannot be seeded: every run differs.

Scoring, the same for both tools: position and heading error against the log's ground
truth at each laser scan. *Locked*: the first scan from which the position error stays
below ``LOCK_M`` to the end of the log; the mean errors are over the scans from there on.
fuzzyseg's own ``converged`` flag (docs/formats.md) is reported too.

    python -m benchmarks.bench_peer [--runs 3] [--logs office,corridor,intel] [--work DIR]
                                    [--out docs/peer-benchmark.md] [--no-first]
                                    [--only-first]

Requires ``pf-localization``, ``carmen2rawlog`` and ``image2gridmap`` (Debian package
``mrpt-apps``; installed with apt-get when absent and the benchmark runs as root). Intel is
read from ``$FUZZYSEG_DATASETS`` (default ``../shared/datasets``) and skipped without it.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import struct
import subprocess
import sys
import tempfile
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "peer-benchmark.md"
INTEL_LOG = "carmen/intel-corrected.log.gz"
MRPT_TOOLS = ("pf-localization", "carmen2rawlog", "image2gridmap")
MAP_RES = 0.05  # m per pixel of MRPT's map
MAP_MARGIN = 1.0  # m of free space around the line map's box
LOCK_M = 1.0  # m, "locked" once the position error stays below this to the end
DURATION = 180.0  # s, the simulated logs
PARTICLES = 40000


# --- pure numerics ----------------------------------------------------------------------

def lock_index(pos_err: np.ndarray, threshold: float = LOCK_M) -> int | None:
    """First index from which ``pos_err`` stays below ``threshold`` to the end (NaN = bad),
    or ``None`` when the last error is not below it."""
    bad = ~(np.asarray(pos_err, dtype=float) < threshold)
    if len(bad) == 0 or bad[-1]:
        return None
    idx = np.flatnonzero(bad)
    return int(idx[-1]) + 1 if len(idx) else 0


def pose_errors(poses: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position [m] and absolute heading [deg] errors of (N, 3) poses against (N, 3) truth."""
    pos = np.hypot(poses[:, 0] - truth[:, 0], poses[:, 1] - truth[:, 1])
    d = np.angle(np.exp(1j * (poses[:, 2] - truth[:, 2])))
    return pos, np.degrees(np.abs(d))


def score(poses: np.ndarray, truth: np.ndarray, stamps_s: np.ndarray) -> dict:
    """Lock time [s from the first scan], mean / max position and mean heading error after it."""
    pos, head = pose_errors(poses, truth)
    k = lock_index(pos)
    if k is None:
        return {"locked": False, "lock_s": None, "pos_mean": None, "pos_max": None,
                "head_mean": None, "final_err": float(pos[-1]) if len(pos) else None}
    return {"locked": True, "lock_s": float(stamps_s[k] - stamps_s[0]),
            "pos_mean": float(np.nanmean(pos[k:])), "pos_max": float(np.nanmax(pos[k:])),
            "head_mean": float(np.nanmean(head[k:])), "final_err": float(pos[-1])}


def rasterize(starts: np.ndarray, ends: np.ndarray, res: float = MAP_RES,
              margin: float = MAP_MARGIN) -> tuple[np.ndarray, float, float]:
    """The segments drawn one pixel wide: (H, W) uint8 image (row 0 at the top, 0 = wall,
    255 = free) and the world coordinates (x0, y0) [m] of its bottom-left corner."""
    pts = np.concatenate([starts, ends])
    x0, y0 = pts.min(axis=0) - margin
    x1, y1 = pts.max(axis=0) + margin
    w, h = int(math.ceil((x1 - x0) / res)), int(math.ceil((y1 - y0) / res))
    img = np.full((h, w), 255, dtype=np.uint8)
    for s, e in zip(starts, ends, strict=True):
        n = max(2, int(math.ceil(np.hypot(*(e - s)) / (0.25 * res))) + 1)
        t = np.linspace(0.0, 1.0, n)[:, None]
        p = s + t * (e - s)
        col = np.clip(np.floor((p[:, 0] - x0) / res).astype(int), 0, w - 1)
        row = np.clip(np.floor((p[:, 1] - y0) / res).astype(int), 0, h - 1)
        img[h - 1 - row, col] = 0
    return img, float(x0), float(y0)


def png_gray(img: np.ndarray) -> bytes:
    """An 8-bit grayscale PNG of ``img`` (H, W) uint8."""
    h, w = img.shape
    raw = b"".join(b"\x00" + img[r].tobytes() for r in range(h))

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b""))


def robotlaser_lines(stamps_s: np.ndarray, ranges: np.ndarray, angles: np.ndarray,
                     range_max: float, mount: np.ndarray, odom: np.ndarray) -> list[str]:
    """CARMEN ``ROBOTLASER1`` lines: one per scan, odometric robot pose ``odom`` (N, 3).

    MRPT spreads the beams evenly over the aperture, centred on the laser's axis, so the
    aperture written is the span of the beam angles and the laser's heading is turned to
    the span's centre. No return (NaN) is written as ``range_max``.
    """
    span = float(angles[-1] - angles[0])
    centre = 0.5 * float(angles[-1] + angles[0])
    mx, my, myaw = (float(v) for v in mount)
    lines = []
    for i in range(len(stamps_s)):
        x, y, th = (float(v) for v in odom[i])
        c, s = math.cos(th), math.sin(th)
        lx, ly, lth = x + c * mx - s * my, y + s * mx + c * my, th + myaw + centre
        r = np.where(np.isfinite(ranges[i]), ranges[i], range_max)
        body = " ".join(f"{v:.3f}" for v in r)
        lines.append(
            f"ROBOTLASER1 0 {-0.5 * span:.6f} {span:.6f} {span / (len(r) - 1):.6f} "
            f"{range_max:.3f} 0.01 0 {len(r)} {body} 0 "
            f"{lx:.6f} {ly:.6f} {lth:.6f} {x:.6f} {y:.6f} {th:.6f} 0 0 0 0 0 "
            f"{stamps_s[i]:.6f} sim {stamps_s[i]:.6f}")
    return lines


_PDF = re.compile(r"PDF estimation: \(([-+0-9.eE]+),([-+0-9.eE]+),([-+0-9.eE]+)(?:deg)?\)")


def parse_mrpt(text: str) -> np.ndarray:
    """MRPT's per-step estimates (x [m], y [m], phi [rad]) from its console text."""
    rows = [(float(a), float(b), math.radians(float(c))) for a, b, c in _PDF.findall(text)]
    return np.array(rows, dtype=float).reshape(-1, 3)


def mrpt_ini(map_file: Path, rawlog: Path, out_dir: Path, box: tuple[float, float, float, float],
             particles: int = PARTICLES) -> str:
    """The ``pf-localization`` configuration (see the module docstring)."""
    x0, y0, x1, y1 = box
    return f"""[KLD_options]
KLD_binSize_PHI=10
KLD_binSize_XY=0.10
KLD_delta=0.01
KLD_epsilon=0.01
KLD_maxSampleSize={particles}
KLD_minSampleSize=150
KLD_minSamplesPerBin=0

[PF_options]
PF_algorithm=0
resamplingMethod=0
adaptiveSampleSize=1
pfAuxFilterOptimal_MaximumSearchSamples=10
BETA=0.5
sampleSize=1

[DummyOdometryParams]
minStdXY=0.03
minStdPHI=1

[LocalizationExperiment]
map_file={map_file}
rawlog_file={rawlog}
logOutput_dir={out_dir}
3DSceneFrequency=-1
SAVE_STATS_ONLY=false
SHOW_PROGRESS_3D_REAL_TIME=false
experimentRepetitions=1
particles_count={particles}
init_PDF_mode=1
init_PDF_min_x={x0:.3f}
init_PDF_max_x={x1:.3f}
init_PDF_min_y={y0:.3f}
init_PDF_max_y={y1:.3f}

[MetricMap]
occupancyGrid_count=1
gasGrid_count=0
landmarksMap_count=0
pointsMap_count=0
beaconMap_count=0
likelihoodMapSelection=-1
enableInsertion_pointsMap=0
enableInsertion_landmarksMap=0
enableInsertion_gridMaps=0
enableInsertion_gasGridMaps=0
enableInsertion_beaconMap=0

[MetricMap_occupancyGrid_00_creationOpts]
resolution={MAP_RES}
"""


# --- processes --------------------------------------------------------------------------

@dataclass
class Usage:
    """One process: CPU user + sys [s], wall [s], max RSS [MB], exit status."""

    cpu_s: float
    wall_s: float
    rss_mb: float
    status: int


def run_measured(cmd: list[str], env: dict[str, str] | None = None, stdout=None,
                 cwd: Path | None = None) -> Usage:
    """Run ``cmd`` to its end; its own resource usage (``os.wait4``)."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, stdout=stdout or subprocess.DEVNULL,
                            stderr=subprocess.STDOUT if stdout else subprocess.DEVNULL, cwd=cwd)
    _, status, ru = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - t0
    return Usage(ru.ru_utime + ru.ru_stime, wall, ru.ru_maxrss / 1024.0, proc.returncode)


def fuzzyseg_bin() -> str:
    here = Path(sys.executable).parent / "fuzzyseg"
    return str(here) if here.exists() else "fuzzyseg"


def ensure_mrpt(install: bool = True) -> str | None:
    """``None`` when the MRPT tools are there (installing ``mrpt-apps`` when they are not
    and we may), else the reason they are not."""
    if all(shutil.which(t) for t in MRPT_TOOLS):
        return None
    if not install or os.geteuid() != 0 or not shutil.which("apt-get"):
        return "MRPT tools absent (apt-get install mrpt-apps)"
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    print("bench_peer: installing mrpt-apps with apt-get ...", flush=True)
    subprocess.run(["apt-get", "update"], env=env, check=False, capture_output=True)
    subprocess.run(["apt-get", "install", "-y", "mrpt-apps"], env=env, check=False,
                   capture_output=True)
    if all(shutil.which(t) for t in MRPT_TOOLS):
        return None
    return "apt-get install mrpt-apps failed"


def datasets_dir() -> Path | None:
    env = os.environ.get("FUZZYSEG_DATASETS")
    path = Path(env) if env else ROOT.parent / "shared" / "datasets"
    return path if path.is_dir() else None


# --- the cases --------------------------------------------------------------------------

@dataclass
class Case:
    """One log, prepared for both tools."""

    name: str
    log: Path  # fuzzyseg MCAP log
    map_args: list[str]  # fuzzyseg --map (and --config) arguments
    has_sonar: bool
    stamps_s: np.ndarray  # laser scan stamps [s]
    truth: np.ndarray  # ground truth at each scan (N, 3)
    duration_s: float
    ini: Path | None = None  # MRPT configuration
    notes: list[str] = field(default_factory=list)


def _fuzzyseg(*args: str) -> None:
    subprocess.run([fuzzyseg_bin(), *args, "--quiet"] if args[0] != "import" else
                   [fuzzyseg_bin(), *args], check=True, stdout=subprocess.DEVNULL)


def prepare(name: str, work: Path, data: Path | None, with_mrpt: bool) -> Case | None:
    """Make the log (and, with ``with_mrpt``, MRPT's rawlog, gridmap and ``.ini``)."""
    from fuzzyseg_cli.geometry import interpolate_track
    from fuzzyseg_cli.io.linemap import load_line_map
    from fuzzyseg_cli.io.logs import read_log
    from fuzzyseg_cli.report.metrics import interpolate_poses

    log_path = work / f"{name}.mcap"
    if name in ("office", "corridor"):
        if not log_path.exists():
            _fuzzyseg("simulate", "--world", name, "--duration", str(DURATION), "--seed", "0",
                      "--out", str(log_path))
        map_args: list[str] = []
    elif name == "intel":
        if data is None or not (data / INTEL_LOG).is_file():
            print("bench_peer: intel skipped: no datasets folder with " + INTEL_LOG)
            return None
        map_json = work / "intel.map.json"
        cfg: list[str] = []  # the defaults serve every log
        if not log_path.exists():
            subprocess.run([fuzzyseg_bin(), "import", "carmen", str(data / INTEL_LOG), "--out",
                            str(log_path), "--quiet"], check=True)
        if not map_json.exists():
            _fuzzyseg("map", str(log_path), "--poses", "ground_truth", "--sensors", "laser",
                      *cfg, "--out", str(map_json))
        map_args = ["--map", str(map_json), *cfg]
    else:
        raise SystemExit(f"bench_peer: unknown log {name!r} (office, corridor, intel)")
    log = read_log(log_path)
    line_map = load_line_map(map_args[1]) if map_args else log.line_map
    scans = log.scans
    stamps_s = scans.stamps_ns * 1e-9
    truth = interpolate_poses(log.ground_truth, scans.stamps_ns)
    case = Case(name, log_path, map_args, log.sonar is not None and len(log.sonar) > 0,
                stamps_s, truth, (log.end_ns - log.start_ns) * 1e-9)
    if not with_mrpt:
        return case
    odom, _, _ = interpolate_track(log.odom.stamps_ns, log.odom.poses, scans.stamps_ns)
    carmen = work / f"{name}.carmen.log"
    carmen.write_text("\n".join(robotlaser_lines(stamps_s - stamps_s[0], scans.ranges,
                                                 scans.angles, float(scans.range_max),
                                                 np.asarray(scans.mount, float), odom)) + "\n")
    img, x0, y0 = rasterize(line_map.starts, line_map.ends)
    png = work / f"{name}.map.png"
    png.write_bytes(png_gray(img))
    gridmap = work / f"{name}.gridmap.gz"
    rawlog = work / f"{name}.rawlog"
    subprocess.run(["carmen2rawlog", "-q", "-w", "-i", str(carmen), "-o", str(rawlog)],
                   check=True, capture_output=True)
    subprocess.run(["image2gridmap", "-w", "-i", str(png), "-r", str(MAP_RES),
                    "--px", f"{-x0 / MAP_RES:.4f}", "--py", f"{-y0 / MAP_RES:.4f}",
                    "-o", str(gridmap)], check=True, capture_output=True)
    pts = np.concatenate([line_map.starts, line_map.ends])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    case.ini = work / f"{name}.pf.ini"
    case.ini.write_text(mrpt_ini(gridmap, rawlog, work / f"{name}-mrpt-out",
                                 (lo[0], lo[1], hi[0], hi[1])))
    return case


def run_fuzzyseg(case: Case, sensors: str, work: Path, cache: Path,
                 installed: bool = True) -> dict:
    """One ``fuzzyseg localize`` process with its user cache folder ``cache`` (compiled code
    and arrays; the installed kernels copied in when missing, unless ``installed`` is
    False); usage and scores."""
    from fuzzyseg_cli.io.results import read_results

    out = work / f"{case.name}-{sensors.replace(',', '+')}.localized.mcap"
    env = {k: v for k, v in os.environ.items()
           if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME", "FUZZYSEG_NO_CACHE")}
    env.update({"FUZZYSEG_CACHE_DIR": str(cache),
                "FUZZYSEG_NO_INSTALLED_KERNELS": "0" if installed else "1"})
    cmd = [fuzzyseg_bin(), "localize", str(case.log), *case.map_args, "--sensors", sensors,
           "--out", str(out), "--quiet"]
    use = run_measured(cmd, env=env)
    rec = {"tool": "fuzzyseg", "sensors": sensors, **use.__dict__}
    if use.status != 0:
        return {**rec, "locked": False}
    run = read_results(out)
    est = run.estimates
    index = np.searchsorted(np.round(case.stamps_s * 1e9).astype(np.int64), est.stamps_ns)
    index = np.clip(index, 0, len(case.stamps_s) - 1)
    rec.update(score(est.poses, case.truth[index], case.stamps_s[index]))
    conv = np.flatnonzero(est.converged)
    rec["converged"] = bool(len(conv))
    rec["converged_s"] = float(case.stamps_s[index[conv[0]]] - case.stamps_s[0]) \
        if len(conv) else None
    return rec


def run_mrpt(case: Case, work: Path) -> dict:
    """One ``pf-localization`` process; usage and scores (estimates matched by order)."""
    console = work / f"{case.name}-mrpt.txt"
    with open(console, "wb") as f:
        use = run_measured(["pf-localization", str(case.ini)], stdout=f, cwd=work)
    rec = {"tool": "MRPT", "sensors": "laser", **use.__dict__}
    est = parse_mrpt(console.read_text(errors="replace"))
    n = min(len(est), len(case.stamps_s))
    rec["estimates"] = int(len(est))
    if use.status != 0 or n == 0:
        return {**rec, "locked": False}
    rec.update(score(est[:n], case.truth[:n], case.stamps_s[:n]))
    rec["converged"] = rec["locked"]
    rec["converged_s"] = rec["lock_s"]
    return rec


def median_of(runs: list[dict], key: str) -> float:
    vals = [r[key] for r in runs if r.get(key) is not None]
    return float(np.median(vals)) if vals else math.nan


# --- the document -----------------------------------------------------------------------

def _f(v: float | None, fmt: str = ".2f") -> str:
    return "—" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, fmt)


def summarize(name: str, runs: list[dict]) -> dict:
    """Median CPU, wall, RSS; lock counts; median errors of one tool and sensor set."""
    locked = [r for r in runs if r.get("locked")]
    return {"log": name, "tool": runs[0]["tool"], "sensors": runs[0]["sensors"],
            "runs": len(runs), "cpu_s": median_of(runs, "cpu_s"),
            "cpu_min": min(r["cpu_s"] for r in runs), "cpu_max": max(r["cpu_s"] for r in runs),
            "wall_s": median_of(runs, "wall_s"), "rss_mb": median_of(runs, "rss_mb"),
            "locked": len(locked), "lock_s": median_of(locked, "lock_s"),
            "cpu_locked": median_of(locked, "cpu_s"),
            "converged_s": median_of(runs, "converged_s"),
            "converged": sum(bool(r.get("converged")) for r in runs),
            "pos_mean": median_of(locked, "pos_mean"), "pos_max": median_of(locked, "pos_max"),
            "head_mean": median_of(locked, "head_mean"),
            "failed": sum(r["status"] != 0 for r in runs)}


def table(rows: list[dict], mrpt_cpu: dict[str, float],
          mrpt_locked_cpu: dict[str, float] | None = None) -> str:
    head = ("| log | tool | sensors | CPU [s] median (min–max) | first run CPU [s] (fully "
            "cold) | wall [s] | max RSS [MB] | locked (converged flag) | locked at [s] | "
            "converged at [s] | position error mean / max [m] | heading error mean [°] | "
            "MRPT ÷ fuzzyseg CPU (MRPT's locked runs only) |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n")
    body = []
    locked_cpu = mrpt_locked_cpu or {}
    for r in rows:
        ratio, ratio_locked = math.nan, math.nan
        if r["tool"] == "fuzzyseg":
            ratio = mrpt_cpu.get(r["log"], math.nan) / r["cpu_s"]
            ratio_locked = locked_cpu.get(r["log"], math.nan) / r["cpu_s"]
        conv = (f"{r['locked']}/{r['runs']} ({r['converged']}/{r['runs']})"
                if r["tool"] == "fuzzyseg" else f"{r['locked']}/{r['runs']}")
        body.append(
            f"| {r['log']} | {r['tool']} | {r['sensors']} | {_f(r['cpu_s'])} "
            f"({_f(r['cpu_min'])}–{_f(r['cpu_max'])}) | {_f(r.get('first_cpu_s'))} "
            f"({_f(r.get('cold_cpu_s'))}) | "
            f"{_f(r['wall_s'])} | {_f(r['rss_mb'], '.0f')} | {conv} | {_f(r['lock_s'], '.1f')} | "
            f"{_f(r['converged_s'], '.1f')} | "
            f"{_f(r['pos_mean'], '.3f')} / {_f(r['pos_max'], '.2f')} | "
            f"{_f(r['head_mean'], '.2f')} | {_f(ratio)} ({_f(ratio_locked)}) |")
    return head + "\n".join(body) + "\n"


def render(rows: list[dict], mrpt_cpu: dict[str, float], meta: dict,
           mrpt_locked_cpu: dict[str, float] | None = None) -> str:
    return "\n".join([
        "# fuzzyseg against MRPT `pf-localization`\n",
        *([f"**{meta['note']}**\n"] if meta.get("note") else []),
        f"Written by `python -m benchmarks.bench_peer {meta['argv']}` on {meta['date']} "
        f"({meta['machine']}); every figure below was measured by that run. "
        f"{meta['runs']} repetitions per tool, interleaved (fuzzyseg laser, fuzzyseg laser + "
        "sonar, MRPT, then again), so that other load on the machine disturbs the ratios "
        f"less than the absolute timings. Load average when it ended: {os.getloadavg()[1]:.1f} "
        "over the last 5 minutes.\n",
        f"fuzzyseg {meta['fuzzyseg']}; MRPT {meta['mrpt']}.\n",
        "## Results\n",
        table(rows, mrpt_cpu, mrpt_locked_cpu),
        "* **CPU**: user + sys of the whole process (`os.wait4`): all of `fuzzyseg localize` "
        "(imports, reading the log, writing the default outputs: estimates, belief "
        "snapshots), and `pf-localization` alone (the converters run once beforehand, "
        "untimed). fuzzyseg runs with a warm cache (compiled code, band index); *first run* "
        "is one run with an empty user cache folder and the kernels `make install` compiled "
        "into the package (a user's first run); *fully cold*, in parentheses, one with "
        "neither (`FUZZYSEG_NO_INSTALLED_KERNELS=1`): every kernel compiles.",
        "* **max RSS**: the process's peak resident memory.",
        f"* **locked**: runs whose position error stays below {LOCK_M} m from some scan to "
        "the end of the log; *locked at* is that scan's time from the first scan (median of "
        "the locked runs); errors are over the scans from there on (medians over the locked "
        "runs). For fuzzyseg the count of runs whose own `converged` flag was raised is in "
        "parentheses. MRPT has no such flag.",
        "* **converged at**: fuzzyseg's own flag (median over runs); for MRPT the lock time.",
        "* **MRPT ÷ fuzzyseg CPU**: MRPT's median CPU over fuzzyseg's, same log; above 1 "
        "fuzzyseg is faster. In parentheses: MRPT's median over its locked runs only (a "
        "wrong lock keeps KLD at many particles and costs MRPT several times more CPU).\n",
        "## How each tool is run\n",
        "```sh\n" + "\n".join(meta["commands"]) + "\n```\n",
        __doc__.split("How MRPT is fed")[1].split("    python -m")[0].strip() + "\n",
        *(["## Notes\n", *[f"* {n}" for n in meta["notes"]], ""] if meta["notes"] else []),
    ])


def installed_kernels() -> bool:
    """Whether the kernels ``make install`` compiles are there for this code."""
    from fuzzyseg_cli.io import cache

    return cache.installed_dir() is not None


def first_runs(case: Case, sensors: str, work: Path, runs: int = 1,
               warm: Path | None = None,
               kinds: tuple[str, ...] = ("first", "second", "cold")) -> dict[str, list[float]]:
    """CPU [s] of ``runs`` interleaved rounds of ``kinds``: a *first* run (an empty user
    cache folder, the installed kernels copied in), the *second* run on the folder that run
    left, and a *fully cold* run (an empty folder, no installed kernels). With ``warm``, what
    the first run compiled and built is copied there (the warm runs' cache)."""
    got: dict[str, list[float]] = {k: [] for k in kinds}
    tag = f"{case.name}-{sensors.replace(',', '+')}"
    for rep in range(runs):
        for kind in kinds:
            folder = work / f"cache-{'cold' if kind == 'cold' else 'first'}-{tag}"
            if kind != "second":
                shutil.rmtree(folder, ignore_errors=True)
            r = run_fuzzyseg(case, sensors, work, folder, installed=kind != "cold")
            got[kind].append(r["cpu_s"])
            if kind == "first" and warm is not None:
                shutil.copytree(folder, warm, dirs_exist_ok=True)
            print(f"{case.name} fuzzyseg {sensors} {kind} run ({rep + 1}/{runs}): "
                  f"{r['cpu_s']:.2f} s CPU, {r['wall_s']:.1f} s wall, status {r['status']}",
                  flush=True)
    for kind, vals in got.items():
        print(f"{case.name} fuzzyseg {sensors} {kind}: median {np.median(vals):.2f} s CPU "
              f"({', '.join(f'{v:.2f}' for v in vals)})", flush=True)
    if "first" in got and "second" in got:
        print(f"{case.name} fuzzyseg {sensors} first - second: "
              f"{np.median(got['first']) - np.median(got['second']):.2f} s CPU", flush=True)
    return got


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="bench_peer", description=__doc__.split("\n")[0])
    p.add_argument("--runs", type=int, default=3, help="Repetitions per tool [3].")
    p.add_argument("--logs", default="office,corridor,intel", help="Logs to run.")
    p.add_argument("--work", default=None, help="Work folder (logs, maps) [a temp dir].")
    p.add_argument("--out", default=str(DOC), help="Markdown file [docs/peer-benchmark.md].")
    p.add_argument("--no-first", action="store_true", help="Skip the empty-cache first runs.")
    p.add_argument("--only-first", action="store_true",
                   help="Only the first, fully cold and second runs (fuzzyseg, --runs times, "
                        "interleaved); print them, write no document.")
    p.add_argument("--no-mrpt", action="store_true", help="fuzzyseg only.")
    p.add_argument("--note", default="", help="A line to put at the top of the document.")
    args = p.parse_args(argv)
    names = [n.strip() for n in args.logs.split(",") if n.strip()]
    notes: list[str] = []
    with_mrpt = not (args.no_mrpt or args.only_first)
    if not args.no_first and not installed_kernels():
        print("bench_peer: no installed kernels for this code (make install); the first run "
              "is a fully cold one")
        notes.append("The installed kernels were absent: the first run compiled everything.")
    if with_mrpt:
        why = ensure_mrpt()
        if why:
            print(f"bench_peer: {why}; fuzzyseg only")
            notes.append(f"MRPT not run: {why}.")
            with_mrpt = False
    tmp = tempfile.TemporaryDirectory(prefix="fuzzyseg-peer-")
    work = Path(args.work) if args.work else Path(tmp.name)
    work.mkdir(parents=True, exist_ok=True)
    data = datasets_dir()
    cases = [c for c in (prepare(n, work, data, with_mrpt) for n in names) if c is not None]
    warm = work / "cache-warm"
    rows: list[dict] = []
    mrpt_cpu: dict[str, float] = {}
    mrpt_locked_cpu: dict[str, float] = {}
    commands = ["fuzzyseg localize LOG.mcap [--map MAP --config CFG] --sensors S --out "
                "RES.mcap --quiet", "carmen2rawlog -q -w -i LOG.carmen.log -o LOG.rawlog",
                f"image2gridmap -w -i MAP.png -r {MAP_RES} --px PX --py PY -o MAP.gridmap.gz",
                "pf-localization LOG.pf.ini"]
    if args.only_first:
        for case in cases:
            for s in ["laser"] + (["laser,sonar"] if case.has_sonar else []):
                first_runs(case, s, work, args.runs)
        tmp.cleanup()
        return 0
    for case in cases:
        sensor_sets = ["laser"] + (["laser,sonar"] if case.has_sonar else [])
        first: dict[str, float] = {}
        cold: dict[str, float] = {}
        if not args.no_first:
            for s in sensor_sets:
                r = first_runs(case, s, work, 1, warm, kinds=("first", "cold"))
                first[s], cold[s] = r["first"][0], r["cold"][0]
        else:
            for s in sensor_sets:  # warm the cache, untimed
                run_fuzzyseg(case, s, work, warm)
        results: dict[str, list[dict]] = {s: [] for s in sensor_sets}
        mrpt_runs: list[dict] = []
        for rep in range(args.runs):
            for s in sensor_sets:
                r = run_fuzzyseg(case, s, work, warm)
                results[s].append(r)
                print(f"{case.name} rep {rep + 1} fuzzyseg {s}: {r['cpu_s']:.2f} s CPU, "
                      f"{r['rss_mb']:.0f} MB, locked {r.get('locked')} "
                      f"mean {_f(r.get('pos_mean'), '.3f')} m", flush=True)
            if with_mrpt:
                r = run_mrpt(case, work)
                mrpt_runs.append(r)
                print(f"{case.name} rep {rep + 1} MRPT: {r['cpu_s']:.2f} s CPU, "
                      f"{r['rss_mb']:.0f} MB, {r.get('estimates')} estimates, locked "
                      f"{r.get('locked')} mean {_f(r.get('pos_mean'), '.3f')} m", flush=True)
        for s in sensor_sets:
            row = summarize(case.name, results[s])
            row["first_cpu_s"] = first.get(s)
            row["cold_cpu_s"] = cold.get(s)
            rows.append(row)
        if mrpt_runs:
            row = summarize(case.name, mrpt_runs)
            rows.append(row)
            mrpt_cpu[case.name] = row["cpu_s"]
            mrpt_locked_cpu[case.name] = row["cpu_locked"]
            if row["failed"]:
                notes.append(f"{case.name}: {row['failed']} MRPT run(s) exited non-zero.")
    from fuzzyseg_cli import __version__

    mrpt_version = "absent"
    if with_mrpt:
        out = subprocess.run(["dpkg-query", "-W", "-f=${Version}", "mrpt-apps"],
                             capture_output=True, text=True)
        mrpt_version = f"mrpt-apps {out.stdout.strip() or '?'}"
    meta = {"argv": " ".join(argv if argv is not None else sys.argv[1:]),
            "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
            "machine": f"{os.cpu_count()} cores", "runs": args.runs,
            "fuzzyseg": __version__, "mrpt": mrpt_version, "commands": commands, "notes": notes,
            "note": args.note}
    text = table(rows, mrpt_cpu, mrpt_locked_cpu)
    print(text)
    Path(args.out).write_text(render(rows, mrpt_cpu, meta, mrpt_locked_cpu))
    (Path(args.out).with_suffix(".json")).write_text(json.dumps(rows, indent=1, default=str))
    print(f"wrote {args.out}")
    tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())

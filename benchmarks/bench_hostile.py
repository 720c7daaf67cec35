"""Replay issue #17's table of hostile inputs against the CLI; print each row's exit code.

Every row must end with exit 0 (a valid but odd input, correct result), 1 or 2 (one line
on stderr), or 130/143 on a signal: never 3, never a traceback or a warning.

    python -m benchmarks.bench_hostile            # every row (~3 min, ~1.5 GB of /tmp)
    python -m benchmarks.bench_hostile corrupt    # rows whose name contains "corrupt"

Some rows mount small tmpfs folders (a full disk, a read-only folder); they are skipped
when mounting is not allowed.
"""

from __future__ import annotations

import gzip
import os
import random
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

FUZZYSEG = [sys.executable, "-m", "fuzzyseg_cli.cli"]
ROWS: list[tuple[str, Callable[[Path], list]]] = []


def row(name: str) -> Callable:
    def deco(f: Callable) -> Callable:
        ROWS.append((name, f))
        return f
    return deco


def _limit() -> None:
    """No row may take the shared machine down: 12 GB of address space at most."""
    import resource
    resource.setrlimit(resource.RLIMIT_AS, (12 << 30, 12 << 30))


def run(args: list[str], stdin: bytes | None = None, timeout: float = 300,
        shell: bool = False) -> tuple[int, str, float, float]:
    """(exit code, stderr, wall s, peak RSS of the child [MB])."""
    t0 = time.perf_counter()
    cmd = ["bash", "-c", " ".join(args)] if shell else FUZZYSEG + args
    with tempfile.TemporaryFile() as err, tempfile.TemporaryFile() as inp:
        if stdin is not None:
            inp.write(stdin)
            inp.seek(0)
        p = subprocess.Popen(cmd, stdin=inp if stdin is not None else subprocess.DEVNULL,
                             stdout=subprocess.DEVNULL, stderr=err, preexec_fn=_limit)
        _, status, usage = os.wait4(p.pid, 0)
        p.returncode = os.waitstatus_to_exitcode(status)
        err.seek(0)
        text = err.read().decode(errors="replace").strip()
    return p.returncode, text, time.perf_counter() - t0, usage.ru_maxrss / 1024


# --------------------------------------------------------------------------- fixtures
def base_log(work: Path, duration: float = 30.0, name: str = "base.mcap") -> Path:
    path = work / name
    if not path.exists():
        subprocess.run(FUZZYSEG + ["simulate", "--duration", str(duration), "--seed", "1",
                                   "-q", "--out", str(path)], check=True)
    return path


def edited(work: Path, name: str, edit: Callable) -> Path:
    """The base log read, changed by ``edit(log)`` and written again."""
    from fuzzyseg_cli.io.logs import read_log, write_log
    log = read_log(base_log(work))
    edit(log)
    out = work / name
    write_log(out, log)
    return out


def uncompressed(work: Path) -> Path:
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer
    out = work / "raw.mcap"
    with open(base_log(work), "rb") as f, open(out, "wb") as g:
        r = make_reader(f)
        w = Writer(g, compression=CompressionType.NONE)
        w.start(profile="ros2", library="bench")
        ids: dict[int, int] = {}
        schemas: dict[int, int] = {}
        for schema, channel, m in r.iter_messages():
            if channel.id not in ids:
                if schema.id not in schemas:
                    schemas[schema.id] = w.register_schema(schema.name, schema.encoding,
                                                           schema.data)
                ids[channel.id] = w.register_channel(channel.topic, channel.message_encoding,
                                                     schemas[schema.id])
            w.add_message(ids[channel.id], m.log_time, m.data, m.publish_time)
        w.finish()
    return out


def flip(src: Path, dst: Path, offset: int) -> Path:
    data = bytearray(src.read_bytes())
    data[offset] ^= 0x5A
    dst.write_bytes(bytes(data))
    return dst


def chunk_offsets(path: Path) -> list[tuple[int, int]]:
    from mcap.reader import make_reader
    with open(path, "rb") as f:
        s = make_reader(f).get_summary()
        return [(c.chunk_start_offset, c.chunk_length) for c in s.chunk_indexes]


def footer_start(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    foot = len(data) - 8 - 29
    summary_start = struct.unpack("<Q", data[foot + 9:foot + 17])[0]
    return foot, summary_start


def carmen_text(work: Path, n: int = 300) -> str:
    rng = np.random.default_rng(0)
    lines = []
    for k in range(n):
        t = 1000.0 + 0.1 * k
        pose = (0.01 * k, 0.0, 0.0)
        lines.append(f"ODOM {pose[0]:.4f} 0 0 0.1 0 0 {t:.4f} host {t:.4f}")
        r = " ".join(f"{v:.3f}" for v in rng.uniform(1, 5, 180))
        lines.append(f"FLASER 180 {r} {pose[0]:.4f} 0 0 {pose[0]:.4f} 0 0 {t + 0.05:.4f} h 0")
    return "\n".join(lines) + "\n"


def office_map(work: Path) -> Path:
    from fuzzyseg_cli.io.linemap import save_line_map
    from fuzzyseg_cli.sim.worlds import load_world
    out = work / "office.map.json"
    save_line_map(load_world("office"), out)
    return out


# --------------------------------------------------------------------------- rows
@row("corrupt: zstd chunk payload (localize)")
def _(w):
    src = base_log(w)
    off, length = chunk_offsets(src)[1]
    return ["localize", str(flip(src, w / "c1.mcap", off + length // 2)), "-o", str(w / "o.mcap")]


@row("corrupt: zstd chunk payload (info --check)")
def _(w):
    return ["info", "--check", str(w / "c1.mcap")]


@row("corrupt: zstd chunk, --salvage (localize)")
def _(w):
    return ["localize", "--salvage", str(w / "c1.mcap"), "-o", str(w / "o.mcap"), "-q"]


@row("corrupt: raw chunk payload (segments)")
def _(w):
    src = uncompressed(w)
    off, length = chunk_offsets(src)[0]
    return ["segments", str(flip(src, w / "c2.mcap", off + length // 2)), "-o",
            str(w / "s.mcap")]


@row("corrupt: raw chunk payload (info --check)")
def _(w):
    return ["info", "--check", str(w / "c2.mcap")]


@row("corrupt: chunk header CRC field (map)")
def _(w):
    src = base_log(w)
    off, _ = chunk_offsets(src)[0]
    # opcode 1 + length 8 + start 8 + end 8 + uncompressed size 8 -> the uncompressed CRC
    return ["map", str(flip(src, w / "c3.mcap", off + 1 + 8 + 24)), "-o", str(w / "m.json")]


@row("corrupt: last raw chunk (localize)")
def _(w):
    src = w / "raw.mcap"
    off, length = chunk_offsets(src)[-1]
    return ["localize", str(flip(src, w / "c4.mcap", off + length - 20)), "-o",
            str(w / "o.mcap")]


@row("corrupt: summary section (info)")
def _(w):
    src = base_log(w)
    _, start = footer_start(src)
    return ["info", str(flip(src, w / "c5.mcap", start + 40))]


@row("corrupt: summary statistics (localize)")
def _(w):
    src = base_log(w)
    foot, start = footer_start(src)
    return ["localize", str(flip(src, w / "c6.mcap", (start + foot) // 2)), "-o",
            str(w / "o.mcap")]


@row("corrupt: footer (info)")
def _(w):
    src = base_log(w)
    foot, _ = footer_start(src)
    return ["info", str(flip(src, w / "c7.mcap", foot + 12))]


@row("pipe: info /dev/stdin")
def _(w):
    return (["info", "/dev/stdin"], base_log(w).read_bytes())


@row("pipe: info <(cat log.mcap)")
def _(w):
    return ("shell", [*FUZZYSEG, "info", f"<(cat {base_log(w)})"])


@row("pipe: localize - (stdin)")
def _(w):
    return (["localize", "-", "-o", str(w / "o.mcap"), "-q"], base_log(w).read_bytes())


@row("odometry: NaN in a 2 s window (localize; no NaN pose written)")
def _(w):
    def edit(log):
        t = log.odom.stamps_ns
        sel = (t > t[0] + 10e9) & (t < t[0] + 12e9)
        log.odom.poses[sel] = np.nan
    return ["localize", str(edited(w, "nanwin.mcap", edit)), "-o", str(w / "nanwin.res.mcap"),
            "-q"]


@row("odometry: NaN everywhere")
def _(w):
    def edit(log):
        log.odom.poses[:] = np.nan
    return ["localize", str(edited(w, "nanall.mcap", edit)), "-o", str(w / "o.mcap")]


@row("laser: angle_increment = 0")
def _(w):
    def edit(log):
        log.scans.angle_increment = 0.0
    return ["localize", str(edited(w, "inc0.mcap", edit)), "-o", str(w / "o.mcap")]


@row("odometry: zero quaternion in a window (localize)")
def _(w):
    import fuzzyseg_cli.io.logs as logs
    real = logs.pack_odometry

    def zeroed(track):
        raws = real(track)
        if track.frame_id != "odom":
            return raws
        out = []
        for i, (raw, yaw) in enumerate(zip(raws, track.poses[:, 2], strict=True)):
            q = struct.pack("<dd", np.sin(yaw / 2), np.cos(yaw / 2))
            out.append(raw.replace(q, b"\0" * 16) if 300 <= i < 600 else raw)
        return out
    logs.pack_odometry = zeroed
    try:
        path = edited(w, "zeroq.mcap", lambda log: None)
    finally:
        logs.pack_odometry = real
    return ["localize", str(path), "-o", str(w / "zeroq.res.mcap"), "-q"]


@row("carmen: 200 damaged .gz logs (worst exit code)")
def _(w):
    raw = gzip.compress(carmen_text(w).encode())
    rng = random.Random(0)
    codes: dict[int, int] = {}
    for i in range(200):
        data = bytearray(raw)
        for _ in range(rng.randint(1, 4)):
            data[rng.randrange(len(data))] = rng.randrange(256)
        if rng.random() < 0.3:
            data = data[: rng.randrange(len(data))]
        p = w / "bad.log.gz"
        p.write_bytes(bytes(data))
        rc, err, _, _ = run(["import", "carmen", str(p), "-o", str(w / f"imp{i % 2}.mcap"),
                             "-q"])
        codes[rc] = codes.get(rc, 0) + 1
        if rc not in (0, 1):
            print(f"    case {i}: exit {rc}: {err[-200:]}")
    return ("done", max(codes), f"exit codes {codes}")


@row("sonar: 1 M tiny /sonar messages, localize --sensors laser")
def _(w):
    def edit(log):
        from fuzzyseg_cli.records import SonarReadings
        n = 1_000_000
        t = np.linspace(log.start_ns, log.end_ns, n).astype(np.int64)
        s = log.sonar
        log.sonar = SonarReadings(t, np.arange(n) % 17, np.full(n, 2.0), s.mounts,
                                  s.field_of_view, s.min_range, s.max_range)
    return ["localize", str(edited(w, "sonar1m.mcap", edit)), "--sensors", "laser", "-o",
            str(w / "o.mcap"), "-q"]


@row("rosmap: 20000 x 20000 all-free map, map --from-grid")
def _(w):
    pgm = w / "big.pgm"
    with open(pgm, "wb") as f:
        f.write(b"P5\n20000 20000\n255\n")
        row_ = b"\xfe" * 20000
        for _ in range(20000):
            f.write(row_)
    (w / "big.yaml").write_text("image: big.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    return ["map", "--from-grid", str(w / "big.yaml"), "-o", str(w / "big.json")]


@row("signal: SIGTERM while the output is written (no .part left, old output kept)")
def _(w):
    src = base_log(w, 120.0, "long.mcap")
    out = w / "sig" / "out.mcap"
    out.parent.mkdir(exist_ok=True)
    out.write_bytes(b"old output")
    results = []
    for _ in range(3):
        p = subprocess.Popen(FUZZYSEG + ["segments", str(src), "-o", str(out), "-q"],
                             stderr=subprocess.PIPE)
        deadline = time.time() + 120
        while time.time() < deadline and p.poll() is None:
            if any(x.name.endswith(".part") for x in out.parent.iterdir()):
                p.send_signal(signal.SIGTERM)
                break
            time.sleep(0.002)
        rc = p.wait()
        left = [x.name for x in out.parent.iterdir() if x.name.endswith(".part")]
        results.append((rc, left, out.read_bytes() == b"old output"))
    worst = max(r[0] for r in results)
    return ("done", worst, f"{results}")


@row("log: one scan and one odometry message (localize)")
def _(w):
    def edit(log):
        from fuzzyseg_cli.records import LaserScans, PoseTrack
        s, o = log.scans, log.odom
        log.scans = LaserScans(s.stamps_ns[:1], s.ranges[:1], s.angle_min, s.angle_increment,
                               s.range_min, s.range_max, s.mount, s.frame_id)
        log.odom = PoseTrack(o.stamps_ns[:1], o.poses[:1], o.frame_id, o.child_frame_id)
        log.sonar = None
        log.ground_truth = None
    return ["localize", str(edited(w, "one.mcap", edit)), "-o", str(w / "o.mcap"), "-q"]


@row("log: one scan and one odometry message (segments)")
def _(w):
    return ["segments", str(w / "one.mcap"), "-o", str(w / "s.mcap"), "-q"]


@row("log: one scan and one odometry message (map)")
def _(w):
    return ["map", str(w / "one.mcap"), "--poses", "odometry", "-o", str(w / "m.json"), "-q"]


@row("log: scans with zero beams (segments)")
def _(w):
    def edit(log):
        log.scans.ranges = log.scans.ranges[:, :0]
    return ["segments", str(edited(w, "zero.mcap", edit)), "-o", str(w / "s.mcap")]


@row("line map: NaN coordinate")
def _(w):
    text = office_map(w).read_text().replace('"start": [', '"start": [NaN, ', 1)
    text = text.replace("[NaN, ", "[NaN, 0.0], \"_\": [", 1)
    (w / "nan.json").write_text(text)
    return ["localize", str(base_log(w)), "--map", str(w / "nan.json"), "-o", str(w / "o.mcap")]


@row("line map: inf coordinate")
def _(w):
    text = office_map(w).read_text()
    i = text.index('"start": [') + len('"start": [')
    (w / "inf.json").write_text(text[:i] + "1e999, " + text[i:].split(",", 1)[1])
    return ["localize", str(base_log(w)), "--map", str(w / "inf.json"), "-o", str(w / "o.mcap")]


@row("line map: 100 000 segments (a wall split into pieces), localize")
def _(w):
    from fuzzyseg_cli.io.linemap import save_line_map
    from fuzzyseg_cli.linemap import LineMap
    from fuzzyseg_cli.sim.worlds import load_world
    m = load_world("office")
    pieces = 100_000 // len(m) + 1
    t = np.linspace(0, 1, pieces + 1)
    starts = (m.starts[:, None, :] + t[None, :-1, None] * (m.ends - m.starts)[:, None, :])
    ends = (m.starts[:, None, :] + t[None, 1:, None] * (m.ends - m.starts)[:, None, :])
    mats = np.repeat(m.materials, pieces)
    big = LineMap(starts.reshape(-1, 2)[:100_000], ends.reshape(-1, 2)[:100_000],
                  mats[:100_000])
    save_line_map(big, w / "split.json")
    return ["localize", str(base_log(w)), "--map", str(w / "split.json"), "-o",
            str(w / "o.mcap"), "-q"]


@row("grid: --set grid.cell_size=0.003 (refused within 1 s)")
def _(w):
    return ["localize", str(base_log(w)), "--set", "grid.cell_size=0.003", "-o",
            str(w / "o.mcap")]


for _value in ("inf", "１０", "1_0", "-0.1"):
    row(f"params: --set grid.cell_size={_value}")(
        lambda w, v=_value: ["localize", str(base_log(w)), "--set", f"grid.cell_size={v}",
                             "-o", str(w / "o.mcap")])
for _value in ("-8", "0"):
    row(f"params: --set grid.visibility_bins={_value}")(
        lambda w, v=_value: ["localize", str(base_log(w)), "--set",
                             f"grid.visibility_bins={v}", "-o", str(w / "o.mcap")])


@row("params: TOML cell_size = inf")
def _(w):
    (w / "inf.toml").write_text("[grid]\ncell_size = inf\n")
    return ["localize", str(base_log(w)), "--config", str(w / "inf.toml"), "-o",
            str(w / "o.mcap")]


def _mount(w: Path, name: str, opts: str) -> Path | None:
    d = w / name
    d.mkdir(exist_ok=True)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(d)],
                       capture_output=True)
    return d if r.returncode == 0 else None


@row("out: read-only folder")
def _(w):
    d = _mount(w, "ro", "ro,size=64k")
    if d is None:
        return ("skip", "cannot mount")
    return ["localize", str(base_log(w)), "-o", str(d / "x.mcap")]


@row("out: onto a folder")
def _(w):
    (w / "afolder").mkdir(exist_ok=True)
    return ["localize", str(base_log(w)), "-o", str(w / "afolder")]


@row("out: full disk")
def _(w):
    d = _mount(w, "full", "size=64k")
    if d is None:
        return ("skip", "cannot mount")
    return ["localize", str(base_log(w)), "-o", str(d / "x.mcap")]


@row("out: under /proc")
def _(w):
    return ["localize", str(base_log(w)), "-o", "/proc/fuzzyseg.mcap"]


@row("out: /dev/full (a device)")
def _(w):
    return ["localize", str(base_log(w)), "-o", "/dev/full"]


@row("out: same as input (localize)")
def _(w):
    shutil.copy(base_log(w), w / "same.mcap")
    return ["localize", str(w / "same.mcap"), "-o", str(w / "same.mcap")]


@row("out: same as input (segments)")
def _(w):
    return ["segments", str(w / "same.mcap"), "-o", str(w / "./same.mcap")]


@row("out: same as input (map)")
def _(w):
    return ["map", str(w / "same.mcap"), "-o", str(w / "same.mcap")]


@row("out: same as input (import carmen)")
def _(w):
    (w / "c.log").write_text(carmen_text(w, 20))
    return ["import", "carmen", str(w / "c.log"), "-o", str(w / "c.log")]


@row("carmen: negative stamps")
def _(w):
    (w / "neg.log").write_text(carmen_text(w, 20).replace(" 100", " -100"))
    return ["import", "carmen", str(w / "neg.log"), "-o", str(w / "neg.mcap")]


@row("rosmap: inf resolution")
def _(w):
    (w / "tiny.pgm").write_bytes(b"P5\n4 4\n255\n" + bytes([0, 254, 254, 0] * 4))
    (w / "infres.yaml").write_text("image: tiny.pgm\nresolution: .inf\norigin: [0, 0, 0]\n")
    return ["map", "--from-grid", str(w / "infres.yaml"), "-o", str(w / "m.json")]


@row("rosmap: inf origin")
def _(w):
    (w / "inforig.yaml").write_text("image: tiny.pgm\nresolution: 0.05\norigin: [.inf, 0, 0]\n")
    return ["map", "--from-grid", str(w / "inforig.yaml"), "-o", str(w / "m.json")]


# --------------------------------------------------------------------------- main
def _nan_poses(path: Path) -> str:
    from fuzzyseg_cli.io.results import read_results
    est = read_results(path).estimates
    bad = ~np.isfinite(est.poses).all(axis=1)
    return f"; {int(bad.sum())} NaN poses, {int((bad & est.converged).sum())} converged NaN"


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    work = Path(tempfile.mkdtemp(prefix="bench_hostile."))
    os.environ.setdefault("FUZZYSEG_DEBUG", "")
    bad = 0
    try:
        for name, make in ROWS:
            if argv and not any(a in name for a in argv):
                continue
            spec = make(work)
            if isinstance(spec, tuple) and spec[0] == "skip":
                print(f"SKIP {name}: {spec[1]}")
                continue
            if isinstance(spec, tuple) and spec[0] == "done":
                rc, err, wall, rss = spec[1], spec[2], 0.0, 0.0
            elif isinstance(spec, tuple) and spec[0] == "shell":
                rc, err, wall, rss = run(spec[1], shell=True)
            elif isinstance(spec, tuple):
                rc, err, wall, rss = run(spec[0], stdin=spec[1])
            else:
                rc, err, wall, rss = run(spec)
            lines = err.splitlines()
            ok = rc in (0, 1, 2, 130, 143) and "Traceback" not in err and \
                not any("Warning" in x for x in lines)
            if rc in (1, 2) and len(lines) != 1:
                ok = False
            extra = ""
            if "no NaN pose" in name or "zero quaternion" in name:
                res = next((Path(a) for a in (spec if isinstance(spec, list) else [])
                            if a.endswith(".res.mcap")), None)
                if res is not None and res.exists():
                    extra = _nan_poses(res)
            bad += not ok
            shown = err.replace("\n", " | ")[:240]
            print(f"{'ok  ' if ok else 'FAIL'} exit {rc:>3}  {wall:6.1f} s {rss:7.0f} MB  "
                  f"{name}{extra}\n       {shown}", flush=True)
    finally:
        for d in ("ro", "full"):
            subprocess.run(["umount", str(work / d)], capture_output=True)
        shutil.rmtree(work, ignore_errors=True)
    print(f"{bad} rows failed")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())

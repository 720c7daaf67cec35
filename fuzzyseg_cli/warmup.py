"""Compile every numeric kernel once, at install time (``make install``).

    python -m fuzzyseg_cli.warmup [--user] [--force] [--quiet]

By default the kernels are built into the package's own folder of installed kernels,
``_kernels/CODE_ID/`` (io/cache.installed_dir; docs/formats.md "Caches"): numba's cache
folder is pointed at a temporary folder beside it, the commands a user types run on short
logs made here (:func:`steps`), and the folder is renamed into place once all of them
succeeded, so a half-built folder is never used. A run whose user cache lacks these
kernels copies them in first (io/cache.seed_compiled_code), so no run compiles them,
whatever happens to the user cache. Nothing is done when this code's folder exists already
(``--force`` rebuilds it); the folders of other code are removed. ``--user`` (or a package
folder that cannot be written) fills the user cache folder instead, as a first run would.
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

WARMUP_SECONDS = 30  # s of simulated log: long enough to converge and track


def warm_band_index() -> None:
    """Compile the band index's build kernels, which a run whose band index is already in
    the cache never calls: the bucketed visibility sweep (maps of more than
    ``VISIBILITY_BRUTE_MAX`` segments), the dilation and the collinear candidates."""
    import numpy as np

    from .config import Config
    from .grid.belief import PossibilityGrid
    from .grid.observe import VISIBILITY_BRUTE_MAX, build_band_index
    from .linemap import LineMap

    rng = np.random.default_rng(0)
    n = VISIBILITY_BRUTE_MAX + 8
    starts = rng.uniform(0.0, 3.0, (n, 2))
    line_map = LineMap(starts, starts + rng.uniform(-0.3, 0.3, (n, 2)), np.array(["wall"] * n))
    cfg = Config().grid
    build_band_index(PossibilityGrid.ignorance(line_map, cfg), line_map, cfg, "laser", 2.0)


def warm_collinear_growth() -> None:
    """Compile the collinear growth of maps of more than ``COLLINEAR_EXACT_MAX`` segments
    (a big floor; grid/observe.collinear_extents), on that many random short segments."""
    import math

    import numpy as np

    from .config import Config
    from .geometry import line_from_endpoints
    from .grid.observe import COLLINEAR_EXACT_MAX, collinear_extents
    from .linemap import LineMap

    rng = np.random.default_rng(0)
    n = COLLINEAR_EXACT_MAX + 8
    starts = rng.uniform(0.0, 100.0, (n, 2))
    line_map = LineMap(starts, starts + rng.uniform(-0.5, 0.5, (n, 2)), np.array(["wall"] * n))
    cfg = Config().grid
    p, phi = line_from_endpoints(line_map.starts, line_map.ends)
    collinear_extents(line_map, p, phi, cfg.collinear_gap, cfg.collinear_offset,
                      math.radians(cfg.collinear_angle_deg))


def warm_predict() -> None:
    """Compile the motion update's kernels for regions of total ignorance (grid/predict:
    a moved rectangle of at least ``_UNIFORM_MIN`` cells of alike full heading sets, which
    the short warm-up log may not reach): a few moves of an ignorant grid of 130 × 130
    cells, as localize calls them."""
    import importlib

    import numpy as np

    from .config import Config
    from .grid.belief import PossibilityGrid
    from .linemap import LineMap

    predict = importlib.import_module(".grid.predict", __package__)
    cfg = Config().grid
    side = 120 * cfg.cell_size  # m
    line_map = LineMap(np.array([[0.0, 0.0], [0.0, side]]),
                       np.array([[side, 0.0], [side, side]]), np.array(["wall"] * 2))
    grid = PossibilityGrid.ignorance(line_map, cfg)
    for delta in ([0.3, 0.0, 0.05], [0.0, 0.25, -0.1]):
        predict.predict(grid, np.array(delta), cfg)


def steps(tmp: Path) -> list[list[str]]:
    """The CLI commands the warm-up runs, in a work folder ``tmp``: between them they call
    every kernel with every argument type a user's runs call it with."""
    log = str(tmp / "warm.mcap")
    return [
        ["simulate", "--world", "office", "--duration", str(WARMUP_SECONDS), "--out", log],
        ["segments", log, "--out", str(tmp / "warm.segments.mcap")],
        ["map", log, "--out", str(tmp / "warm.map.json")],
        ["localize", log, "--out", str(tmp / "warm.localized.mcap")],
        ["localize", log, "--sensors", "laser", "--out", str(tmp / "warm.laser.localized.mcap")],
        # the one-hypothesis belief has kernels of its own (grid/predict.py, update.py)
        ["localize", log, "--sensors", "laser", "--set", "grid.belief=paper", "--out",
         str(tmp / "warm.paper.localized.mcap")],
        # a fuzzy segment map (from `map`, as for a real log): its band index, as built
        # (not read from the cache), has arrays of another memory layout
        ["localize", log, "--map", str(tmp / "warm.map.json"), "--sensors", "laser", "--out",
         str(tmp / "warm.fuzzymap.localized.mcap")],
    ]


def run_steps(quiet: bool = True) -> int:
    """Run :func:`steps` and :func:`warm_band_index` in this process (numba's cache folder
    as configured); the first non-zero exit status, or 0."""
    from .cli import main as cli_main

    with tempfile.TemporaryDirectory(prefix="fuzzyseg-warmup-") as tmp:
        for args in steps(Path(tmp)):
            t0 = time.process_time()
            rc = cli_main([*args, "--quiet"])
            if not quiet:
                print(f"  {args[0]}: {time.process_time() - t0:.1f} s CPU", file=sys.stderr,
                      flush=True)
            if rc != 0:
                return rc
    warm_band_index()
    warm_collinear_growth()
    warm_predict()
    return 0


def _writable(folder: Path) -> bool:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
    except OSError:
        return False
    return True


def build_installed(force: bool = False, quiet: bool = False) -> int:
    """Build this code's installed kernels (io/cache.installed_dir) unless they exist; an
    exit status. Call before numba is imported."""
    from .io import cache

    root = cache.installed_root()
    target = root / cache.code_id()
    if target.is_dir() and not force:
        return 0
    root.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=".build-", dir=root))
    arrays = tempfile.mkdtemp(prefix="fuzzyseg-warmup-cache-")
    saved = {k: os.environ.get(k) for k in ("NUMBA_CACHE_DIR", "FUZZYSEG_CACHE_DIR",
                                            "FUZZYSEG_NO_CACHE", "FUZZYSEG_NO_INSTALLED_KERNELS")}
    # everything compiles into the staging folder; the warm-up's own arrays (band index)
    # go to a folder of its own, not the user's
    os.environ.update({"NUMBA_CACHE_DIR": str(staging), "FUZZYSEG_CACHE_DIR": arrays,
                       "FUZZYSEG_NO_CACHE": "0", "FUZZYSEG_NO_INSTALLED_KERNELS": "1"})
    try:
        rc = run_steps(quiet)
        if rc != 0:
            return rc
        if force and target.is_dir():
            shutil.rmtree(target, ignore_errors=True)
        try:
            os.rename(staging, target)
        except OSError:  # another build finished first: keep that one
            pass
        for other in root.iterdir():
            if other.name != target.name and not other.name.startswith("."):
                shutil.rmtree(other, ignore_errors=True)
        cache._remove_stale_tmp(root.glob(".build-*"))
        return 0
    finally:
        shutil.rmtree(staging, ignore_errors=True)
        shutil.rmtree(arrays, ignore_errors=True)
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    quiet = "--quiet" in argv or "-q" in argv
    t0 = time.process_time()
    from .io import cache

    user = "--user" in argv or not _writable(cache.installed_root())
    target = cache.installed_root() / cache.code_id()
    if not user and target.is_dir() and "--force" not in argv:
        if not quiet:
            print(f"fuzzyseg: the kernels are compiled already ({target})", file=sys.stderr)
        return 0
    if not quiet:
        where = "the user cache folder" if user else str(cache.installed_root())
        print(f"fuzzyseg: compiling the numeric kernels into {where} (once) ...",
              file=sys.stderr, flush=True)
    if user:
        rc = run_steps(quiet)
    else:
        rc = build_installed(force="--force" in argv, quiet=quiet)
    if rc == 0 and not quiet:
        print(f"fuzzyseg: kernels ready ({time.process_time() - t0:.0f} s CPU)",
              file=sys.stderr)
    return rc


if __name__ == "__main__":
    sys.exit(main())

"""Fill the cache once, so that a user's first real run does not compile (``make install``).

Runs the commands a user types on a short simulated log in a temporary folder: simulate,
segments, map and localize (laser + sonar and laser only), through :func:`cli.main`, so
that the same cache folder is used as in later runs (docs/formats.md "Caches").

    python -m fuzzyseg_cli.warmup [--quiet]
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

from .cli import main as cli_main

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


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    quiet = "--quiet" in argv or "-q" in argv
    t0 = time.process_time()
    if not quiet:
        print("fuzzyseg: compiling the numeric kernels into the cache folder (once) ...",
              file=sys.stderr, flush=True)
    with tempfile.TemporaryDirectory(prefix="fuzzyseg-warmup-") as tmp:
        log = str(Path(tmp) / "warm.mcap")
        steps = [["simulate", "--world", "office", "--duration", str(WARMUP_SECONDS), "--out",
                  log],
                 ["segments", log, "--out", str(Path(tmp) / "warm.segments.mcap")],
                 ["map", log, "--out", str(Path(tmp) / "warm.map.json")],
                 ["localize", log, "--out", str(Path(tmp) / "warm.localized.mcap")],
                 ["localize", log, "--sensors", "laser", "--out",
                  str(Path(tmp) / "warm.laser.localized.mcap")],
                 # the one-hypothesis belief has kernels of its own (grid/predict.py, update.py)
                 ["localize", log, "--sensors", "laser", "--set", "grid.belief=paper", "--out",
                  str(Path(tmp) / "warm.paper.localized.mcap")]]
        for args in steps:
            rc = cli_main([*args, "--quiet"])
            if rc != 0:
                return rc
    warm_band_index()
    if not quiet:
        print(f"fuzzyseg: kernels compiled and cached ({time.process_time() - t0:.0f} s CPU)",
              file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

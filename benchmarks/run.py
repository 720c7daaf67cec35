"""`make bench`: run every benchmarks/bench_*.py in turn (each has ``main(argv)``).

Run one alone with ``python -m benchmarks.bench_localize`` (or pass its name here:
``python -m benchmarks.run localize``).
"""

from __future__ import annotations

import importlib
import sys
import time
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    here = Path(__file__).parent
    names = sorted(p.stem for p in here.glob("bench_*.py"))
    if argv:
        names = [n for n in names if n.removeprefix("bench_") in argv or n in argv]
    status = 0
    for name in names:
        print(f"\n=== {name} ===", flush=True)
        t0 = time.perf_counter()
        module = importlib.import_module(f"benchmarks.{name}")
        rc = module.main([]) or 0
        print(f"=== {name}: {time.perf_counter() - t0:.0f} s, exit {rc}", flush=True)
        status = status or rc
    return status


if __name__ == "__main__":
    sys.exit(main())

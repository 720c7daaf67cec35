"""The CLI's allocator setting (docs/formats.md "Memory"): freed grid-sized blocks are reused,
not returned to the kernel and faulted in again."""

from __future__ import annotations

import subprocess
import sys

import pytest

PROBE = """
import resource, sys
import numpy as np
if sys.argv[1] == "tuned":
    from fuzzyseg_cli.cli import _tune_allocator
    _tune_allocator()
def cycle():  # four 8 MiB arrays at once, as a cycle's grid-sized temporaries, then freed
    arrays = [np.ones(1 << 20) for _ in range(4)]
    del arrays
cycle()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(20):
    cycle()
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


def _faults(mode: str) -> int:
    out = subprocess.run([sys.executable, "-c", PROBE, mode], check=True,
                         capture_output=True, text=True)
    return int(out.stdout.strip())


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_tuned_allocator_reuses_freed_blocks() -> None:
    plain, tuned = _faults("plain"), _faults("tuned")
    # with glibc's defaults the freed 32 MiB go back to the kernel at every cycle (trimmed
    # or unmapped) and are faulted in again: ~2 k page faults per cycle
    assert plain > 20 * 1000
    assert tuned < plain / 20

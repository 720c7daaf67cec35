"""A signal is not held back for a whole-grid motion update: predict moves the rows in
chunks, so that Python's signal handler (the CLI's SIGTERM) runs between compiled calls."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

CHILD = r"""
import math, signal, sys, time
import numpy as np
from fuzzyseg_cli.config import GridConfig
from fuzzyseg_cli.grid.belief import FULL, PossibilityGrid
from fuzzyseg_cli.grid.predict import predict

def stop(*_):
    print("stopped", flush=True)
    sys.exit(143)

rng = np.random.default_rng(0)
f32 = np.float32
small = PossibilityGrid(0.1, (0.0, 0.0), np.ones((30, 30), f32), np.zeros((30, 30), f32),
                        np.full((30, 30), FULL, f32), np.full((30, 30), FULL, f32),
                        np.zeros((30, 30), f32))
predict(small, np.array([0.5123, 0.0117, 0.01]), GridConfig())  # compiled (or cached) first
shape = (1400, 1400)
# any heading everywhere, but no two neighbours alike: every cell is moved along every heading
grid = PossibilityGrid(0.1, (0.0, 0.0), rng.uniform(0.5, 1.0, shape).astype(f32),
                       np.zeros(shape, f32), np.full(shape, FULL, f32),
                       np.full(shape, FULL, f32), np.zeros(shape, f32))
signal.signal(signal.SIGTERM, stop)
print("ready", flush=True)
t = time.process_time()
predict(grid, np.array([1.1123, 0.0213, 0.02]), GridConfig())
print("finished", time.process_time() - t, flush=True)
"""


@pytest.mark.slow
def test_sigterm_lands_during_a_whole_grid_predict() -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    child = subprocess.Popen([sys.executable, "-c", CHILD], stdout=subprocess.PIPE, text=True,
                             env=env)
    try:
        assert child.stdout.readline().strip() == "ready"
        time.sleep(0.5)  # inside predict: the whole move takes tens of seconds
        child.send_signal(signal.SIGTERM)
        sent = time.monotonic()
        line = child.stdout.readline().strip()
        child.wait(timeout=60)
        latency = time.monotonic() - sent
    finally:
        child.kill()
        child.wait()
    assert line == "stopped"  # the handler ran before predict returned
    assert child.returncode == 143
    assert latency < 5.0  # one chunk (~0.1 s of CPU), not the whole move

"""Belief snapshots: cropped without losing a written cell, bounded in total, spread over
the whole run."""

import numpy as np

from fuzzyseg_cli.snapshots import WRITTEN_ZERO, SnapshotLog, crop


def _written(h):
    return np.clip(np.rint(np.nan_to_num(h) * 100.0), 0, 100).astype(np.int8)


def test_crop_keeps_every_written_cell():
    rng = np.random.default_rng(3)
    h = np.zeros((60, 80), np.float32)
    h[20:25, 30:41] = rng.random((5, 11))
    h[0, 0] = WRITTEN_ZERO / 2  # written as 0: may be cut
    part, (x0, y0) = crop(h, (-1.0, 2.0), 0.1, margin=2)
    assert part.shape == (5 + 4, 11 + 4)
    assert (x0, y0) == (-1.0 + 28 * 0.1, 2.0 + 18 * 0.1)
    full = np.zeros_like(h)
    full[18:27, 28:43] = part
    assert np.array_equal(_written(full), _written(h))


def test_crop_of_an_empty_belief_is_one_cell():
    part, _ = crop(np.zeros((5, 5)), (0.0, 0.0), 0.1)
    assert part.shape == (1, 1)


def test_total_is_capped_and_spans_the_run():
    log = SnapshotLog(period=1.0, max_mb=0.05)  # 50 kB: about 12 snapshots of 4 kB
    h = np.ones((32, 32), np.float32)  # no cell to crop: 4 kB each
    for t in range(0, 600):
        log.offer(t * 10**9, h, 0.1, (0.0, 0.0))
    stamps = [s.stamp_ns // 10**9 for s in log.snapshots]
    assert log.bytes <= 50_000 and len(stamps) >= 6
    assert stamps[0] == 0 and stamps[-1] >= 500  # still covers the whole run
    assert np.all(np.diff(stamps) == stamps[1] - stamps[0])  # evenly


def test_period_zero_keeps_every_cycle():
    log = SnapshotLog(period=0.0)
    for t in range(3):
        log.offer(t, np.ones((3, 3)), 0.1, (0.0, 0.0))
    assert len(log.snapshots) == 3


def test_a_snapshot_reads_back_as_the_hundredths_belief_carries():
    rng = np.random.default_rng(0)
    heights = rng.random((30, 40)).astype(np.float32)
    log = SnapshotLog(period=0.0)
    log.offer(0, heights, 0.1, (0.0, 0.0))
    back = log.snapshots[0].heights
    assert back.shape == heights.shape
    assert np.array_equal(np.rint(back * 100.0), np.clip(np.rint(heights * 100.0), 0, 100))

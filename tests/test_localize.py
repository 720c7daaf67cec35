"""A short simulated run: global localization from total ignorance converges near the truth."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fuzzyseg_cli.config import Config
from fuzzyseg_cli.errors import FuzzysegError
from fuzzyseg_cli.localize import localize
from fuzzyseg_cli.sim.simulate import simulate
from fuzzyseg_cli.sim.worlds import load_world


@pytest.fixture(scope="module")
def office_log():
    world = load_world("office")
    config = Config()
    return world, simulate(world, dataclasses.replace(config.sim, duration=25.0, seed=0),
                           world_name="office")


def test_short_office_run_converges_near_the_truth(office_log) -> None:
    world, log = office_log
    run = localize(log, world, Config())
    e = run.estimates
    assert len(e) == len(log.scans)
    assert e.converged.any()
    first = int(np.argmax(e.converged))
    assert (e.stamps_ns[first] - log.start_ns) * 1e-9 < 10.0
    gt = log.ground_truth
    t = (e.stamps_ns - gt.stamps_ns[0]).astype(float)
    tg = (gt.stamps_ns - gt.stamps_ns[0]).astype(float)
    err = np.hypot(e.poses[:, 0] - np.interp(t, tg, gt.poses[:, 0]),
                   e.poses[:, 1] - np.interp(t, tg, gt.poses[:, 1]))
    assert np.median(err[first:]) < 0.15
    assert run.run_info.cycles == len(e)
    assert run.run_info.cpu_s > 0
    assert run.beliefs and run.beliefs[0].heights.shape[0] > 10


def test_unknown_sensor_is_a_user_error(office_log) -> None:
    world, log = office_log
    with pytest.raises(FuzzysegError):
        localize(log, world, Config(), sensors=("radar",))


def test_observations_are_cut_to_the_observation_range() -> None:
    import numpy as np

    from fuzzyseg_cli.localize import clip_to_range
    from fuzzyseg_cli.records import FuzzySegments, Sensor

    segs = FuzzySegments(np.array([2.0, 20.0]), np.array([0.0, 0.0]), np.zeros((2, 4)),
                         np.zeros((2, 4)), np.array([[2.0, -10.0], [20.0, -1.0]]),
                         np.array([[2.0, 10.0], [20.0, 1.0]]), np.array([50, 50]),
                         np.array([Sensor.LASER] * 2, np.int8), np.zeros(2, np.int64))
    out = clip_to_range(segs, 8.0)
    assert len(out) == 1  # the wall 20 m away is dropped
    assert np.allclose(np.abs(out.start[0, 1]), np.sqrt(64 - 4)) and out.rho[0] == 2.0
    assert np.allclose(np.hypot(*out.end[0]), 8.0)


def test_a_cycles_observations_go_in_strongest_first(office_log, monkeypatch) -> None:
    # the gate judges a weak segment (clutter) against a belief the walls have shaped
    from fuzzyseg_cli.grid.observe import Observer

    world, log = office_log
    seen: list[tuple[object, int]] = []
    readings_of: dict[int, np.ndarray] = {}  # id of a cycle's prepared rows -> their k
    prepare, kernel_args = Observer.prepare, Observer.kernel_args

    def preparing(self, segs):  # noqa: ANN001, ANN202
        rows = prepare(self, segs)
        readings_of[id(rows)] = np.asarray(segs.k)
        return rows

    def recording(self, rows, i, window=None, grid=None):  # noqa: ANN001, ANN202
        seen.append((rows, int(readings_of[id(rows)][i])))  # a cycle's rows: one object
        return kernel_args(self, rows, i, window, grid)

    monkeypatch.setattr(Observer, "prepare", preparing)
    monkeypatch.setattr(Observer, "kernel_args", recording)
    short = dataclasses.replace(log.scans, stamps_ns=log.scans.stamps_ns[:40],
                                ranges=log.scans.ranges[:40])
    localize(dataclasses.replace(log, scans=short), world, Config(), sensors=("laser",))
    cycles: list[list[int]] = []
    for j, (segs, k) in enumerate(seen):
        if j == 0 or segs is not seen[j - 1][0]:
            cycles.append([])
        cycles[-1].append(k)
    assert sum(len(v) > 1 for v in cycles) >= 5
    assert all(v == sorted(v, reverse=True) for v in cycles)


def _standing(loc, log, odoms, start: int = 0):  # noqa: ANN001, ANN202
    """Step ``loc`` with the log's first scan at 10 Hz from cycle ``start``, at the odometric
    poses ``odoms``; the last estimate."""
    from fuzzyseg_cli.localize import Readings

    t0, scan = int(log.scans.stamps_ns[0]), log.scans.ranges[0]
    est = None
    for i, odom in enumerate(odoms, start):
        est = loc.step(Readings(t0 + i * 100_000_000, np.asarray(odom, float), 0.0, scan))
    return est


def _grid_cfg(**kw) -> Config:  # noqa: ANN003
    cfg = Config()
    return dataclasses.replace(cfg, grid=dataclasses.replace(cfg.grid, **kw))


def test_a_standing_robot_is_updated_every_nomotion_period_until_the_first_fix(office_log):
    # the Olin bag stands still for 10.7 s: without these updates its first view is all
    from fuzzyseg_cli.localize import Localizer

    world, log = office_log
    still = [log.odom.poses[0]] * 31  # 3 s standing
    for period, updates in ((0.5, 7), (0.25, 11), (0.0, 1)):  # 0.25: every third scan
        cfg = _grid_cfg(nomotion_period=period, min_updates=10**6, standing_span=0.0)
        loc = Localizer(world, cfg, log.scans, None)
        _standing(loc, log, still)
        assert loc.updates == updates


def test_a_tracked_robot_coming_to_rest_is_updated_once(office_log):
    # the last update was on the move; the scan at rest places the pose where it stopped
    from fuzzyseg_cli.localize import Localizer

    world, log = office_log
    p0 = np.asarray(log.odom.poses[0], float)
    p1 = p0 + np.array([0.03, 0.0, 0.02])  # below update_min_d and update_min_a_deg
    for period, updates in ((0.5, 2), (0.0, 1)):
        loc = Localizer(world, _grid_cfg(nomotion_period=period), log.scans, None)
        _standing(loc, log, [p0])
        loc._tracking = True  # as after a fix
        _standing(loc, log, [p1] * 10)  # moves 3 cm, then stands: one update at rest
        assert loc.updates == updates


def test_a_robot_standing_since_its_first_update_converges_after_standing_span(office_log):
    # its repeated views are not new evidence, so their number (min_updates) does not decide:
    # one hypothesis holding for standing_span does (docs/method.md §5.7 "Standing fix")
    from fuzzyseg_cli.localize import Localizer

    world, log = office_log
    truth = np.asarray(log.ground_truth.poses[0], float)
    still = [log.odom.poses[0]] * 41  # 4 s standing at 10 Hz, views every 0.3 s
    first = {}
    for span in (2.0, 1.0, 0.0):
        loc = Localizer(world, _grid_cfg(standing_span=span), log.scans, None)
        flags = []
        for i, odom in enumerate(still):
            est = _standing(loc, log, [odom], start=i)
            flags.append(est.converged)
        first[span] = flags.index(True) if any(flags) else None
        assert loc.updates < loc.config.grid.min_updates
        if first[span] is not None:
            assert np.hypot(*(est.pose[:2] - truth[:2])) < 0.2
            assert all(flags[first[span]:])  # a fix once given stands while the robot does
    assert first[0.0] is None  # min_updates alone: 14 views of one place are no fix
    assert first[1.0] is not None and first[2.0] is not None
    assert 9 <= first[1.0] < first[2.0] <= 24  # cycles: >= 0.9 s, <= 2.4 s of standing


def test_a_standing_fix_needs_one_hypothesis_over_the_whole_span(office_log):
    from fuzzyseg_cli.grid.estimate import Estimate
    from fuzzyseg_cli.localize import Localizer

    world, log = office_log
    loc = Localizer(world, _grid_cfg(standing_span=1.0), log.scans, None)
    box = (np.zeros(2), np.zeros(2), np.zeros(2))

    def est(x: float, theta: float = 0.0, converged: bool = True) -> Estimate:
        return Estimate(np.array([x, 0.0, theta]), 0.9, converged, *box)

    s = 1_000_000_000
    assert not loc._standing_fix(0, est(0.0))
    assert not loc._standing_fix(s // 2, est(0.1))
    assert loc._standing_fix(s, est(0.2))  # within track_radius of the first: one hypothesis
    assert not loc._standing_fix(s + 1, est(0.9))  # 0.9 m away: its span starts again
    assert not loc._standing_fix(2 * s, est(0.9, np.pi))  # turned 180 deg: again
    assert not loc._standing_fix(3 * s, est(0.9, np.pi, converged=False))  # a gap in the fix
    assert not loc._standing_fix(3 * s + 1, est(0.9, np.pi))
    assert loc._standing_fix(4 * s + 1, est(0.9, np.pi))
    loc._still = False  # the robot moved once: min_updates decides
    assert not loc._standing_fix(9 * s, est(0.9, np.pi))


def test_a_robot_that_moved_before_standing_gets_no_standing_fix(office_log):
    from fuzzyseg_cli.localize import Localizer

    world, log = office_log
    p0 = np.asarray(log.odom.poses[0], float)
    c, s = np.cos(p0[2]), np.sin(p0[2])
    p1 = p0 + np.array([0.15 * c, 0.15 * s, 0.0])  # one step of 15 cm, then standing 4 s
    loc = Localizer(world, _grid_cfg(standing_span=1.0), log.scans, None)
    ests = [_standing(loc, log, [p0])] + [_standing(loc, log, [p1], start=i + 1)
                                          for i in range(40)]
    assert not loc._still and loc.updates < loc.config.grid.min_updates
    assert not any(e.converged for e in ests)


def test_a_slowly_moving_robot_gets_no_nomotion_updates(office_log):
    # 2 cm per 10 Hz cycle is not at rest: updates only every update_min_d, as the paper
    from fuzzyseg_cli.localize import Localizer

    world, log = office_log
    p0 = np.asarray(log.odom.poses[0], float)
    c, s = np.cos(p0[2]), np.sin(p0[2])
    creeping = [p0 + np.array([0.02 * i * c, 0.02 * i * s, 0.0]) for i in range(31)]
    counts = []
    for period in (0.25, 0.0):
        cfg = _grid_cfg(nomotion_period=period, min_updates=10**6)
        loc = Localizer(world, cfg, log.scans, None)
        _standing(loc, log, creeping)
        counts.append(loc.updates)
    assert counts[0] == counts[1] >= 6

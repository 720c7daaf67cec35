
"""Behaviour of the fuzzy grid: predict, sensor model, update, estimate."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fuzzyseg_cli.config import GridConfig
from fuzzyseg_cli.grid.belief import FULL, PossibilityGrid
from fuzzyseg_cli.grid.estimate import estimate
from fuzzyseg_cli.grid.observe import Observer, SensorModel
from fuzzyseg_cli.grid.predict import predict
from fuzzyseg_cli.grid.update import moved_enough, update
from fuzzyseg_cli.linemap import LineMap
from fuzzyseg_cli.records import FuzzySegments, Sensor

BOX = LineMap(np.array([[0, 0], [6, 0], [6, 4], [0, 4]], float),
              np.array([[6, 0], [6, 4], [0, 4], [0, 0]], float), np.array(["wall"] * 4))


def _peak(grid: PossibilityGrid, x: float, y: float, theta: float, core: float = 0.02,
          support: float = 0.05) -> tuple[int, int]:
    grid.height[:] = 1e-6
    grid.bias[:] = 1e-3
    r, c = grid.cell_of(x, y)
    grid.height[r, c] = 1.0
    grid.heading[r, c] = theta
    grid.core[r, c] = core
    grid.support[r, c] = support
    return r, c


def _plateau(grid: PossibilityGrid, height: float = 1.0, theta: float = 0.0,
             core: float = 0.02, support: float = 0.05) -> tuple[int, int]:
    """A one-cell-wide corridor plateau, 15 cells (1.4 m) along y from (1.05, 1.05) m:
    returns its first row and its column."""
    r0, c = _peak(grid, 1.05, 1.05, 0.0)
    grid.height[r0:r0 + 15, c] = height
    grid.heading[r0:r0 + 15, c] = theta
    grid.core[r0:r0 + 15, c] = core
    grid.support[r0:r0 + 15, c] = support
    return r0, c


def _segment(rho: float, theta: float, half_len: float) -> FuzzySegments:
    n = np.array([math.cos(theta), math.sin(theta)])
    u = np.array([-n[1], n[0]])
    foot = rho * n
    tr = np.array([[-0.03, -0.015, 0.015, 0.03]])
    tt = np.array([[-0.01, -0.005, 0.005, 0.01]])
    return FuzzySegments(np.array([rho]), np.array([theta]), tr, tt, (foot - half_len * u)[None],
                         (foot + half_len * u)[None], np.array([100]),
                         np.array([Sensor.LASER], np.int8),
                         np.array([0]))


def test_predict_moves_a_peak_along_its_heading_and_blurs() -> None:
    cfg = GridConfig()
    g = PossibilityGrid.ignorance(BOX, cfg)
    _peak(g, 2.05, 2.05, math.pi / 2)  # facing +y
    out = g
    predict(out, np.array([0.5, 0.0, 0.1]), cfg)
    r, c = np.unravel_index(np.argmax(out.height), out.shape)
    xs, ys = out.cell_centres()
    assert abs(xs[c] - 2.05) < 0.11 and abs(ys[r] - 2.55) < 0.11  # moved 0.5 m along +y
    assert abs(out.heading[r, c] - (math.pi / 2 + 0.1)) < 1e-3  # heading rotated by Δθ
    assert out.core[r, c] > 0.02 and out.support[r, c] > 0.05  # heading widened
    # the position blur (blur_min + blur_per_m · 0.5 m + blur_per_rad · 0.1 rad) is less
    # than a cell: owed, not lost
    assert out.blur_debt == pytest.approx(cfg.blur_min + cfg.blur_per_m * 0.5
                                          + cfg.blur_per_rad * 0.1)
    assert (out.height >= 0.99).sum() == 1
    # once the debt adds up to a cell, the peak dilates by one cell each way
    predict(out, np.array([1.5, 0.0, 0.0]), cfg)
    assert (out.height >= 0.99).sum() >= 9
    assert out.blur_debt < cfg.cell_size


def test_predict_blur_grows_with_the_turn() -> None:
    """A turn in place owes position blur too (AMCL's alpha4), standing still only blur_min."""
    cfg = GridConfig()
    g = PossibilityGrid.ignorance(BOX, cfg)
    _peak(g, 2.05, 2.05, 0.0)
    cfg = dataclasses.replace(cfg, blur_per_rad=0.05)
    turned, straight = g.copy(), g.copy()
    predict(turned, np.array([0.0, 0.0, 0.6]), cfg)
    predict(straight, np.array([0.0, 0.0, 0.0]), cfg)
    assert turned.blur_debt == pytest.approx(cfg.blur_min + cfg.blur_per_rad * 0.6)
    assert straight.blur_debt == pytest.approx(cfg.blur_min)


def test_predict_spreads_a_vague_heading_in_every_direction() -> None:
    cfg = GridConfig()
    g = PossibilityGrid.ignorance(BOX, cfg)
    _peak(g, 3.05, 2.05, 0.0, core=FULL, support=FULL)
    out = g
    predict(out, np.array([0.5, 0.0, 0.0]), cfg)
    for x, y in ((3.55, 2.05), (2.55, 2.05), (3.05, 2.55), (3.05, 1.55)):
        assert out.possibility(x, y, 0.0) > 0.9


def test_sensor_model_peaks_at_the_right_distance_and_heading() -> None:
    cfg = GridConfig()
    g = PossibilityGrid.ignorance(BOX, cfg)
    ob = Observer(g, BOX, cfg)
    # wall x = 6 seen 1.5 m straight ahead: robot at x = 4.5 facing +x (or any cell 1.5 m
    # from some wall, with the matching heading)
    sm = ob.model(_segment(1.5, 0.0, 0.5), 0)
    xs, ys = g.cell_centres()
    cols = g.shape[1]
    x, y = xs[sm.cells % cols], ys[sm.cells // cols]
    top = sm.height >= 0.99
    near_x6 = top & (np.abs(x - 4.5) < 0.1) & (np.abs(y - 2.0) < 1.0)
    assert near_x6.any()
    k = np.nonzero(near_x6)[0][0]
    assert abs(sm.heading[k]) < 0.02  # facing the wall: heading 0
    # every top cell lies 1.5 m (± half a band) from some wall
    d_walls = np.stack([x, 6.0 - x, y, 4.0 - y])
    assert np.all(np.abs(d_walls[:, top] - 1.5).min(axis=0) < 0.25)


def test_update_never_wipes_the_grid_and_raises_the_bias() -> None:
    cfg = GridConfig()
    g = PossibilityGrid.ignorance(BOX, cfg)
    empty = np.zeros(0, np.float32)
    nothing = SensorModel(np.zeros(0, np.int32), empty, empty, empty, empty, empty,
                          cfg.obs_floor)
    before = g.copy()
    m, applied = update(g, nothing, cfg)  # explains nothing anywhere: an outlier, left out
    assert not applied and m == pytest.approx(cfg.obs_floor)
    assert np.array_equal(g.height, before.height) and np.array_equal(g.bias, before.bias)
    no_gate = dataclasses.replace(cfg, outlier_gate=0.0)
    for _ in range(50):
        assert update(g, nothing, no_gate)[1]
    assert g.height.max() == 1.0
    assert g.bias.min() >= cfg.bias_floor
    assert estimate(g, cfg).converged is False


@pytest.mark.parametrize("belief", ["paper", "hypotheses"])
def test_update_converges_on_consistent_observations(belief: str) -> None:
    cfg = GridConfig(belief=belief)
    # the box with a short wall that breaks its symmetry
    m = LineMap(np.vstack([BOX.starts, [[3.0, 4.0]]]), np.vstack([BOX.ends, [[3.0, 3.0]]]),
                np.array(["wall"] * 5))
    g = PossibilityGrid.ignorance(m, cfg)
    ob = Observer(g, m, cfg)
    # robot at (4.5, 1.0) facing +x: wall x=6 at 1.5 ahead, wall y=0 at 1.0 right,
    # wall y=4 at 3.0 left
    segs = FuzzySegments.concat([_segment(1.5, 0.0, 0.8), _segment(1.0, -math.pi / 2, 1.0),
                                 _segment(3.0, math.pi / 2, 1.0)])
    for i in range(len(segs)):
        update(g, ob.model(segs, i), cfg)
    # in the symmetric box alone (1.5, 3.0) facing -x would look the same: two blobs
    assert estimate(g, cfg).converged is False
    # the short wall x=3 (y from 3 to 4) seen 1.5 m to the left-behind, as a segment
    # facing -x in the robot frame, picks one of them
    short = _segment(1.5, math.pi, 0.5)
    short.start[:] = [[-1.5, 2.0]]
    short.end[:] = [[-1.5, 3.0]]
    update(g, ob.model(short, 0), cfg)
    # ... but (4.5, 3.05) facing -x also sees all four: the short wall 1.5 m ahead, y = 4
    # 0.95 m right, y = 0 3.05 m left and the wall x = 6 behind-left. The paper's one
    # heading set per cell drops that pose; two hypotheses per cell keep it
    twin = g.possibility(4.5, 3.05, math.pi)
    if belief == "hypotheses":
        assert twin == pytest.approx(1.0) and estimate(g, cfg).converged is False
        # the wall x = 6 seen 1.5 m ahead over y = -1..0 in the robot frame: only the true
        # pose sees it (from the twin that is the short wall x = 3, 0.8 m short of it)
        ahead = _segment(1.5, 0.0, 1.0)
        ahead.start[:] = [[1.5, -0.9]]
        ahead.end[:] = [[1.5, 0.9]]
        update(g, ob.model(ahead, 0), cfg)
        assert g.possibility(4.5, 3.05, math.pi) < 0.5
    else:
        assert twin < 0.5
    est = estimate(g, cfg)
    pose, bx, by = est.pose, est.box_x, est.box_y
    assert est.converged, est.reliability
    assert math.hypot(pose[0] - 4.5, pose[1] - 1.0) < 0.15
    assert abs(pose[2]) < math.radians(3)
    assert bx[0] <= 4.5 <= bx[1] and by[0] <= 1.0 <= by[1]


def test_estimate_refuses_two_separated_blobs() -> None:
    cfg = GridConfig()
    g = PossibilityGrid.ignorance(BOX, cfg)
    r1, c1 = _peak(g, 1.05, 1.05, 0.0)
    r2, c2 = g.cell_of(4.05, 3.05)
    g.height[r2, c2], g.heading[r2, c2] = 1.0, math.pi
    g.core[r2, c2], g.support[r2, c2] = 0.02, 0.05
    assert estimate(g, cfg).converged is False
    g.height[r2, c2] = 1e-6
    est = estimate(g, cfg)
    pose, bt = est.pose, est.box_theta
    assert est.converged and abs(pose[0] - 1.05) < 1e-6 and abs(pose[1] - 1.05) < 1e-6
    assert bt[0] <= 0.0 <= bt[1] and bt[1] - bt[0] < 0.2


def test_update_gate() -> None:
    cfg = GridConfig()
    assert not moved_enough(np.array([0.05, 0.0, 0.02]), cfg)
    assert moved_enough(np.array([0.08, 0.08, 0.0]), cfg)
    assert moved_enough(np.array([0.0, 0.0, math.radians(6)]), cfg)


def test_estimate_takes_a_gapped_corridor_plateau_as_one_blob() -> None:
    # a one-cell-wide plateau along y (a corridor) that dips below 0.8 at one cell: the
    # estimate is the plateau's centre, not the centre of whichever piece holds the maximum
    cfg = GridConfig()
    g = PossibilityGrid.ignorance(BOX, cfg)
    r0, c = _plateau(g, height=0.95)
    g.height[r0 + 14, c] = 1.0  # the maximum at the far end
    g.height[r0 + 4, c] = 0.7  # the dip
    est = estimate(g, cfg)
    xs, ys = g.cell_centres()
    centre = ys[r0:r0 + 15][np.arange(15) != 4].mean()
    assert abs(est.pose[1] - centre) < 0.05
    assert not est.converged  # 1.4 m long: not compact


def test_tracking_breaks_the_tie_of_a_corridor_plateau() -> None:
    # the same corridor plateau, 1.4 m along y: with a prior (the last estimate moved by
    # odometry) near one end, farther than track_radius from the plateau's centre, the pose
    # is the centre of the top cells near the prior; a prior whose heading the plateau does
    # not hold, one off the plateau, or one near its centre changes nothing (the rule
    # without track_along_ratio, which the next tests add)
    cfg = GridConfig(track_along_ratio=0.0)
    g = PossibilityGrid.ignorance(BOX, cfg)
    r0, c = _plateau(g)
    plain = estimate(g, cfg)
    xs, ys = g.cell_centres()
    assert abs(plain.pose[1] - ys[r0:r0 + 15].mean()) < 0.05
    tracked = estimate(g, cfg, np.array([1.05, 1.1, 0.01]))
    near = ys[r0:r0 + 15][np.abs(ys[r0:r0 + 15] - 1.1) <= cfg.track_radius]
    assert abs(tracked.pose[1] - near.mean()) < 0.05 and abs(tracked.pose[0] - 1.05) < 0.06
    # reliability, convergence and the box still see the plateau
    assert (tracked.reliability, tracked.converged) == (plain.reliability, plain.converged)
    assert np.array_equal(tracked.box_x, plain.box_x)
    assert np.array_equal(tracked.box_y, plain.box_y)
    for prior in ([1.05, 1.1, math.pi], [4.0, 3.0, 0.0]):  # not the plateau's hypothesis
        est = estimate(g, cfg, np.array(prior))
        assert np.allclose(est.pose, plain.pose) and not est.converged  # a jump: no fix
    mid = estimate(g, cfg, np.array([1.05, 1.6, 0.0]))  # the blob agrees with the prior
    assert np.allclose(mid.pose, plain.pose)
    off = dataclasses.replace(cfg, track_radius=0.0)
    assert np.allclose(estimate(g, off, np.array([1.05, 1.1, 0.0])).pose, plain.pose)


def test_tracking_takes_the_blob_position_only_when_blob_and_prior_agree() -> None:
    # a corridor plateau whose heading sets are wide (core 40° ± 40°): with the prior within
    # track_radius of the plateau's centre and its heading within track_angle_deg of the
    # blob's, the position is the blob's (no lag along the plateau) and the heading the
    # prior's hypothesis'; with the prior's heading 40° off the blob's, both are the prior's
    # hypothesis' (the cells near the prior); without track_along_ratio
    cfg = GridConfig(track_along_ratio=0.0)
    g = PossibilityGrid.ignorance(BOX, cfg)
    r0, c = _plateau(g, theta=math.radians(40), core=math.radians(40),
                     support=math.radians(50))
    plain = estimate(g, cfg)
    xs, ys = g.cell_centres()
    agree = estimate(g, cfg, np.array([1.05, 1.6, 0.6]))
    assert np.allclose(agree.pose[:2], plain.pose[:2])
    assert abs(agree.pose[2] - 0.6) < 1e-4
    turned = estimate(g, cfg, np.array([1.05, 1.6, 0.0]))
    near = ys[r0:r0 + 15][np.abs(ys[r0:r0 + 15] - 1.6) <= cfg.track_radius]
    assert abs(turned.pose[1] - near.mean()) < 0.05 and abs(plain.pose[1] - near.mean()) > 0.1
    assert abs(turned.pose[2]) < 1e-4


def test_along_a_plateau_the_position_along_it_is_the_priors() -> None:
    # the 1.4 m corridor plateau along y (x = 1.05): once the blob's centre lies farther
    # than track_radius from the prior (near one end), with track_along_ratio the position
    # along the prior's cells is the prior's clamped into their extent, across it their
    # centre; a prior the blob agrees with gets the blob's position; a compact set of
    # cells is not moved
    cfg = GridConfig()
    assert cfg.track_along_ratio > 0
    g = PossibilityGrid.ignorance(BOX, cfg)
    r0, c = _plateau(g)
    plain = estimate(g, cfg)
    xs, ys = g.cell_centres()
    mid = estimate(g, cfg, np.array([1.2, 1.6, 0.0]))  # the blob agrees with the prior
    assert np.allclose(mid.pose[:2], plain.pose[:2]) and abs(plain.pose[1] - 1.6) > 0.1
    end = estimate(g, cfg, np.array([1.05, 1.1, 0.0]))  # the prior's hypothesis
    assert abs(end.pose[1] - 1.1) < 1e-6 and abs(end.pose[0] - 1.05) < 0.06
    old = estimate(g, dataclasses.replace(cfg, track_along_ratio=0.0), np.array([1.05, 1.1, 0.0]))
    assert abs(old.pose[1] - 1.1) > 0.1  # without it: the centre of the cells near the prior
    past = estimate(g, cfg, np.array([1.05, 0.95, 0.0]))  # beyond the end: clamped
    assert abs(past.pose[1] - ys[r0]) < 0.06
    # reliability and convergence are not touched
    assert (mid.reliability, mid.converged) == (plain.reliability, plain.converged)
    # a compact 5 x 5 set of cells, the prior 0.6 m from its centre: their centre
    h = PossibilityGrid.ignorance(BOX, cfg)
    q0, d = _peak(h, 2.05, 2.05, 0.0)
    h.height[q0 - 2:q0 + 3, d - 2:d + 3] = 1.0
    h.heading[q0 - 2:q0 + 3, d - 2:d + 3] = 0.0
    h.core[q0 - 2:q0 + 3, d - 2:d + 3] = 0.02
    h.support[q0 - 2:q0 + 3, d - 2:d + 3] = 0.05
    base = estimate(h, dataclasses.replace(cfg, track_along_ratio=0.0), np.array([2.45, 2.45, 0.0]))
    assert np.allclose(estimate(h, cfg, np.array([2.45, 2.45, 0.0])).pose[:2], base.pose[:2])


def test_along_prior_follows_a_tilted_axis() -> None:
    # cells on a line at 30 deg: the prior's coordinate along it, the centre's across it
    from fuzzyseg_cli.grid.estimate import _along_prior

    t = np.linspace(-1.0, 1.0, 21)
    u = np.array([math.cos(math.radians(30)), math.sin(math.radians(30))])
    px, py = 3.0 + t * u[0] - 0.01 * u[1] * (-1) ** np.arange(21), 2.0 + t * u[1]
    w = np.ones(21)
    x, y = float(px.mean()), float(py.mean())
    prior = np.array([x + 0.4 * u[0] + 0.2 * -u[1], y + 0.4 * u[1] + 0.2 * u[0], 0.0])
    ax, ay = _along_prior(px, py, w, x, y, prior, 2.0)
    assert abs((ax - x) * u[0] + (ay - y) * u[1] - 0.4) < 0.01  # along: the prior's
    assert abs(-(ax - x) * u[1] + (ay - y) * u[0]) < 0.01  # across: the centre's
    assert _along_prior(px, py, w, x, y, prior, 0.0 + 1e9) == (x, y)  # not that elongated


def test_short_segments_are_discounted() -> None:
    from fuzzyseg_cli.grid.observe import observation_floor

    cfg = GridConfig()
    off = dataclasses.replace(cfg, obs_full_length=0.0)
    assert observation_floor(0.2, off) == cfg.obs_floor
    on = dataclasses.replace(cfg, obs_full_length=0.6)
    assert observation_floor(0.6, on) == pytest.approx(cfg.obs_floor)
    assert observation_floor(3.0, on) == pytest.approx(cfg.obs_floor)
    assert observation_floor(0.3, on) == pytest.approx(1 - 0.5 * (1 - cfg.obs_floor))
    assert observation_floor(0.0, on) == pytest.approx(1.0)


def test_collinear_extents_join_pieces_of_one_wall_far_from_the_origin() -> None:
    # one wall at x ~ 18.45 in two pieces 1.4 deg apart, the second's middle 13 cm off the
    # first's line (the Intel map has it so), 15 m from the origin: joined within the
    # defaults' 15 cm / 5 deg, not within 3 cm / 1 deg
    from fuzzyseg_cli.geometry import line_from_endpoints
    from fuzzyseg_cli.grid.observe import collinear_extents

    m = LineMap(np.array([[18.52, -17.33], [18.48, -13.54]]),
                np.array([[18.38, -14.18], [18.47, -13.03]]), np.array(["wall"] * 2))
    p, phi = line_from_endpoints(m.starts, m.ends)
    _, _, tight = collinear_extents(m, p, phi, 1.2, 0.03, math.radians(1.0))
    cfg = GridConfig()
    _, _, loose = collinear_extents(m, p, phi, cfg.collinear_gap, cfg.collinear_offset,
                                    math.radians(cfg.collinear_angle_deg))
    assert tight == pytest.approx(np.linalg.norm(m.ends - m.starts, axis=1))
    assert loose[0] == pytest.approx(17.33 - 13.03, abs=0.05)


def test_tracking_keeps_the_direction_the_robot_was_going() -> None:
    # a blob holding both directions along a corridor (five cells facing -x, four facing
    # +x): its mean heading is -x; with a prior facing +x the estimate keeps +x
    cfg = GridConfig()
    g = PossibilityGrid.ignorance(BOX, cfg)
    r, c = _peak(g, 2.05, 2.05, 0.0)
    for n, (dr, dc) in enumerate([(i, j) for i in (-1, 0, 1) for j in (-1, 0, 1)]):
        g.height[r + dr, c + dc] = 1.0
        g.heading[r + dr, c + dc] = math.pi if n % 2 == 0 else 0.0
        g.core[r + dr, c + dc], g.support[r + dr, c + dc] = 0.02, 0.05
    plain = estimate(g, cfg)
    assert abs(abs(plain.pose[2]) - math.pi) < 0.05
    tracked = estimate(g, cfg, np.array([2.05, 2.05, 0.03]))
    assert abs(tracked.pose[2]) < 0.05
    assert math.hypot(tracked.pose[0] - 2.05, tracked.pose[1] - 2.05) < 0.1
    back = estimate(g, cfg, np.array([2.05, 2.05, math.pi - 0.03]))  # and -x when going -x
    assert abs(abs(back.pose[2]) - math.pi) < 0.05


def _blob(grid: PossibilityGrid, x: float, y: float, theta: float, height: float) -> None:
    """A 3 × 3 blob of cells at (x, y) facing ``theta`` with sharp heading sets."""
    r, c = grid.cell_of(x, y)
    grid.height[r - 1:r + 2, c - 1:c + 2] = height
    grid.heading[r - 1:r + 2, c - 1:c + 2] = theta
    grid.core[r - 1:r + 2, c - 1:c + 2] = 0.02
    grid.support[r - 1:r + 2, c - 1:c + 2] = 0.05


def test_tracking_holds_the_prior_hypothesis_against_a_higher_distant_one() -> None:
    # while tracking, a compact blob 3 m away turned 90° beats the blob at the prior (0.6 of
    # it): the estimate stays at the prior's hypothesis and is not converged (two comparable
    # hypotheses); with the prior's hypothesis gone too low it jumps, still not converged
    cfg = GridConfig()
    g = PossibilityGrid.ignorance(BOX, cfg)
    _peak(g, 1.05, 1.05, 0.0)
    g.height[:] = 1e-6
    _blob(g, 4.05, 2.55, math.pi / 2, 1.0)
    assert estimate(g, cfg).converged  # alone, the distant blob is a fix
    _blob(g, 1.05, 1.05, 0.0, 0.6)
    prior = np.array([1.1, 1.0, 0.02])
    est = estimate(g, cfg, prior)
    assert math.hypot(est.pose[0] - 1.05, est.pose[1] - 1.05) < 0.05
    assert abs(est.pose[2]) <= 0.02 + 1e-6  # the prior's heading, within the core
    assert not est.converged
    _blob(g, 1.05, 1.05, 0.0, 0.05)  # below track_level: the prior's hypothesis is gone
    est = estimate(g, cfg, prior)
    assert math.hypot(est.pose[0] - 4.05, est.pose[1] - 2.55) < 0.05
    assert not est.converged


def test_tracking_takes_the_heading_of_the_prior_hypothesis() -> None:
    # cells at the prior facing 60° away (sharp sets) are not the prior's hypothesis: no fix;
    # a second hypothesis there facing -2° is, and gives its heading; a wide core reaching
    # to 10° of the prior's heading gives the core's heading nearest the prior's
    cfg = GridConfig()
    g = PossibilityGrid.ignorance(BOX, cfg)
    _peak(g, 2.05, 2.05, 0.0)
    g.height[:] = 1e-6
    _blob(g, 2.05, 2.05, math.radians(60), 1.0)
    prior = np.array([2.05, 2.05, 0.0])
    assert not estimate(g, cfg, prior).converged
    r, c = g.cell_of(2.05, 2.05)
    g.height2[r - 1:r + 2, c - 1:c + 2] = 0.9
    g.heading2[r - 1:r + 2, c - 1:c + 2] = math.radians(-2)
    g.core2[r - 1:r + 2, c - 1:c + 2] = 0.02
    g.support2[r - 1:r + 2, c - 1:c + 2] = 0.05
    est = estimate(g, cfg, prior)
    assert abs(est.pose[2] - math.radians(-2)) < 0.02 + 1e-6
    g.height2[:] = 0.0
    g.core[r - 1:r + 2, c - 1:c + 2] = math.radians(50)
    g.support[r - 1:r + 2, c - 1:c + 2] = math.radians(70)
    assert abs(estimate(g, cfg, prior).pose[2] - math.radians(10)) < 1e-4


def test_compiled_wrap_equals_geometry_wrap_to_the_bit() -> None:
    from numba import njit

    from fuzzyseg_cli.geometry import TWO_PI
    from fuzzyseg_cli.geometry import wrap as py_wrap
    from fuzzyseg_cli.grid.belief import wrap

    @njit
    def all_wrapped(a: np.ndarray) -> np.ndarray:
        out = np.empty_like(a)
        for i in range(len(a)):
            out[i] = wrap(a[i])
        return out

    rng = np.random.default_rng(1)
    edges = [math.pi, -math.pi, TWO_PI, -TWO_PI, 1e-20, -1e-20, 0.0, -0.0, 1e300, -1e300,
             np.nextafter(math.pi, 0), np.nextafter(-math.pi, 0), np.nextafter(math.pi, 4),
             3 * math.pi, -3 * math.pi, math.inf, -math.inf, math.nan]
    a = np.concatenate([rng.uniform(-20, 20, 100_000), rng.uniform(-4, 4, 100_000), edges])
    got, want = all_wrapped(a), py_wrap(a)
    assert np.array_equal(got, want, equal_nan=True)
    assert np.array_equal(np.signbit(got), np.signbit(want))
